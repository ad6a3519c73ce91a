//! Writes pictures of the differentiable renderer's output for a procedural head:
//! `cargo run -p hifihead-render --example pictures --release -- OUT_DIR`.

use hifihead_core::{io::write_srgb, sh, Camera, Image, Pose};
use hifihead_render::preview::{
    contact_sheet, frame_camera, render_preview, PreviewMaterial, PreviewMesh, PreviewOptions,
};
use hifihead_render::uv::{rasterize_uv, UvOptions};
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
    // Preview: a texture with stripes and a normal map of bumps baked through the UV raster.
    let (tw, th) = (512, 512);
    let uvmap = rasterize_uv(&mesh, tw, th, &UvOptions::default())?;
    let mut albedo_tex = Image::new(tw, th, 3, 0.0f32);
    let mut normal_tex = Image::new(tw, th, 3, 0.5f32);
    for y in 0..th {
        for x in 0..tw {
            let p = uvmap.position.pixel(x, y);
            let stripe = if ((p[1] * 60.0).floor() as i32) % 2 == 0 { 1.0 } else { 0.85 };
            albedo_tex.pixel_mut(x, y).copy_from_slice(&[0.62 * stripe, 0.42 * stripe, 0.33 * stripe]);
            // Tangent-space bumps: a height field h = sin(a u) sin(b v), normal ∝ (−∂h/∂u, +∂h/∂v, 1)
            // (+Y of the map points to the top of the texture, i.e. −v).
            let (u, v) = ((x as f32 + 0.5) / tw as f32, (y as f32 + 0.5) / th as f32);
            let (a, b) = (2.0 * std::f32::consts::PI * 40.0, 2.0 * std::f32::consts::PI * 20.0);
            let k = 0.004;
            let dhdu = k * a * (a * u).cos() * (b * v).sin();
            let dhdv = k * b * (a * u).sin() * (b * v).cos();
            let n = [-dhdu, dhdv, 1.0];
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            normal_tex.pixel_mut(x, y).copy_from_slice(&[
                n[0] / l * 0.5 + 0.5,
                n[1] / l * 0.5 + 0.5,
                n[2] / l * 0.5 + 0.5,
            ]);
        }
    }
    write_srgb(out.join("uv_position.png"), &uvmap.position.map(|v| (v * 4.0 + 0.5).clamp(0.0, 1.0)))?;
    let mut views = Vec::new();
    for (yaw, pitch) in [(0.0, 0.0), (45.0, 0.0), (-90.0, 0.0), (180.0, 20.0)] {
        let (cam, pose) = frame_camera(&mesh.positions, 320, yaw, pitch, 25.0);
        let plain = PreviewMesh {
            mesh: &mesh,
            material: PreviewMaterial { base_colour_texture: Some(&albedo_tex), ..Default::default() },
        };
        let bumpy = PreviewMesh {
            mesh: &mesh,
            material: PreviewMaterial {
                base_colour_texture: Some(&albedo_tex),
                normal_texture: Some(&normal_tex),
                roughness: 0.45,
                f0: 0.04,
                ..Default::default()
            },
        };
        views.push(render_preview(&[plain], &cam, &pose, &PreviewOptions::default())?);
        views.push(render_preview(&[bumpy], &cam, &pose, &PreviewOptions::default())?);
    }
    write_srgb(out.join("preview_sheet.png"), &contact_sheet(&views, 4, [0.0; 3]))?;
    // The same head as a GLB (through hifihead-export) for `hifihead render`.
    let mut node = hifihead_export::Node::new("head", mesh.clone());
    node.material.base_color_texture = Some(albedo_tex.clone());
    node.material.normal_texture = Some(normal_tex.clone());
    hifihead_export::glb::write_glb(
        out.join("head_like.glb"),
        &hifihead_export::Scene { nodes: vec![node], ..Default::default() },
    )?;
    Ok(())
}
