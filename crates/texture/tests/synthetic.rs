//! The stage on a synthetic textured head rendered under known light and poses: the
//! delit unwrap must give back the albedo it was rendered with.

#![allow(clippy::unwrap_used)]

use hifihead_core::{sh, Camera, Image, Pose, TriMesh};
use hifihead_render::uv::{rasterize_uv, Coverage, UvOptions};
use hifihead_render::{render, shapes, Albedo, RenderOptions, Scene, View};
use hifihead_texture::{build_maps, TextureInputs, TextureMethod, TextureOptions, ViewInput};

const SIZE: usize = 128;

/// A smooth, coloured albedo over the UV square.
fn albedo() -> Image<f32> {
    let mut img = Image::new(SIZE, SIZE, 3, 0.0f32);
    for y in 0..SIZE {
        for x in 0..SIZE {
            let (u, v) = ((x as f32 + 0.5) / SIZE as f32, (y as f32 + 0.5) / SIZE as f32);
            let tau = std::f32::consts::TAU;
            img.set(x, y, 0, 0.55 + 0.15 * (tau * 3.0 * u).sin());
            img.set(x, y, 1, 0.40 + 0.12 * (tau * 2.0 * v).cos());
            img.set(x, y, 2, 0.30 + 0.10 * (tau * (2.0 * u + v)).sin());
        }
    }
    img
}

/// Light in the camera frame: ambient plus a light above and to the right of the camera.
fn light() -> [f64; 27] {
    let mut l = sh::ambient(0.55);
    let d = sh::directional([0.3, -0.5, -0.8], 2.2);
    for c in 0..3 {
        let tint = [1.0, 0.95, 0.85][c];
        for k in 0..9 {
            l[c * 9 + k] += tint * d[k];
        }
    }
    l
}

struct Shot {
    name: &'static str,
    colour: Image<f32>,
    camera: Camera,
    pose: Pose,
}

fn shots(mesh: &TriMesh, tex: &Image<f32>) -> Vec<Shot> {
    shots_with(mesh, tex, Camera::new(700.0, 700.0, 159.5, 159.5, 320, 320))
}

fn shots_with(mesh: &TriMesh, tex: &Image<f32>, camera: Camera) -> Vec<Shot> {
    let sh = light().map(|v| v as f32);
    [("front", 0.0, 0.0), ("left", 35.0, 0.0), ("right", -35.0, 0.0), ("up", 0.0, 20.0)]
        .into_iter()
        .map(|(name, yaw, pitch)| {
            let pose = Pose::head_from_yaw_pitch_roll_deg(yaw, pitch, 0.0, [0.0, 0.0, 0.45]);
            let scene = Scene {
                positions: &mesh.positions,
                triangles: &mesh.triangles,
                albedo: Albedo::Texture { uvs: &mesh.uvs, uv_triangles: &mesh.uv_triangles, texture: tex },
            };
            let f = render(&scene, &View { camera, camera_from_head: pose, sh }, &RenderOptions::default()).unwrap();
            Shot { name, colour: f.rgb, camera, pose }
        })
        .collect()
}

fn inputs_for<'a>(shots: &'a [Shot]) -> Vec<ViewInput<'a>> {
    shots
        .iter()
        .map(|s| ViewInput {
            name: s.name,
            colour: &s.colour,
            camera: s.camera,
            camera_from_head: s.pose,
            sh: light(),
            mask: None,
        })
        .collect()
}

/// The inputs of a test: no eye or mouth region, no regional bases.
fn test_inputs<'a>(
    mesh: &'a TriMesh,
    views: &'a [ViewInput<'a>],
    face: &'a [f32],
    model_albedo: Option<&'a Image<f32>>,
) -> TextureInputs<'a> {
    TextureInputs { mesh, views, face, eyes: None, mouth: None, model_albedo, regional: None }
}

