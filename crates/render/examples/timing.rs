//! Rough per-stage timings (single thread): `cargo run --release -p hifihead-render --example timing`.
use hifihead_core::Image;
use hifihead_core::{sh, Camera, Pose};
use hifihead_render::{backward, rasterize, render, shapes, Albedo, Cull, ImageGrads, RenderOptions, Scene, View};
use std::time::Instant;

fn main() {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
    pool.install(|| {
        let mesh = shapes::head_like(118, 150);
        let albedo: Vec<[f32; 3]> = mesh.positions.iter().map(|p| [0.6 + p[0], 0.5 + p[1], 0.4]).collect();
        let sh = sh::ambient(1.0).map(|v| v as f32);
        let pose = Pose::head_from_yaw_pitch_roll_deg(20.0, 5.0, 0.0, [0.0, 0.0, 0.5]);
        let cam = Camera::new(700.0, 700.0, 149.5, 149.5, 300, 300);
        let tex = Image::new(512, 512, 3, 0.6f32);
        let albedo = if std::env::var("TIMING_TEX").is_ok() {
            Albedo::Texture { uvs: &mesh.uvs, uv_triangles: &mesh.uv_triangles, texture: &tex }
        } else {
            Albedo::PerVertex(&albedo)
        };
        let scene = Scene { positions: &mesh.positions, triangles: &mesh.triangles, albedo };
        let view = View { camera: cam, camera_from_head: pose, sh };
        let pc: Vec<[f32; 3]> = mesh
            .positions
            .iter()
            .map(|p| {
                let q = pose.transform_point([p[0] as f64, p[1] as f64, p[2] as f64]);
                [q[0] as f32, q[1] as f32, q[2] as f32]
            })
            .collect();
        let n: usize = std::env::var("TIMING_N").ok().and_then(|v| v.parse().ok()).unwrap_or(200);
        let t = Instant::now();
        for _ in 0..n {
            std::hint::black_box(rasterize(&pc, &mesh.triangles, &cam, Cull::Back, 0.01));
        }
        println!("rasterize: {:.3} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
        let t = Instant::now();
        for _ in 0..n {
            std::hint::black_box(render(&scene, &view, &RenderOptions::default()).ok());
        }
        println!("render: {:.3} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
        let f = render(&scene, &view, &RenderOptions::default()).expect("render");
        let g_rgb = Image::new(300, 300, 3, 0.01f32);
        let g_z = Image::new(300, 300, 1, 0.1f32);
        let t = Instant::now();
        for _ in 0..n {
            std::hint::black_box(
                backward(&scene, &view, &f, &ImageGrads { rgb: Some(&g_rgb), depth: Some(&g_z) }).ok(),
            );
        }
        println!("backward: {:.3} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
    });
}
