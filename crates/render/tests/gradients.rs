//! Finite-difference tests of every gradient of `backward`, in f64.
//!
//! The loss is linear in the rendered images, L = Σ G_rgb · rgb + Σ G_z · depth with
//! fixed random G, so `backward` with upstream gradients G must return dL/dθ. The
//! finite differences re-evaluate L with [`reshade`] (the same pixels' triangle ids:
//! hard visibility, the function whose derivative `backward` claims), central
//! differences with h = 1e-6. Tolerance: per entry
//! |g − fd| ≤ 1e-4 · max(|g|, |fd|) + 1e-8 · max|g| (the absolute floor only absorbs
//! f64 round-off, ~1e-16 · |L| / h, on entries that are exactly or nearly zero).
#![allow(clippy::unwrap_used)]

use hifihead_core::{sh, Camera, Image, Pose};
use hifihead_render::{backward, render, reshade, shapes, Albedo, Cull, ImageGrads, RenderOptions, Scene, View};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Case {
    positions: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    albedo: Vec<[f64; 3]>,
    uvs: Vec<[f32; 2]>,
    uv_triangles: Vec<[u32; 3]>,
    texture: Image<f64>,
    view: View<f64>,
    g_rgb: Image<f64>,
    g_z: Image<f64>,
}

fn case(seed: u64) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = shapes::head_like(9, 12);
    let positions: Vec<[f64; 3]> =
        m.positions.iter().map(|p| p.map(|c| c as f64 + rng.gen_range(-0.004..0.004))).collect();
    let albedo = (0..positions.len()).map(|_| [rng.gen(), rng.gen(), rng.gen()]).collect();
    let mut light = sh::ambient(0.6);
    for v in light.iter_mut() {
        *v += rng.gen_range(-0.5..0.5);
    }
    let (w, h) = (40, 36);
    let yaw = rng.gen_range(-50.0..50.0);
    let pitch = rng.gen_range(-20.0..20.0);
    let roll = rng.gen_range(-10.0..10.0);
    let t = [rng.gen_range(-0.01..0.01), rng.gen_range(-0.01..0.01), rng.gen_range(0.45..0.6)];
    let view = View {
        camera: Camera::new(80.0, 82.0, 19.3, 17.6, w, h),
        camera_from_head: Pose::head_from_yaw_pitch_roll_deg(yaw, pitch, roll, t),
        sh: light,
    };
    let texture = Image::from_vec(7, 5, 3, (0..7 * 5 * 3).map(|_| rng.gen()).collect()).unwrap();
    let g_rgb = Image::from_vec(w, h, 3, (0..w * h * 3).map(|_| rng.gen_range(-1.0..1.0)).collect()).unwrap();
    let g_z = Image::from_vec(w, h, 1, (0..w * h).map(|_| rng.gen_range(-10.0..10.0)).collect()).unwrap();
    Case {
        positions,
        triangles: m.triangles,
        albedo,
        uvs: m.uvs,
        uv_triangles: m.uv_triangles,
        texture,
        view,
        g_rgb,
        g_z,
    }
}

fn loss(f: &hifihead_render::Frame<f64>, c: &Case) -> f64 {
    let mut l = 0.0;
    for (a, b) in f.rgb.data().iter().zip(c.g_rgb.data()) {
        l += a * b;
    }
    for (a, b) in f.depth.data().iter().zip(c.g_z.data()) {
        if a.is_finite() {
            l += a * b;
        }
    }
    l
}

fn assert_close(name: &str, g: &[f64], fd: &[f64]) {
    let gmax = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(gmax > 0.0, "{name}: all-zero gradient");
    let mut worst = 0.0f64;
    for (i, (&a, &b)) in g.iter().zip(fd).enumerate() {
        let tol = 1e-4 * a.abs().max(b.abs()) + 1e-8 * gmax;
        assert!((a - b).abs() <= tol, "{name}[{i}]: analytic {a} vs finite difference {b}");
        if a.abs() > 1e-3 * gmax {
            worst = worst.max((a - b).abs() / a.abs());
        }
    }
    eprintln!("{name}: {} entries, max relative error {worst:.2e}", g.len());
}

const H: f64 = 1e-6;

fn scene<'a>(c: &'a Case, pos: &'a [[f64; 3]], alb: &'a [[f64; 3]], tex: &'a Image<f64>, kind: u8) -> Scene<'a, f64> {
    let albedo = match kind {
        0 => Albedo::PerVertex(alb),
        1 => Albedo::Texture { uvs: &c.uvs, uv_triangles: &c.uv_triangles, texture: tex },
        _ => Albedo::Uniform(alb[0]),
    };
    Scene { positions: pos, triangles: &c.triangles, albedo }
}

