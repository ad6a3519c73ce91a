//! Pictures of a built model, to look at (not a check: there is nothing to assert):
//! `cargo run -p hifihead-builder --example look -- MODEL OUT_DIR [ANNY_DATA]` writes
//! contact sheets of samples, the plain basis, landmarks and expressions to OUT_DIR,
//! and with ANNY_DATA also the capacity plot.
#![allow(clippy::unwrap_used)]

use hifihead_core::Image;
use hifihead_morph::MorphableModel;
use hifihead_render::preview::{
    contact_sheet, frame_camera, render_preview, PreviewMaterial, PreviewMesh, PreviewOptions,
};

fn render(
    m: &MorphableModel,
    shape: &[[f32; 3]],
    tex: Option<&Image<f32>>,
    yaw: f64,
    frame: &[[f32; 3]],
) -> Image<f32> {
    let mesh = m.to_trimesh(shape);
    let (cam, pose) = frame_camera(frame, 256, yaw, 0.0, 20.0);
    let mat = PreviewMaterial {
        base_colour: [0.75, 0.6, 0.5],
        base_colour_texture: tex,
        roughness: 0.6,
        f0: 0.028,
        ..Default::default()
    };
    let opts = PreviewOptions { supersample: 1, ..Default::default() };
    render_preview(&[PreviewMesh { mesh: &mesh, material: mat }], &cam, &pose, &opts).unwrap()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(path), Some(out)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: look MODEL OUT_DIR [ANNY_DATA]");
        std::process::exit(2);
    };
    let out = std::path::PathBuf::from(out);
    if let Some(anny) = args.get(3) {
        let m = MorphableModel::load(std::path::Path::new(path)).unwrap();
        let r = hifihead_builder::capacity::eval_capacity(&m, std::path::Path::new(anny), 40).unwrap();
        eprintln!("{}", serde_json::to_string(&r).unwrap());
        std::fs::create_dir_all(&out).unwrap();
        hifihead_core::io::write_srgb(out.join("capacity.png"), &hifihead_builder::capacity::plot(&r)).unwrap();
    }
    std::fs::create_dir_all(&out).unwrap();
    let m = MorphableModel::load(std::path::Path::new(path)).unwrap();
    let mean = m.mean.to_vec();
    let k = m.shape_components();
    // Mean (with albedo), ±2σ along the first 3 components, 4 random at 2σ scale... frontal and 60° yaw.
    let tex = m.albedo.as_ref().map(|a| a.linear_image(&[]));
    let mut views = Vec::new();
    let mut shapes: Vec<Vec<[f32; 3]>> = vec![mean.clone()];
    for c in 0..3.min(k) {
        for s in [-2.0f32, 2.0] {
            let mut co = vec![0.0; k];
            co[c] = s;
            shapes.push(m.shape(&co));
        }
    }
    for seed in 0..5 {
        let mut co = m.sample_coefficients(seed, 1.0);
        // Scale to norm ~2σ per direction is too extreme for all; use 1σ random samples, and one at 2σ.
        if seed == 4 {
            co.iter_mut().for_each(|c| *c *= 2.0);
        }
        shapes.push(m.shape(&co));
    }
    for yaw in [0.0, 60.0] {
        for (i, s) in shapes.iter().enumerate() {
            views.push(render(&m, s, if i == 0 { tex.as_ref() } else { None }, yaw, &mean));
        }
    }
    let sheet = contact_sheet(&views, shapes.len(), [0.1, 0.1, 0.1]);
    hifihead_core::io::write_srgb(out.join("samples.png"), &sheet).unwrap();
    // Plain basis ±2σ.
    if let Some(p) = &m.shape_plain {
        let mut v2 = Vec::new();
        for c in 0..3.min(p.components()) {
            for s in [-2.0f32, 2.0] {
                let mut sh = mean.clone();
                for (i, q) in sh.iter_mut().enumerate() {
                    for a in 0..3 {
                        q[a] += p.basis[(3 * i + a) * p.components() + c] * p.sigma[c] * s;
                    }
                }
                v2.push(render(&m, &sh, None, 30.0, &mean));
            }
        }
        hifihead_core::io::write_srgb(out.join("plain.png"), &contact_sheet(&v2, 6, [0.1; 3])).unwrap();
    }
    if let Some(t) = &tex {
        hifihead_core::io::write_srgb(out.join("albedo_mean.png"), t).unwrap();
    }
    // Albedo: the mean, ±2σ along components 0–2 and six random 1σ draws, on the mean
    // head (frontal), and the same maps flat (issue 11 point 2).
    if let Some(a) = &m.albedo {
        let ka = a.basis.components();
        let mut coeffs: Vec<Vec<f32>> = vec![vec![]];
        for c in 0..3.min(ka) {
            for v in [-2.0f32, 2.0] {
                let mut co = vec![0.0; ka];
                co[c] = v;
                coeffs.push(co);
            }
        }
        for seed in 0..5u64 {
            let mut state = 0x9e37_79b9_7f4a_7c15u64 ^ seed;
            coeffs.push(
                (0..ka)
                    .map(|_| {
                        // Box–Muller from a splitmix stream.
                        let mut next = || {
                            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
                            let mut z = state;
                            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
                            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
                        };
                        let (u1, u2) = (next().max(1e-12), next());
                        ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
                    })
                    .collect(),
            );
        }
        let maps: Vec<Image<f32>> = coeffs.iter().map(|c| a.linear_image(c)).collect();
        let faces: Vec<Image<f32>> = maps.iter().map(|t| render(&m, &mean, Some(t), 20.0, &mean)).collect();
        hifihead_core::io::write_srgb(out.join("albedo_samples.png"), &contact_sheet(&faces, 6, [0.1; 3])).unwrap();
        hifihead_core::io::write_srgb(out.join("albedo_maps.png"), &contact_sheet(&maps, 6, [0.1; 3])).unwrap();
    }
    // Random identities at 1σ, and ±2σ along components 0–3, in larger sheets.
    let rnd: Vec<Image<f32>> =
        (10..18).map(|seed| render(&m, &m.shape(&m.sample_coefficients(seed, 1.0)), None, 15.0, &mean)).collect();
    hifihead_core::io::write_srgb(out.join("random.png"), &contact_sheet(&rnd, 4, [0.1; 3])).unwrap();
    let mut pm = Vec::new();
    for c in 0..4.min(k) {
        for s in [-2.0f32, 2.0] {
            let mut co = vec![0.0; k];
            co[c] = s;
            pm.push(render(&m, &m.shape(&co), None, 15.0, &mean));
        }
    }
    hifihead_core::io::write_srgb(out.join("pm2sigma.png"), &contact_sheet(&pm, 4, [0.1; 3])).unwrap();
    // Landmarks on the mean (frontal and 40° yaw, with the pose-dependent jaw points).
    let mut v4 = Vec::new();
    for yaw in [0.0, 40.0] {
        let mesh = m.to_trimesh(&mean);
        let (cam, pose) = frame_camera(&mean, 512, yaw, 0.0, 20.0);
        let mat = PreviewMaterial { base_colour: [0.75, 0.6, 0.5], roughness: 0.6, f0: 0.028, ..Default::default() };
        let opts = PreviewOptions { supersample: 1, ..Default::default() };
        let mut img = render_preview(&[PreviewMesh { mesh: &mesh, material: mat }], &cam, &pose, &opts).unwrap();
        let pts = m.landmarks_3d(&mean, Some(&pose));
        for (i, p) in pts.iter().enumerate() {
            let pc = pose.transform_point([p[0] as f64, p[1] as f64, p[2] as f64]);
            if let Some(uv) = cam.project(pc) {
                let col = if i < 17 { [1.0, 0.9, 0.0] } else { [0.0, 1.0, 0.2] };
                for dy in -2i64..=2 {
                    for dx in -2i64..=2 {
                        let (x, y) = (uv[0].round() as i64 + dx, uv[1].round() as i64 + dy);
                        if x >= 0 && y >= 0 && (x as usize) < 512 && (y as usize) < 512 {
                            img.pixel_mut(x as usize, y as usize).copy_from_slice(&col);
                        }
                    }
                }
            }
        }
        v4.push(img);
    }
    hifihead_core::io::write_srgb(out.join("landmarks.png"), &contact_sheet(&v4, 2, [0.1; 3])).unwrap();
    // Expressions.
    let mut v3 = Vec::new();
    for e in ["jawOpen", "mouthSmileLeft", "eyeBlinkRight", "browInnerUp"] {
        let s = m.with_expression(&mean, &[(e, 1.0)]).unwrap();
        v3.push(render(&m, &s, None, 20.0, &mean));
    }
    hifihead_core::io::write_srgb(out.join("expressions.png"), &contact_sheet(&v3, 4, [0.1; 3])).unwrap();
}
