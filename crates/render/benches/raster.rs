//! Rasteriser benchmarks: a 35,100-triangle closed head-like mesh.
//! `cargo bench -p hifihead-render --bench raster -- --warm-up-time 1 --measurement-time 3`
//! Groups: `forward_300` / `forward_backward_300` (fitting resolution, head filling the
//! 300×300 crop; `_tex512` with a 512² albedo texture as in the paper's fit), `forward_640x480` (capture resolution, head at 0.5 m), each on all
//! threads and on one thread (`_1t`).

use criterion::{criterion_group, criterion_main, Criterion};
use hifihead_core::{sh, Camera, Image, Pose};
use hifihead_render::{backward, render, shapes, Albedo, ImageGrads, RenderOptions, Scene, View};

fn setup() -> (hifihead_core::TriMesh, Vec<[f32; 3]>, [f32; 27]) {
    let mesh = shapes::head_like(118, 150);
    let albedo = mesh.positions.iter().map(|p| [0.6 + p[0], 0.5 + p[1], 0.4]).collect();
    let mut light = sh::ambient(0.5);
    let key = sh::directional([0.3, -0.5, -1.0], 4.0);
    for c in 0..3 {
        for k in 0..9 {
            light[c * 9 + k] += key[k];
        }
    }
    (mesh, albedo, light.map(|v| v as f32))
}

fn bench(c: &mut Criterion) {
    let (mesh, albedo, sh) = setup();
    let scene = Scene { positions: &mesh.positions, triangles: &mesh.triangles, albedo: Albedo::PerVertex(&albedo) };
    let pose = Pose::head_from_yaw_pitch_roll_deg(20.0, 5.0, 0.0, [0.0, 0.0, 0.5]);
    let v300 = View { camera: Camera::new(700.0, 700.0, 149.5, 149.5, 300, 300), camera_from_head: pose, sh };
    let v640 = View { camera: Camera::new(500.0, 500.0, 319.5, 239.5, 640, 480), camera_from_head: pose, sh };
    let opts = RenderOptions::default();
    let g_rgb = Image::new(300, 300, 3, 0.01f32);
    let g_z = Image::new(300, 300, 1, 0.1f32);
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("thread pool");
    let tex = Image::new(512, 512, 3, 0.6f32);
    let tscene =
        Scene { albedo: Albedo::Texture { uvs: &mesh.uvs, uv_triangles: &mesh.uv_triangles, texture: &tex }, ..scene };
    let f = render(&scene, &v300, &opts).expect("render");
    eprintln!("300×300: {} pixels covered; threads {}", f.covered(), rayon::current_num_threads());
    for (suffix, single) in [("", false), ("_1t", true)] {
        let run = |f: &mut (dyn FnMut() + Send)| if single { one.install(f) } else { f() };
        c.bench_function(&format!("forward_300{suffix}"), |b| {
            b.iter(|| run(&mut || drop(std::hint::black_box(render(&scene, &v300, &opts)))))
        });
        c.bench_function(&format!("forward_backward_300{suffix}"), |b| {
            b.iter(|| {
                run(&mut || {
                    let f = render(&scene, &v300, &opts).expect("render");
                    let g = backward(&scene, &v300, &f, &ImageGrads { rgb: Some(&g_rgb), depth: Some(&g_z) });
                    drop(std::hint::black_box(g));
                })
            })
        });
        c.bench_function(&format!("forward_backward_300_tex512{suffix}"), |b| {
            b.iter(|| {
                run(&mut || {
                    let f = render(&tscene, &v300, &opts).expect("render");
                    let g = backward(&tscene, &v300, &f, &ImageGrads { rgb: Some(&g_rgb), depth: Some(&g_z) });
                    drop(std::hint::black_box(g));
                })
            })
        });
        c.bench_function(&format!("forward_640x480{suffix}"), |b| {
            b.iter(|| run(&mut || drop(std::hint::black_box(render(&scene, &v640, &opts)))))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