fn check_case(seed: u64, kind: u8, cull: Cull) {
    let c = case(seed);
    let opts = RenderOptions { cull, ..Default::default() };
    let s = scene(&c, &c.positions, &c.albedo, &c.texture, kind);
    let f = render(&s, &c.view, &opts).unwrap();
    assert!(f.covered() > 300, "the head should fill the view: {}", f.covered());
    let ids = &f.triangle;
    let g = backward(&s, &c.view, &f, &ImageGrads { rgb: Some(&c.g_rgb), depth: Some(&c.g_z) }).unwrap();
    let eval = |pos: &[[f64; 3]], alb: &[[f64; 3]], tex: &Image<f64>, view: &View<f64>| {
        loss(&reshade(&scene(&c, pos, alb, tex, kind), view, &opts, ids).unwrap(), &c)
    };
    // The forward pass and the fixed-visibility re-evaluation agree exactly.
    assert_eq!(loss(&f, &c), eval(&c.positions, &c.albedo, &c.texture, &c.view));

    // Vertex positions (head frame).
    let mut fd = Vec::new();
    let mut an = Vec::new();
    for v in 0..c.positions.len() {
        for k in 0..3 {
            let mut p = c.positions.clone();
            p[v][k] += H;
            let lp = eval(&p, &c.albedo, &c.texture, &c.view);
            p[v][k] -= 2.0 * H;
            let lm = eval(&p, &c.albedo, &c.texture, &c.view);
            fd.push((lp - lm) / (2.0 * H));
            an.push(g.positions[v][k]);
        }
    }
    assert_close(&format!("positions (seed {seed}, albedo {kind})"), &an, &fd);

    // Albedo.
    match kind {
        0 => {
            let (mut fd, mut an) = (Vec::new(), Vec::new());
            for v in 0..c.albedo.len() {
                for k in 0..3 {
                    let mut a = c.albedo.clone();
                    a[v][k] += H;
                    let lp = eval(&c.positions, &a, &c.texture, &c.view);
                    a[v][k] -= 2.0 * H;
                    let lm = eval(&c.positions, &a, &c.texture, &c.view);
                    fd.push((lp - lm) / (2.0 * H));
                    an.push(g.albedo_vertex[v][k]);
                }
            }
            assert_close("albedo per vertex", &an, &fd);
        }
        1 => {
            let gt = g.albedo_texture.as_ref().unwrap();
            let (mut fd, mut an) = (Vec::new(), Vec::new());
            for i in 0..c.texture.data().len() {
                let mut t = c.texture.clone();
                t.data_mut()[i] += H;
                let lp = eval(&c.positions, &c.albedo, &t, &c.view);
                t.data_mut()[i] -= 2.0 * H;
                let lm = eval(&c.positions, &c.albedo, &t, &c.view);
                fd.push((lp - lm) / (2.0 * H));
                an.push(gt.data()[i]);
            }
            assert_close("albedo texture", &an, &fd);
        }
        _ => {
            let (mut fd, mut an) = (Vec::new(), Vec::new());
            for k in 0..3 {
                let mut a = c.albedo.clone();
                a[0][k] += H;
                let lp = eval(&c.positions, &a, &c.texture, &c.view);
                a[0][k] -= 2.0 * H;
                let lm = eval(&c.positions, &a, &c.texture, &c.view);
                fd.push((lp - lm) / (2.0 * H));
                an.push(g.albedo_uniform[k]);
            }
            assert_close("albedo uniform", &an, &fd);
        }
    }

    // SH coefficients.
    let (mut fd, mut an) = (Vec::new(), Vec::new());
    for k in 0..27 {
        let mut v = c.view;
        v.sh[k] += H;
        let lp = eval(&c.positions, &c.albedo, &c.texture, &v);
        v.sh[k] -= 2.0 * H;
        let lm = eval(&c.positions, &c.albedo, &c.texture, &v);
        fd.push((lp - lm) / (2.0 * H));
        an.push(g.sh[k]);
    }
    assert_close("sh", &an, &fd);

    // Pose [ω, t].
    let (mut fd, mut an) = (Vec::new(), Vec::new());
    let x0 = c.view.camera_from_head.params();
    for k in 0..6 {
        let mut v = c.view;
        let mut x = x0;
        x[k] += H;
        v.camera_from_head = Pose::from_params(x);
        let lp = eval(&c.positions, &c.albedo, &c.texture, &v);
        x[k] -= 2.0 * H;
        v.camera_from_head = Pose::from_params(x);
        let lm = eval(&c.positions, &c.albedo, &c.texture, &v);
        fd.push((lp - lm) / (2.0 * H));
        an.push(g.pose[k]);
    }
    assert_close("pose", &an, &fd);
}

#[test]
fn gradients_per_vertex_albedo() {
    for seed in 0..3 {
        check_case(seed, 0, Cull::Back);
    }
}

#[test]
fn gradients_texture_albedo() {
    for seed in 10..12 {
        check_case(seed, 1, Cull::Back);
    }
}

