//! Writes pictures of the differentiable renderer's output for a procedural head:
//! `cargo run -p hifihead-render --example pictures --release -- OUT_DIR`.

use hifihead_core::{io::write_srgb, sh, Camera, Image, Pose};
use hifihead_render::{render, shapes, Albedo, Outputs, RenderOptions, Scene, View};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| ".".into()));
    std::fs::create_dir_all(&out)?;
    let mesh = shapes::head_like(118, 150);
    let mut light = sh::ambient(0.3);
    let key = sh::directional([-0.5, -0.6, -1.0], 6.0); // camera frame: up-left, towards the camera
    for c in 0..3 {
        for k in 0..9 {
            light[c * 9 + k] += key[k];
        }
    }
    let sh = light.map(|v| v as f32);
    let albedo: Vec<[f32; 3]> =
        mesh.positions.iter().map(|p| [0.7 + 2.0 * p[1].max(0.0), 0.5, 0.4 + 2.0 * p[0].abs()]).collect();
    let scene = Scene { positions: &mesh.positions, triangles: &mesh.triangles, albedo: Albedo::PerVertex(&albedo) };
    let opts = RenderOptions { background: [0.1, 0.1, 0.15], outputs: Outputs::ALL, ..Default::default() };
    for (yaw, pitch) in [(0.0, 0.0), (40.0, 0.0), (-70.0, 10.0), (180.0, 0.0), (0.0, 60.0)] {
        let view = View {
            camera: Camera::new(600.0, 600.0, 149.5, 149.5, 300, 300),
            camera_from_head: Pose::head_from_yaw_pitch_roll_deg(yaw, pitch, 0.0, [0.0, 0.0, 0.6]),
            sh,
        };
        let f = render(&scene, &view, &opts)?;
        write_srgb(out.join(format!("rgb_y{yaw}_p{pitch}.png")), &f.rgb)?;
        if let Some(n) = &f.normal {
            write_srgb(out.join(format!("normal_y{yaw}_p{pitch}.png")), &n.map(|v| (v * 0.5 + 0.5).powf(2.2)))?;
        }
        let (lo, hi) = f
            .depth
            .data()
            .iter()
            .filter(|z| z.is_finite())
            .fold((f32::MAX, f32::MIN), |a, &z| (a.0.min(z), a.1.max(z)));
        let d: Image<f32> = f.depth.map(|z| if z.is_finite() { ((hi - z) / (hi - lo)).powf(2.2) } else { 0.0 });
        write_srgb(out.join(format!("depth_y{yaw}_p{pitch}.png")), &d)?;
        println!("yaw {yaw} pitch {pitch}: {} px covered, depth {lo:.3}..{hi:.3} m", f.covered());
    }
    Ok(())
}