#[test]
fn unwrap_recovers_the_albedo_and_leaves_unseen_texels_at_zero_confidence() {
    let mesh = shapes::head_like(60, 80);
    let tex = albedo();
    let shots = shots(&mesh, &tex);
    let views = inputs_for(&shots);
    let face = vec![1.0f32; mesh.positions.len()];
    let inputs = test_inputs(&mesh, &views, &face, None);
    let opts = TextureOptions {
        method: TextureMethod::UnwrapOnly,
        unwrap_size: SIZE,
        output_size: SIZE,
        ..Default::default()
    };
    let maps = build_maps(&inputs, &opts).unwrap();
    let unwrap = maps.unwrap.as_ref().unwrap();
    let conf = maps.confidence.as_ref().unwrap();
    let uv = rasterize_uv(&mesh, SIZE, SIZE, &UvOptions { dilate_px: 0 }).unwrap();
    let mut errs = Vec::new();
    for y in 0..SIZE {
        for x in 0..SIZE {
            if uv.coverage.get(x, y, 0) != Coverage::Inside as u8 || conf.get(x, y, 0) < 0.3 {
                continue;
            }
            for c in 0..3 {
                errs.push((unwrap.get(x, y, c) - tex.get(x, y, c)).abs());
                // The final map (pull-push fill where unseen) agrees where the photos are trusted.
                assert!((maps.albedo.get(x, y, c) - unwrap.get(x, y, c)).abs() < 0.03);
            }
        }
    }
    assert!(errs.len() > 3 * 1500, "only {} trusted texel values", errs.len());
    errs.sort_by(f32::total_cmp);
    let mean = errs.iter().sum::<f32>() / errs.len() as f32;
    let p95 = errs[errs.len() * 95 / 100];
    // Rendered with the same shading model: the delit unwrap is exact up to interpolation.
    assert!(mean < 0.002 && p95 < 0.005, "mean {mean}, p95 {p95}");
    // The back of the head (u near 0 and 1: the seam at φ = ±π) is never seen.
    for y in 10..SIZE - 10 {
        for x in (0..6).chain(SIZE - 6..SIZE) {
            assert_eq!(conf.get(x, y, 0), 0.0, "{x} {y}");
            assert_eq!(unwrap.pixel(x, y), &[0.0, 0.0, 0.0]);
        }
    }
    // Per-view coverage is reported, the front view sees most.
    let r = &maps.report;
    assert_eq!(r.views.len(), 4);
    assert!(r.views[0].coverage > r.views[3].coverage * 0.5 && r.views[0].coverage > 0.2, "{:?}", r.views);
    assert!(r.mean_confidence.unwrap() > 0.1 && r.observed_fraction.unwrap() < 1.0);
    // Flat normal map for the baseline.
    assert!(maps.normal.data().chunks(3).all(|p| p == [0.5, 0.5, 1.0]));
}

#[test]
fn full_method_takes_a_broad_photo_difference_only_through_its_low_band() {
    let mesh = shapes::head_like(60, 80);
    let tex = albedo();
    let shots = shots(&mesh, &tex);
    let views = inputs_for(&shots);
    let face = vec![1.0f32; mesh.positions.len()];
    // The model albedo is right in pattern but 25 % too dark and too blue: a broad
    // difference every view shows, far above the floor for shared light errors.
    let model = tex.map(|v| v * 0.75);
    let mut model_tinted = model.clone();
    for px in model_tinted.data_mut().chunks_mut(3) {
        px[2] = (px[2] * 1.2).min(1.0);
    }
    let inputs = test_inputs(&mesh, &views, &face, Some(&model_tinted));
    // Mean albedo − model and albedo − photo over the well-seen texels, per channel.
    let run = |low_band| {
        let mut opts = TextureOptions {
            method: TextureMethod::Full,
            unwrap_size: SIZE,
            output_size: SIZE,
            low_band,
            ..Default::default()
        };
        opts.detail.albedo_strength = 0.0;
        let maps = build_maps(&inputs, &opts).unwrap();
        let conf = maps.confidence.as_ref().unwrap();
        let (mut d_model, mut d_photo, mut n) = ([0.0f64; 3], [0.0f64; 3], 0usize);
        for y in 0..SIZE {
            for x in 0..SIZE {
                if conf.get(x, y, 0) < 0.8 {
                    continue;
                }
                for c in 0..3 {
                    d_model[c] += (maps.albedo.get(x, y, c) - model_tinted.get(x, y, c)) as f64;
                    d_photo[c] += (maps.albedo.get(x, y, c) - tex.get(x, y, c)) as f64;
                }
                n += 1;
            }
        }
        assert!(n > 1000, "{n}");
        (d_model.map(|v| v / n as f64), d_photo.map(|v| v / n as f64), maps)
    };
    // Without the low band the seen texels keep the model's mean, not the photos'
    // (0.03–0.1 away): only the fine bands come from the photos.
    let (m, p, _) = run(None);
    for c in 0..3 {
        assert!(m[c].abs() < 0.01 && p[c].abs() > 0.02, "channel {c}: mean − model {}, mean − photo {}", m[c], p[c]);
    }
    // With it (the default) the photos' tone is taken where every view agrees on it
    // and it is well above the floor for light (red and green: 25 % of the albedo);
    // blue's 10 % is at the floor (RMS ≈ 0.03), so little of it.
    let (m2, p2, maps) = run(TextureOptions::default().low_band);
    let report = maps.report.low_band.expect("the low band ran");
    for c in 0..2 {
        assert!(report.gain[c] > 0.8, "{report:?}");
        assert!(
            p2[c].abs() < 0.3 * p[c].abs() && m2[c].abs() > 0.02,
            "channel {c}: mean − model {}, mean − photo {}",
            m2[c],
            p2[c]
        );
    }
    assert!(report.gain[2] < 0.5 && (m2[2] - m[2]).abs() < 0.02, "{report:?}");
    // The detail layer is on: the normal map is not flat on the skin.
    let tilted = maps.normal.data().chunks(3).filter(|p| p[2] < 0.999).count();
    assert!(tilted > SIZE * SIZE / 4, "{tilted}");
}

