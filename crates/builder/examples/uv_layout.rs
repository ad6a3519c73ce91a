//! The default model's UV layout, to look at and measure (issue 11 point 0):
//! `cargo run --release -p hifihead-builder --example uv_layout -- ANNY_DATA OUT.png`
//! prints the face and head figures of `hifihead_geometry::uv_layout` on the
//! template head and draws the charts (face blue, the rest by height).
#![allow(clippy::unwrap_used)]

use hifihead_builder::HeadTemplate;
use hifihead_core::Image;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(anny), Some(out)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: uv_layout ANNY_DATA OUT.png");
        std::process::exit(2);
    };
    let t0 = std::time::Instant::now();
    let tpl = HeadTemplate::load(std::path::Path::new(anny)).unwrap();
    eprintln!("template loaded in {:.2} s", t0.elapsed().as_secs_f64());
    let coarse: Vec<[f64; 3]> = tpl.head.vertices.iter().map(|&v| tpl.base.positions[v as usize]).collect();
    let fine = tpl.subdivision.op.apply3(&coarse);
    let pos: Vec<[f32; 3]> =
        fine.iter().map(|p| [(p[0] * 0.1) as f32, (p[1] * 0.1) as f32, (p[2] * 0.1) as f32]).collect();
    let topo = tpl.topology();
    let face = &tpl.face;
    let keep: Vec<bool> = topo.triangles.iter().map(|t| t.iter().all(|&v| face[v as usize])).collect();
    let all = vec![true; topo.triangles.len()];
    let rest: Vec<bool> = keep.iter().map(|k| !k).collect();
    for (name, k) in [("face", &keep), ("rest", &rest), ("head", &all)] {
        let s = hifihead_geometry::uv_layout::measure(&pos, &topo.triangles, &topo.uvs, &topo.uv_triangles, k);
        println!(
            "{name}: {:.1} % of the square, {:.2} texels/mm at 2048² (p10–p90 {:.2}–{:.2}), angle {:.2} mean {:.2} p95, {} flipped, {:.0} cm²",
            100.0 * s.area_fraction,
            s.texels_per_mm(2048),
            s.density_p10,
            s.density_p90,
            s.angle_mean,
            s.angle_p95,
            s.flipped,
            s.surface_mm2 / 100.0
        );
    }
    let size = 1024usize;
    let mut img = Image::new(size, size, 3, 1.0f32);
    let ymin = pos.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min);
    let ymax = pos.iter().map(|p| p[1]).fold(f32::NEG_INFINITY, f32::max);
    for (t, ut) in topo.triangles.iter().zip(&topo.uv_triangles) {
        let p: Vec<[f32; 2]> = ut
            .iter()
            .map(|&i| [topo.uvs[i as usize][0] * size as f32, topo.uvs[i as usize][1] * size as f32])
            .collect();
        let h = t.iter().map(|&v| (pos[v as usize][1] - ymin) / (ymax - ymin)).sum::<f32>() / 3.0;
        let is_face = t.iter().all(|&v| face[v as usize]);
        let c = if is_face { [0.2 + 0.6 * h, 0.4 + 0.4 * h, 1.0] } else { [0.9, 0.3 + 0.6 * h, 0.2] };
        let x0 = p.iter().map(|q| q[0]).fold(f32::INFINITY, f32::min).floor().max(0.0) as usize;
        let x1 = (p.iter().map(|q| q[0]).fold(f32::NEG_INFINITY, f32::max).ceil() as usize).min(size - 1);
        let y0 = p.iter().map(|q| q[1]).fold(f32::INFINITY, f32::min).floor().max(0.0) as usize;
        let y1 = (p.iter().map(|q| q[1]).fold(f32::NEG_INFINITY, f32::max).ceil() as usize).min(size - 1);
        let den = (p[1][1] - p[2][1]) * (p[0][0] - p[2][0]) + (p[2][0] - p[1][0]) * (p[0][1] - p[2][1]);
        if den.abs() < 1e-12 {
            continue;
        }
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                let l0 = ((p[1][1] - p[2][1]) * (px - p[2][0]) + (p[2][0] - p[1][0]) * (py - p[2][1])) / den;
                let l1 = ((p[2][1] - p[0][1]) * (px - p[2][0]) + (p[0][0] - p[2][0]) * (py - p[2][1])) / den;
                if l0 >= 0.0 && l1 >= 0.0 && l0 + l1 <= 1.0 {
                    for ch in 0..3 {
                        img.set(x, y, ch, c[ch]);
                    }
                }
            }
        }
    }
    hifihead_core::io::write_srgb(out, &img).unwrap();
    println!("wrote {out}");
    // The head with the layout picture as its texture: where the seams fall.
    let mut mesh = hifihead_core::TriMesh::new(pos.clone(), topo.triangles.clone());
    mesh.uvs = topo.uvs.clone();
    mesh.uv_triangles = topo.uv_triangles.clone();
    mesh.compute_normals();
    let mut views = Vec::new();
    for yaw in [0.0, 45.0, 90.0, 180.0] {
        let (cam, pose) = hifihead_render::preview::frame_camera(&pos, 384, yaw, 0.0, 20.0);
        let mat = hifihead_render::preview::PreviewMaterial {
            base_colour: [0.8, 0.8, 0.8],
            base_colour_texture: Some(&img),
            roughness: 0.8,
            f0: 0.02,
            ..Default::default()
        };
        let opts = hifihead_render::preview::PreviewOptions { supersample: 1, ..Default::default() };
        views.push(
            hifihead_render::preview::render_preview(
                &[hifihead_render::preview::PreviewMesh { mesh: &mesh, material: mat }],
                &cam,
                &pose,
                &opts,
            )
            .unwrap(),
        );
    }
    let sheet = hifihead_render::preview::contact_sheet(&views, 4, [1.0, 1.0, 1.0]);
    let p = format!("{}_head.png", out.trim_end_matches(".png"));
    hifihead_core::io::write_srgb(&p, &sheet).unwrap();
    println!("wrote {p}");
}
