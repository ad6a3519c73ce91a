//! Forward-pass checks against analytic answers, and no panics on hostile input.
#![allow(clippy::unwrap_used)]

use hifihead_core::{sh, Camera, Image, Pose};
use hifihead_render::uv::{rasterize_uv, UvOptions};
use hifihead_render::{render, shapes, Albedo, Cull, Outputs, RenderOptions, Scene, View, NO_TRIANGLE};
use rand::{Rng, SeedableRng};

/// A square in the head frame facing +Z (towards a frontal camera), half-size `s`.
fn square(s: f64) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    (vec![[-s, -s, 0.0], [s, -s, 0.0], [s, s, 0.0], [-s, s, 0.0]], vec![[0, 1, 2], [0, 2, 3]])
}

#[test]
fn plane_depth_normal_and_pixel_centres() {
    // Camera 8×8, f = 100, cx = cy = 3.5; the square at z = 0.5 with half-size 0.01 projects to
    // [3.5 − 2, 3.5 + 2] = [1.5, 5.5]: pixel centres 2..=5 are inside (4×4 pixels).
    let (p, t) = square(0.01);
    let albedo = Albedo::Uniform([0.25, 0.5, 0.75]);
    let scene = Scene { positions: &p, triangles: &t, albedo };
    let view = View {
        camera: Camera::new(100.0, 100.0, 3.5, 3.5, 8, 8),
        camera_from_head: Pose::head_from_yaw_pitch_roll_deg(0.0, 0.0, 0.0, [0.0, 0.0, 0.5]),
        sh: sh::ambient(1.0),
    };
    let f = render(&scene, &view, &RenderOptions { outputs: Outputs::ALL, ..Default::default() }).unwrap();
    assert_eq!(f.covered(), 16);
    for y in 0..8 {
        for x in 0..8 {
            let inside = (2..=5).contains(&x) && (2..=5).contains(&y);
            assert_eq!(f.triangle.get(x, y, 0) != NO_TRIANGLE, inside, "{x} {y}");
            if inside {
                assert!((f.depth.get(x, y, 0) - 0.5).abs() < 1e-14);
                let n = f.normal.as_ref().unwrap().pixel(x, y);
                assert!((n[2] + 1.0).abs() < 1e-12, "normal faces the camera: {n:?}");
                let b = f.barycentrics.as_ref().unwrap().pixel(x, y);
                assert!((b[0] + b[1] + b[2] - 1.0).abs() < 1e-12 && b.iter().all(|&v| v > -1e-12));
                // Uniform light of radiance 1 shades to the albedo.
                let c = f.rgb.pixel(x, y);
                assert!((c[0] - 0.25).abs() < 1e-12 && (c[2] - 0.75).abs() < 1e-12);
            } else {
                assert!(f.depth.get(x, y, 0).is_nan());
                assert_eq!(f.rgb.pixel(x, y), &[0.0, 0.0, 0.0]);
            }
        }
    }
    // Back-face culling: seen from behind, nothing unless culling is off.
    let behind = View { camera_from_head: Pose::from_translation([0.0, 0.0, 0.5]), ..view };
    assert_eq!(render(&scene, &behind, &RenderOptions::default()).unwrap().covered(), 0);
    let opts = RenderOptions { cull: Cull::None, ..Default::default() };
    assert_eq!(render(&scene, &behind, &opts).unwrap().covered(), 16);
}