/// Pixels inside the eye contours (landmarks 36–41, 42–47), grown by the lash line,
/// leave the photo mask; the lids around them stay.
#[test]
fn eye_openings_leave_the_photo_mask() {
    let mut lm = vec![[0.0f64, 0.0]; 68];
    let eye = |cx: f64| {
        [[cx - 6.0, 20.0], [cx - 3.0, 18.0], [cx + 3.0, 18.0], [cx + 6.0, 20.0], [cx + 3.0, 22.0], [cx - 3.0, 22.0]]
    };
    lm[36..42].copy_from_slice(&eye(16.0));
    lm[42..48].copy_from_slice(&eye(44.0));
    let mut mask = Image::new(64, 40, 1, 1u8);
    hifihead_texture::unwrap::clear_eye_openings(&mut mask, &lm, 1.0);
    assert_eq!(mask.get(16, 20, 0), 0);
    assert_eq!(mask.get(44, 20, 0), 0);
    assert_eq!(mask.get(9, 20, 0), 0, "within the grown border");
    assert_eq!(mask.get(16, 26, 0), 1, "the lower lid");
    assert_eq!(mask.get(30, 20, 0), 1, "between the eyes");
    let cleared = mask.data().iter().filter(|&&v| v == 0).count();
    assert!((60..200).contains(&cleared), "{cleared}");
    // Too few landmarks: the mask is left as it is.
    let mut m2 = Image::new(64, 40, 1, 1u8);
    hifihead_texture::unwrap::clear_eye_openings(&mut m2, &lm[..40], 1.0);
    assert!(m2.data().iter().all(|&v| v == 1));
}

#[test]
fn bad_inputs_are_typed_errors() {
    let mesh = shapes::head_like(12, 16);
    let face = vec![1.0f32; mesh.positions.len()];
    let colour = Image::new(32, 32, 3, 0.5f32);
    let view = ViewInput {
        name: "front",
        colour: &colour,
        camera: Camera::new(100.0, 100.0, 15.5, 15.5, 64, 64), // colour is 32², camera 64²
        camera_from_head: Pose::from_translation([0.0, 0.0, 0.5]),
        sh: sh::ambient(1.0),
        mask: None,
    };
    let views = [view];
    let inputs = test_inputs(&mesh, &views, &face, None);
    let small = TextureOptions { unwrap_size: 32, output_size: 32, ..Default::default() };
    let e = build_maps(&inputs, &TextureOptions { method: TextureMethod::UnwrapOnly, ..small }).unwrap_err();
    assert!(e.to_string().contains("colour is 32×32"), "{e}");
    let e = build_maps(&inputs, &TextureOptions { method: TextureMethod::FitOnly, ..small }).unwrap_err();
    assert!(matches!(e, hifihead_texture::TextureError::NoModelAlbedo(_)), "{e}");
    let short = vec![1.0f32; 3];
    let e = build_maps(&TextureInputs { face: &short, ..inputs }, &small).unwrap_err();
    assert!(e.to_string().contains("face weights"), "{e}");
}

