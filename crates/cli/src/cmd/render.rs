//! `hifihead render`: preview pictures of an avatar (GLB, glTF, OBJ or PLY).

use std::path::PathBuf;

use hifihead_render::preview::{
    contact_sheet, frame_camera, render_preview, PreviewMaterial, PreviewMesh, PreviewOptions,
};
use serde_json::json;

use crate::util::{CliError, CmdResult, Ctx, Outcome};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// An avatar GLB (also .gltf, .obj, .ply).
    pub avatar: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Head yaw in degrees (positive turns the nose to the image's right).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub yaw: f64,
    /// Head pitch in degrees (positive lifts the chin).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub pitch: f64,
    /// Side of each (square) view in pixels.
    #[arg(long, default_value_t = 512)]
    pub size: usize,
    /// Render K views around the head (yaw + i·360°/K) into one sheet.
    #[arg(long)]
    pub turntable: Option<usize>,
    /// Anti-aliasing: samples per pixel side.
    #[arg(long, default_value_t = 3)]
    pub supersample: usize,
    /// Field of view in degrees.
    #[arg(long, default_value_t = 25.0)]
    pub fov: f64,
}

pub fn run(args: &Args, ctx: &Ctx) -> CmdResult {
    if args.size == 0 || args.size > 8192 {
        return Err(CliError::usage(anyhow::anyhow!("--size must be between 1 and 8192, got {}", args.size)));
    }
    let k = args.turntable.unwrap_or(1);
    if k == 0 || k > 64 {
        return Err(CliError::usage(anyhow::anyhow!("--turntable must be between 1 and 64, got {k}")));
    }
    let scene = hifihead_export::read_scene(&args.avatar)
        .map_err(|e| CliError::usage(anyhow::anyhow!("reading the avatar: {e}")))?;
    let merged = scene.merged_mesh();
    if merged.positions.is_empty() {
        return Err(CliError::usage(anyhow::anyhow!("{}: the scene has no vertices", args.avatar.display())));
    }
    let meshes: Vec<PreviewMesh> = scene
        .nodes
        .iter()
        .map(|n| {
            let m = &n.material;
            let f = m.base_color_factor;
            PreviewMesh {
                mesh: &n.mesh,
                material: PreviewMaterial {
                    base_colour: [f[0], f[1], f[2]],
                    base_colour_texture: m.base_color_texture.as_ref(),
                    normal_texture: m.normal_texture.as_ref(),
                    roughness: m.roughness,
                    f0: 0.04,
                    ..Default::default()
                },
            }
        })
        .collect();
    let opts = PreviewOptions { supersample: args.supersample.clamp(1, 8), ..Default::default() };
    let mut views = Vec::new();
    let mut view_json = Vec::new();
    let pb = ctx.progress(k as u64, "render");
    for i in 0..k {
        let yaw = args.yaw + 360.0 * i as f64 / k as f64;
        let (cam, pose) = frame_camera(&merged.positions, args.size, yaw, args.pitch, args.fov);
        let img = render_preview(&meshes, &cam, &pose, &opts).map_err(|e| CliError::failure(anyhow::anyhow!(e)))?;
        views.push(img);
        view_json.push(json!({"yaw_deg": yaw, "pitch_deg": args.pitch}));
        pb.inc(1);
    }
    pb.finish_and_clear();
    let cols = if k <= 6 { k } else { (k as f64).sqrt().ceil() as usize };
    let sheet = if k == 1 { views.remove(0) } else { contact_sheet(&views, cols, opts.background) };
    hifihead_core::io::write_srgb(&args.out, &sheet)
        .map_err(|e| CliError::failure(anyhow::anyhow!("writing the picture: {e}")))?;
    let tris: usize = scene.nodes.iter().map(|n| n.mesh.triangle_count()).sum();
    let json = json!({
        "output": args.out.display().to_string(),
        "width": sheet.width(),
        "height": sheet.height(),
        "nodes": scene.nodes.iter().map(|n| n.name.clone()).collect::<Vec<_>>(),
        "triangles": tris,
        "views": view_json,
    });
    let text = format!(
        "wrote {} ({}×{}, {} view{}, {} nodes, {} triangles)",
        args.out.display(),
        sheet.width(),
        sheet.height(),
        k,
        if k == 1 { "" } else { "s" },
        scene.nodes.len(),
        tris
    );
    Ok(Outcome::new(json, text))
}