#[test]
fn closed_head_has_no_cracks_and_depth_matches_mask() {
    // A fine closed mesh from several angles: no uncovered pixel inside the silhouette
    // (watertight edges), depth finite exactly where covered and within the head's range.
    let m = shapes::head_like(118, 150);
    let albedo = Albedo::Uniform([1.0f32; 3]);
    let scene = Scene { positions: &m.positions, triangles: &m.triangles, albedo };
    for yaw in [0.0, 33.0, 90.0, 180.0, -120.0] {
        let view = View {
            camera: Camera::new(700.0, 700.0, 149.5, 149.5, 300, 300),
            camera_from_head: Pose::head_from_yaw_pitch_roll_deg(yaw, 10.0, 5.0, [0.0, 0.0, 0.5]),
            sh: sh::ambient(1.0).map(|v| v as f32),
        };
        let f = render(&scene, &view, &RenderOptions::default()).unwrap();
        // No holes: a covered pixel's 4-neighbours that are surrounded by coverage are covered.
        let cov = |x: usize, y: usize| f.triangle.get(x, y, 0) != NO_TRIANGLE;
        for y in 1..299 {
            for x in 1..299 {
                if !cov(x, y) {
                    let n = [cov(x - 1, y), cov(x + 1, y), cov(x, y - 1), cov(x, y + 1)];
                    assert!(n.iter().filter(|&&c| c).count() < 4, "crack at {x},{y} (yaw {yaw})");
                }
            }
        }
        // Depth is inside the mesh's z-range and consistent with the mask.
        for (z, t) in f.depth.data().iter().zip(f.triangle.data()) {
            assert_eq!(z.is_finite(), *t != NO_TRIANGLE);
            if z.is_finite() {
                assert!(*z > 0.35 && *z < 0.65);
            }
        }
    }
}

#[test]
fn hostile_input_never_panics() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for it in 0..200 {
        let nv = rng.gen_range(0..12);
        let mut p: Vec<[f32; 3]> = (0..nv)
            .map(|_| {
                let mut v = [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-0.6..0.6)];
                match rng.gen_range(0..10) {
                    0 => v[rng.gen_range(0..3)] = f32::NAN,
                    1 => v[rng.gen_range(0..3)] = f32::INFINITY,
                    2 => v[rng.gen_range(0..3)] = 1e30,
                    3 => v = [0.0; 3],
                    _ => {}
                }
                v
            })
            .collect();
        if it % 7 == 0 {
            p.truncate(1);
        }
        let nt = rng.gen_range(0..10);
        let t: Vec<[u32; 3]> = (0..nt).map(|_| [0, 1, 2].map(|_| rng.gen_range(0..(nv as u32 + 2)))).collect();
        let a: Vec<[f32; 3]> = vec![[0.5; 3]; p.len()];
        let tex = Image::new(3, 2, 3, 0.5f32);
        let mut uvs: Vec<[f32; 2]> = (0..4).map(|_| [rng.gen_range(-2.0..2.0), rng.gen_range(-2.0..2.0)]).collect();
        if it % 3 == 0 {
            uvs[0][1] = f32::NAN;
        }
        let ut: Vec<[u32; 3]> = t.iter().map(|_| [0, 1, 2].map(|_| rng.gen_range(0..5))).collect();
        for albedo in [
            Albedo::PerVertex(&a),
            Albedo::Uniform([1.0; 3]),
            Albedo::Texture { uvs: &uvs, uv_triangles: &ut, texture: &tex },
        ] {
            let scene = Scene { positions: &p, triangles: &t, albedo };
            let view = View {
                camera: Camera::new(rng.gen_range(-50.0..200.0), 100.0, 8.0, 8.0, rng.gen_range(0..20), 16),
                camera_from_head: Pose::from_translation([0.0, 0.0, rng.gen_range(-0.5..1.5)]),
                sh: [0.3; 27],
            };
            let opts = RenderOptions { cull: if it % 2 == 0 { Cull::Back } else { Cull::None }, ..Default::default() };
            if let Ok(f) = render(&scene, &view, &opts) {
                for (k, &t) in f.triangle.data().iter().enumerate() {
                    let covered = t != NO_TRIANGLE;
                    assert_eq!(f.depth.data()[k].is_finite(), covered);
                    // Finite albedo and light: finite colour wherever covered.
                    assert!(!covered || f.rgb.data()[3 * k..3 * k + 3].iter().all(|v| v.is_finite()));
                }
                let g = Image::new(f.width(), f.height(), 3, 1.0f32);
                let _ = hifihead_render::backward(
                    &scene,
                    &view,
                    &f,
                    &hifihead_render::ImageGrads { rgb: Some(&g), depth: None },
                );
            }
        }
        let mut mesh = hifihead_core::TriMesh::new(p.clone(), t.clone());
        mesh.uvs = uvs.clone();
        mesh.uv_triangles = ut.clone();
        let _ = rasterize_uv(&mesh, rng.gen_range(0..9), 8, &UvOptions::default());
    }
}

