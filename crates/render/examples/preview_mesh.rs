//! Preview of any mesh file with optional colour / normal maps, from several angles:
//! `cargo run --release -p hifihead-render --example preview_mesh -- MESH OUT.png [COLOUR] [NORMAL]`.
//! (The CLI's `hifihead render` does the same for the materials stored in a GLB.)

use hifihead_core::io::{read_rgb8, read_rgb_linear, write_srgb};
use hifihead_core::Image;
use hifihead_render::preview::{
    contact_sheet, frame_camera, render_preview, PreviewMaterial, PreviewMesh, PreviewOptions,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        return Err("usage: preview_mesh MESH OUT.png [COLOUR] [NORMAL]".into());
    }
    let mesh = hifihead_export::read_mesh(&args[1])?;
    let colour = args.get(3).map(read_rgb_linear).transpose()?;
    // Normal maps hold raw values (no sRGB curve).
    let normal: Option<Image<f32>> = args.get(4).map(read_rgb8).transpose()?.map(|i| i.map(|v| v as f32 / 255.0));
    let mat = PreviewMaterial {
        base_colour: if colour.is_some() { [1.0; 3] } else { [0.8; 3] },
        base_colour_texture: colour.as_ref(),
        normal_texture: normal.as_ref(),
        roughness: 0.5,
        f0: 0.028,
        ..Default::default()
    };
    let mut views = Vec::new();
    // PREVIEW_SIZE and PREVIEW_FRONT_ONLY=1 for close-ups.
    let size = std::env::var("PREVIEW_SIZE").ok().and_then(|v| v.parse().ok()).unwrap_or(384);
    let mut angles = vec![(0.0, 0.0), (35.0, 0.0), (-80.0, 0.0), (20.0, 25.0)];
    if std::env::var("PREVIEW_FRONT_ONLY").is_ok() {
        angles.truncate(1);
    }
    for (yaw, pitch) in angles {
        let (cam, pose) = frame_camera(&mesh.positions, size, yaw, pitch, 25.0);
        views.push(render_preview(
            &[PreviewMesh { mesh: &mesh, material: mat }],
            &cam,
            &pose,
            &PreviewOptions::default(),
        )?);
        if normal.is_some() {
            let flat = PreviewMaterial { normal_texture: None, ..mat };
            views.push(render_preview(
                &[PreviewMesh { mesh: &mesh, material: flat }],
                &cam,
                &pose,
                &PreviewOptions::default(),
            )?);
        }
    }
    write_srgb(&args[2], &contact_sheet(&views, 4, [0.0; 3]))?;
    // UV_OUT=path.png: the UV raster's normals (inside) with gutters in grey and empty texels black.
    if let (Ok(path), true) = (std::env::var("UV_OUT"), mesh.has_uvs()) {
        let uv =
            hifihead_render::uv::rasterize_uv(&mesh, 1024, 1024, &hifihead_render::uv::UvOptions { dilate_px: 4 })?;
        let mut img = Image::new(1024, 1024, 3, 0.0f32);
        for y in 0..1024 {
            for x in 0..1024 {
                let n = uv.normal.pixel(x, y);
                let c = match uv.coverage.get(x, y, 0) {
                    1 => [n[0] * 0.5 + 0.5, n[1] * 0.5 + 0.5, n[2] * 0.5 + 0.5],
                    2 => [0.3, 0.3, 0.3],
                    _ => [0.0; 3],
                };
                img.pixel_mut(x, y).copy_from_slice(&c);
            }
        }
        write_srgb(path, &img)?;
    }
    Ok(())
}