#[test]
fn full_method_keeps_a_mole_the_model_lacks_and_drops_the_photo_noise() {
    let mesh = shapes::head_like(60, 80);
    let smooth = albedo();
    // The subject has a dark mole on the front of the face (u ≈ 0.5, v ≈ 0.45).
    let mut tex = smooth.clone();
    let (mx, my) = (SIZE / 2, SIZE * 45 / 100);
    for y in my - 3..=my + 3 {
        for x in mx - 3..=mx + 3 {
            for c in 0..3 {
                tex.set(x, y, c, 0.08);
            }
        }
    }
    let mut shots = shots(&mesh, &tex);
    // Sensor noise on every photo (seeded, σ = 0.02 linear).
    let mut rng = hifihead_core::SplitMix64::new(7);
    for s in &mut shots {
        for v in s.colour.data_mut() {
            let u1 = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
            let u2 = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
            let g = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            if *v > 0.0 {
                *v = (*v + 0.02 * g as f32).max(0.0);
            }
        }
    }
    let views = inputs_for(&shots);
    let face = vec![1.0f32; mesh.positions.len()];
    let run = |method, model: Option<&Image<f32>>| {
        let inputs = test_inputs(&mesh, &views, &face, model);
        let mut opts = TextureOptions { method, unwrap_size: SIZE, output_size: SIZE, ..Default::default() };
        opts.detail.albedo_strength = 0.0;
        // The mole spans 7 texels: the three finest bands hold it (the default keeps
        // one, DESIGN §7b).
        opts.residual_bands = 3;
        build_maps(&inputs, &opts).unwrap()
    };
    let full = run(TextureMethod::Full, Some(&smooth));
    let photo = run(TextureMethod::UnwrapOnly, None);
    // The mole is kept (the model alone has none there).
    let mole = full.albedo.get(mx, my, 1);
    assert!(mole < 0.2, "mole {mole} (model {})", smooth.get(mx, my, 1));
    // Away from the mole, on the well-seen front, the full map is closer to the truth
    // than the raw photo colour (the noise is shrunk away).
    let conf = full.confidence.as_ref().unwrap();
    let (mut e_full, mut e_photo, mut n) = (0.0f64, 0.0f64, 0usize);
    for y in SIZE * 30 / 100..SIZE * 70 / 100 {
        for x in SIZE * 35 / 100..SIZE * 65 / 100 {
            if conf.get(x, y, 0) < 0.8 || (x as i64 - mx as i64).abs() < 8 && (y as i64 - my as i64).abs() < 8 {
                continue;
            }
            for c in 0..3 {
                e_full += (full.albedo.get(x, y, c) - tex.get(x, y, c)).powi(2) as f64;
                e_photo += (photo.albedo.get(x, y, c) - tex.get(x, y, c)).powi(2) as f64;
                n += 1;
            }
        }
    }
    assert!(n > 300, "{n}");
    let (r_full, r_photo) = ((e_full / n as f64).sqrt(), (e_photo / n as f64).sqrt());
    assert!(r_photo > 0.01, "the photos are noisy: {r_photo}");
    assert!(r_full < 0.7 * r_photo, "full rms {r_full} vs unwrap rms {r_photo}");
}

/// A photo mask (what the pipeline derives from skin colour and the landmark hull)
/// keeps its zero pixels out of the unwrap: with the top half of every photo masked
/// (as a fringe of hair would be), the texels seen only there lose their confidence,
/// and the texels seen in the unmasked half keep their delit colour.
#[test]
fn masked_photo_pixels_do_not_reach_the_unwrap() {
    let mesh = shapes::head_like(60, 80);
    let tex = albedo();
    let shots = shots(&mesh, &tex);
    let masks: Vec<Image<u8>> = shots
        .iter()
        .map(|s| {
            let (w, h) = s.colour.dims();
            let mut m = Image::new(w, h, 1, 1u8);
            for y in 0..h / 2 {
                for x in 0..w {
                    m.set(x, y, 0, 0);
                }
            }
            m
        })
        .collect();
    let face = vec![1.0f32; mesh.positions.len()];
    let opts = TextureOptions {
        method: TextureMethod::UnwrapOnly,
        unwrap_size: SIZE,
        output_size: SIZE,
        ..Default::default()
    };
    let plain_views = inputs_for(&shots);
    let masked_views: Vec<ViewInput> =
        plain_views.iter().zip(&masks).map(|(v, m)| ViewInput { mask: Some(m), ..*v }).collect();
    let run = |views: &[ViewInput]| {
        let inputs = test_inputs(&mesh, views, &face, None);
        build_maps(&inputs, &opts).unwrap()
    };
    let (plain, masked) = (run(&plain_views), run(&masked_views));
    let (cp, cm) = (plain.confidence.unwrap(), masked.confidence.unwrap());
    let seen = |c: &Image<f32>| c.data().iter().filter(|&&v| v > 0.0).count();
    assert!(seen(&cm) < seen(&cp) * 8 / 10, "masked {} vs plain {} texels seen", seen(&cm), seen(&cp));
    assert!(cm.data().iter().zip(cp.data()).all(|(m, p)| *m <= *p + 1e-6), "a mask only removes weight");
    let um = masked.unwrap.unwrap();
    let mut same = 0usize;
    for y in 0..SIZE {
        for x in 0..SIZE {
            if cm.get(x, y, 0) > 0.3 {
                for c in 0..3 {
                    assert!((um.get(x, y, c) - tex.get(x, y, c)).abs() < 0.02, "{x} {y}");
                }
                same += 1;
            }
        }
    }
    assert!(same > 500, "only {same} trusted texels left");
    // A mask of the wrong size is a typed error naming the view.
    let small = Image::new(8, 8, 1, 1u8);
    let bad = [ViewInput { mask: Some(&small), ..plain_views[0] }];
    let inputs = test_inputs(&mesh, &bad, &face, None);
    let e = build_maps(&inputs, &opts).unwrap_err();
    assert!(e.to_string().contains("front: mask is 8×8"), "{e}");
}