#[test]
fn gradients_uniform_albedo_no_culling() {
    check_case(20, 2, Cull::None);
}

#[test]
fn gradients_at_identity_rotation() {
    // ω = 0 exactly (the small-angle branch of dR/dω): a head facing away (+Z head =
    // +z camera) seen from behind.
    let mut c = case(30);
    c.view.camera_from_head = Pose::from_translation([0.0, 0.0, 0.5]);
    let s = Scene { positions: &c.positions, triangles: &c.triangles, albedo: Albedo::PerVertex(&c.albedo) };
    let opts = RenderOptions::default();
    let f = render(&s, &c.view, &opts).unwrap();
    let g = backward(&s, &c.view, &f, &ImageGrads { rgb: Some(&c.g_rgb), depth: Some(&c.g_z) }).unwrap();
    let (mut fd, mut an) = (Vec::new(), Vec::new());
    for k in 0..6 {
        let mut v = c.view;
        let mut x = v.camera_from_head.params();
        x[k] += H;
        v.camera_from_head = Pose::from_params(x);
        let lp = loss(&reshade(&s, &v, &opts, &f.triangle).unwrap(), &c);
        x[k] -= 2.0 * H;
        v.camera_from_head = Pose::from_params(x);
        let lm = loss(&reshade(&s, &v, &opts, &f.triangle).unwrap(), &c);
        fd.push((lp - lm) / (2.0 * H));
        an.push(g.pose[k]);
    }
    assert_close("pose at ω = 0", &an, &fd);
}

#[test]
fn full_rerender_matches_when_visibility_is_unchanged() {
    // Re-rendering (visibility recomputed) gives the same finite differences as long as
    // no pixel changes triangle — the snapped rasteriser makes that the usual case.
    let c = case(40);
    let opts = RenderOptions::default();
    let s = Scene { positions: &c.positions, triangles: &c.triangles, albedo: Albedo::PerVertex(&c.albedo) };
    let f = render(&s, &c.view, &opts).unwrap();
    let g = backward(&s, &c.view, &f, &ImageGrads { rgb: Some(&c.g_rgb), depth: Some(&c.g_z) }).unwrap();
    let mut checked = 0;
    for v in (0..c.positions.len()).step_by(3) {
        let mut p = c.positions.clone();
        p[v][0] += H;
        let fp = render(&Scene { positions: &p, ..s }, &c.view, &opts).unwrap();
        p[v][0] -= 2.0 * H;
        let fm = render(&Scene { positions: &p, ..s }, &c.view, &opts).unwrap();
        if fp.triangle != f.triangle || fm.triangle != f.triangle {
            continue;
        }
        let fd = (loss(&fp, &c) - loss(&fm, &c)) / (2.0 * H);
        let a = g.positions[v][0];
        assert!((a - fd).abs() <= 1e-4 * a.abs().max(fd.abs()) + 1e-6, "vertex {v}: {a} vs {fd}");
        checked += 1;
    }
    assert!(checked > 10, "visibility changed for most perturbations");
}

#[test]
fn f32_matches_f64() {
    let c = case(50);
    let opts = RenderOptions::default();
    let s = Scene { positions: &c.positions, triangles: &c.triangles, albedo: Albedo::PerVertex(&c.albedo) };
    let f = render(&s, &c.view, &opts).unwrap();
    let g = backward(&s, &c.view, &f, &ImageGrads { rgb: Some(&c.g_rgb), depth: Some(&c.g_z) }).unwrap();
    let p32: Vec<[f32; 3]> = c.positions.iter().map(|p| p.map(|v| v as f32)).collect();
    let a32: Vec<[f32; 3]> = c.albedo.iter().map(|p| p.map(|v| v as f32)).collect();
    let v32 =
        View { camera: c.view.camera, camera_from_head: c.view.camera_from_head, sh: c.view.sh.map(|v| v as f32) };
    let s32 = Scene { positions: &p32, triangles: &c.triangles, albedo: Albedo::PerVertex(&a32) };
    let f32_ = render(&s32, &v32, &opts).unwrap();
    assert_eq!(f32_.triangle, f.triangle);
    let gr = c.g_rgb.map(|v| v as f32);
    let gz = c.g_z.map(|v| v as f32);
    let g32 = backward(&s32, &v32, &f32_, &ImageGrads { rgb: Some(&gr), depth: Some(&gz) }).unwrap();
    let gmax = g.positions.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    for (a, b) in g.positions.iter().flatten().zip(g32.positions.iter().flatten()) {
        assert!((a - *b as f64).abs() < 1e-3 * gmax, "{a} vs {b}");
    }
    for k in 0..6 {
        assert!((g.pose[k] - g32.pose[k] as f64).abs() < 1e-3 * g.pose[k].abs().max(1.0));
    }
}