/// Each bad input gives the variant of its cause (no catch-all), and a mesh that fails
/// validation keeps core's error as the source.
#[test]
fn errors_are_typed_by_cause() {
    use hifihead_render::{backward, ImageGrads, RenderError};
    use std::error::Error as _;
    let (p, t) = square(0.01);
    let good_view = View {
        camera: Camera::new(100.0, 100.0, 3.5, 3.5, 8, 8),
        camera_from_head: Pose::from_translation([0.0, 0.0, 0.5]),
        sh: sh::ambient(1.0),
    };
    let opts = RenderOptions::default();
    let bad_tris = [[0u32, 1, 7]];
    let e =
        render(&Scene { positions: &p, triangles: &bad_tris, albedo: Albedo::Uniform([1.0; 3]) }, &good_view, &opts)
            .unwrap_err();
    assert!(matches!(e, RenderError::TriangleIndex { index: 7, vertices: 4 }), "{e}");
    let scene = Scene { positions: &p, triangles: &t, albedo: Albedo::Uniform([1.0; 3]) };
    let mut v = good_view;
    v.camera.width = 0;
    assert!(matches!(render(&scene, &v, &opts).unwrap_err(), RenderError::ImageSize { width: 0, .. }));
    let mut v = good_view;
    v.camera.fx = f64::NAN;
    assert!(matches!(render(&scene, &v, &opts).unwrap_err(), RenderError::Focal { .. }));
    let few = [[0.5f64; 3]; 3];
    let e = render(&Scene { albedo: Albedo::PerVertex(&few), ..scene }, &good_view, &opts).unwrap_err();
    assert!(matches!(e, RenderError::Count { got: 3, expected: 4, .. }), "{e}");
    let tex = Image::new(2, 2, 1, 0.5f64);
    let uvs = [[0.0f32; 2]; 4];
    let e = render(
        &Scene { albedo: Albedo::Texture { uvs: &uvs, uv_triangles: &t, texture: &tex }, ..scene },
        &good_view,
        &opts,
    )
    .unwrap_err();
    assert!(matches!(e, RenderError::ImageShape { got: (2, 2, 1), .. }), "{e}");
    let bad_uv_tris = [[0u32, 1, 2], [0, 2, 9]];
    let tex3 = Image::new(2, 2, 3, 0.5f64);
    let e = render(
        &Scene { albedo: Albedo::Texture { uvs: &uvs, uv_triangles: &bad_uv_tris, texture: &tex3 }, ..scene },
        &good_view,
        &opts,
    )
    .unwrap_err();
    assert!(matches!(e, RenderError::UvIndex { index: 9, uvs: 4 }), "{e}");
    // Backward: a gradient image of the wrong size, a frame of another scene.
    let f = render(&scene, &good_view, &opts).unwrap();
    let g = Image::new(4, 4, 3, 1.0f64);
    let e = backward(&scene, &good_view, &f, &ImageGrads { rgb: Some(&g), depth: None }).unwrap_err();
    assert!(matches!(e, RenderError::ImageShape { what: "dL/d rgb", expected: (8, 8, 3), .. }), "{e}");
    let (p2, t2) = (vec![[0.0f64; 3]; 5], vec![[0u32, 1, 2]]);
    let other = Scene { positions: &p2, triangles: &t2, albedo: Albedo::Uniform([1.0; 3]) };
    assert!(matches!(
        backward(&other, &good_view, &f, &ImageGrads::default()).unwrap_err(),
        RenderError::FrameMismatch
    ));
    // UV rasterisation: no UVs; a mesh that fails validation keeps the source.
    let mesh = hifihead_core::TriMesh::new(p.iter().map(|q| q.map(|c| c as f32)).collect(), t.clone());
    assert!(matches!(rasterize_uv(&mesh, 8, 8, &UvOptions::default()).unwrap_err(), RenderError::NoUvs { .. }));
    let broken = hifihead_core::TriMesh::new(vec![[f32::NAN; 3]; 3], vec![[0, 1, 2]]);
    let e = rasterize_uv(&broken, 8, 8, &UvOptions::default()).unwrap_err();
    assert!(matches!(e, RenderError::InvalidMesh { mesh: 0, .. }), "{e}");
    assert!(e.source().is_some_and(|s| s.to_string().contains("non-finite")), "{e}");
}