/// Regional bases over the whole UV square (left and right halves) whose population
/// is the rendered albedo scaled by a per-half factor, with a normal tilted by it.
fn regional_bases(tex: &Image<f32>) -> hifihead_morph::RegionalBases {
    use hifihead_morph::rpb::{build_regional, supports_from_labels, RpbBuildOptions};
    let labels = hifihead_morph::UvLabelMap {
        size: SIZE as u32,
        labels: (0..SIZE * SIZE).map(|i| if i % SIZE < SIZE / 2 { 0 } else { 1 }).collect(),
        names: vec!["left".into(), "right".into()],
    };
    let sup = supports_from_labels(&labels, 2 * SIZE as u32, 2, None).unwrap();
    let hi = tex.resize_bilinear(2 * SIZE, 2 * SIZE);
    let draws = [[0.7f32, 1.2], [1.1, 0.8], [0.9, 1.0], [1.25, 1.15], [0.8, 0.75]];
    let scaled = |img: &Image<f32>, d: [f32; 2]| {
        let s = img.width();
        let mut o = img.clone();
        for y in 0..s {
            for x in 0..s {
                let f = if x < s / 2 { d[0] } else { d[1] };
                o.pixel_mut(x, y).iter_mut().for_each(|v| *v = (*v * f).min(1.0));
            }
        }
        o
    };
    let normal = |d: [f32; 2]| {
        let s = 2 * SIZE;
        let mut o = Image::new(s, s, 3, 0.0f32);
        for y in 0..s {
            for x in 0..s {
                let t = 0.3 * (if x < s / 2 { d[0] } else { d[1] } - 1.0);
                let l = (1.0 + t * t).sqrt();
                o.pixel_mut(x, y).copy_from_slice(&[t / l, 0.0, 1.0 / l]);
            }
        }
        o
    };
    build_regional(
        &sup,
        draws.len(),
        |i| Ok([scaled(tex, draws[i]), scaled(&hi, draws[i]), normal(draws[i])]),
        &RpbBuildOptions { max_components: 3, ..Default::default() },
        |_| {},
    )
    .unwrap()
}

#[test]
fn regional_fit_follows_the_photos_and_gives_the_normal_map() {
    let mesh = shapes::head_like(60, 80);
    let tex = albedo();
    let shots = shots(&mesh, &tex);
    let views = inputs_for(&shots);
    let face = vec![1.0f32; mesh.positions.len()];
    let bases = regional_bases(&tex);
    // The model albedo is 25 % too dark: the regional fit, from the photos, is not.
    let model = tex.map(|v| v * 0.75);
    let inputs = TextureInputs { regional: Some(&bases), ..test_inputs(&mesh, &views, &face, Some(&model)) };
    let opts = TextureOptions { unwrap_size: SIZE, output_size: SIZE, ..Default::default() };
    let maps = build_maps(&inputs, &TextureOptions { method: TextureMethod::Regional, ..opts }).unwrap();
    let rep = maps.report.regional.as_ref().expect("the regional fit ran");
    assert!(rep.rms_fit < rep.rms_mean, "{rep:?}");
    // Where the photos saw the head, the regional albedo is the rendered one (the
    // population's factor 1), not the dark model.
    let conf = maps.confidence.as_ref().unwrap();
    let (mut err, mut err_model, mut n) = (0.0f64, 0.0f64, 0usize);
    for y in 0..SIZE {
        for x in 0..SIZE {
            if conf.get(x, y, 0) > 0.5 && (x as i64 - SIZE as i64 / 2).abs() > 8 {
                for c in 0..3 {
                    err += (maps.albedo.get(x, y, c) - tex.get(x, y, c)).abs() as f64;
                    err_model += (model.get(x, y, c) - tex.get(x, y, c)).abs() as f64;
                }
                n += 3;
            }
        }
    }
    assert!(n > 1000, "{n}");
    let (err, err_model) = (err / n as f64, err_model / n as f64);
    assert!(err < 0.4 * err_model, "regional {err:.4} vs model {err_model:.4}");
    // The normal map is the fitted one: factor 1 → untilted (z ≈ 1), unit length.
    let px = maps.normal.pixel(SIZE / 4, SIZE / 2);
    let v: Vec<f32> = px.iter().map(|c| 2.0 * c - 1.0).collect();
    assert!(v[2] > 0.98 && ((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() - 1.0).abs() < 0.02, "{v:?}");
    // `full` runs it too (its normal map), and `regional` without bases is a typed error.
    let full = build_maps(&inputs, &TextureOptions { method: TextureMethod::Full, ..opts }).unwrap();
    assert!(full.report.regional.is_some() && full.report.normal_map.contains("regional"));
    let e = build_maps(
        &TextureInputs { regional: None, ..inputs },
        &TextureOptions { method: TextureMethod::Regional, ..opts },
    )
    .unwrap_err();
    assert!(matches!(e, hifihead_texture::TextureError::NoRegionalBases(_)), "{e}");
}

/// Photo detail finer than the photos resolve is not added: the same mole seen by a
/// camera with a quarter of the resolution (each pixel ≈ 4× the texels) leaves the
/// residual's finest bands out, and the full map keeps the model there.
#[test]
fn full_method_adds_only_the_bands_the_photos_resolve() {
    let mesh = shapes::head_like(60, 80);
    let smooth = albedo();
    let mut tex = smooth.clone();
    let (mx, my) = (SIZE / 2, SIZE * 45 / 100);
    for y in my - 1..=my + 1 {
        for x in mx - 1..=mx + 1 {
            (0..3).for_each(|c| tex.set(x, y, c, 0.08));
        }
    }
    let face = vec![1.0f32; mesh.positions.len()];
    let run = |camera: Camera| {
        let shots = shots_with(&mesh, &tex, camera);
        let views = inputs_for(&shots);
        let inputs = test_inputs(&mesh, &views, &face, Some(&smooth));
        let opts =
            TextureOptions { method: TextureMethod::Full, unwrap_size: SIZE, output_size: SIZE, ..Default::default() };
        let maps = build_maps(&inputs, &opts).unwrap();
        let per_view: Vec<f64> =
            views.iter().map(|v| hifihead_texture::unwrap::texels_per_pixel(&mesh, &face, v, SIZE).unwrap()).collect();
        (maps, per_view)
    };
    let (sharp, sharp_tpp) = run(Camera::new(700.0, 700.0, 159.5, 159.5, 320, 320));
    let (coarse, coarse_tpp) = run(Camera::new(175.0, 175.0, 39.5, 39.5, 80, 80));
    // A pixel's footprint scales with the focal length: 4× the texels at a quarter.
    for (a, b) in sharp_tpp.iter().zip(&coarse_tpp) {
        assert!((b / a - 4.0).abs() < 0.2, "{a} → {b}");
    }
    let (rs, rc) = (sharp.report.residual.unwrap(), coarse.report.residual.unwrap());
    assert!(rs.first_band < rs.bands, "{rs:?}");
    assert!(rc.first_band >= rc.bands, "{rc:?}");
    // The sharp photos put the mole in; the coarse ones leave the model's colour.
    assert!(sharp.albedo.get(mx, my, 1) < smooth.get(mx, my, 1) - 0.05);
    assert!((coarse.albedo.get(mx, my, 1) - smooth.get(mx, my, 1)).abs() < 1e-3);
}
