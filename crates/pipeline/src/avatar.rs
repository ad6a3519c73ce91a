//! Writing an avatar folder's mesh files, the one way for every job: `avatar.obj`
//! (the head only; with maps, `avatar.mtl` naming them) and `albedo.png` (+
//! `normal.png`) beside it (where `hifihead eval` looks for them), `avatar.glb` with
//! every node (head with its material, maps and morph targets, eyes, teeth, hair, ...),
//! and `preview.png` (front, three-quarter, profile).

use std::path::Path;

use hifihead_core::{io, Image, TriMesh};
use hifihead_export::{Material, Node, Scene};

use crate::{PipelineError, Result};

/// A head node called `head` with the `skin` material, `albedo` as base colour and
/// `normal` as its tangent-space normal map.
pub fn head_node(mesh: &TriMesh, albedo: Option<&Image<f32>>, normal: Option<&Image<f32>>) -> Node {
    let mut node = Node::new("head", mesh.clone());
    node.material = Material {
        name: "skin".into(),
        base_color_texture: albedo.cloned(),
        normal_texture: normal.cloned(),
        roughness: 0.55,
        ..Default::default()
    };
    node
}

/// Writes `avatar.obj` (the head node; with maps, `avatar.mtl` naming `albedo.png`
/// (`map_Kd`) and `normal.png` (`norm`)), `albedo.png` and `normal.png` (its maps, when
/// it has them), `avatar.glb` (all nodes; MikkTSpace tangents where there is a normal
/// map) and `preview.png` into `dir`. `nodes[0]` is the head. The three are written
/// in parallel.
pub fn write_avatar(dir: &Path, nodes: Vec<Node>) -> Result<()> {
    if nodes.is_empty() {
        return Err(PipelineError::Options("an avatar needs a head node".into()));
    }
    let mut scene = Scene { nodes, ..Default::default() };
    for n in &mut scene.nodes {
        if n.mesh.normals.is_empty() {
            n.mesh.compute_normals();
        }
    }
    let timed = |f: &dyn Fn() -> Result<()>| {
        let t = std::time::Instant::now();
        f().map(|()| t.elapsed().as_secs_f64())
    };
    let (head_files, (glb, preview)) = rayon::join(
        || timed(&|| write_head_files(dir, &scene.nodes[0])),
        || {
            rayon::join(
                || timed(&|| Ok(hifihead_export::write_scene(dir.join("avatar.glb"), &scene)?)),
                || timed(&|| write_preview(&scene.nodes, &dir.join("preview.png"))),
            )
        },
    );
    let (t_obj, t_glb, t_preview) = (head_files?, glb?, preview?);
    tracing::info!("export (in parallel): obj + maps {t_obj:.3} s, glb {t_glb:.3} s, preview {t_preview:.3} s");
    Ok(())
}

/// `avatar.obj` (+ `avatar.mtl`), `albedo.png` and `normal.png` of the head node.
fn write_head_files(dir: &Path, head: &Node) -> Result<()> {
    let mesh = &head.mesh;
    let (albedo, normal) = (&head.material.base_color_texture, &head.material.normal_texture);
    if albedo.is_some() || normal.is_some() {
        let mtl = hifihead_export::obj::ObjMaterial {
            name: "skin".into(),
            diffuse_map: albedo.as_ref().map(|_| "albedo.png".into()),
            normal_map: normal.as_ref().map(|_| "normal.png".into()),
            ..Default::default()
        };
        hifihead_export::obj::write_obj(dir.join("avatar.obj"), mesh, Some(&mtl))?;
    } else {
        hifihead_export::write_mesh(dir.join("avatar.obj"), mesh)?;
    }
    if let Some(a) = albedo {
        io::write_srgb(dir.join("albedo.png"), a).map_err(PipelineError::write("export"))?;
    }
    if let Some(n) = normal {
        // Stored values (n + 1) / 2, no sRGB curve.
        let bytes = n.map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
        io::write_u8(dir.join("normal.png"), &bytes).map_err(PipelineError::write("export"))?;
    }
    Ok(())
}

/// Front, three-quarter and profile views of the opaque nodes side by side.
pub fn write_preview(nodes: &[Node], path: &Path) -> Result<()> {
    let sheet = preview_sheet(nodes, &[0.0, 35.0, 90.0], 384)?;
    io::write_srgb(path, &sheet).map_err(PipelineError::write("preview"))
}

/// The opaque and alpha-tested nodes (hair cards cut out by their texture's alpha;
/// blended ones such as the cornea are left out) rendered at each
/// yaw (degrees), framed on the first node, in one row; 2×2 supersampling (3×3 costs
/// twice as much and is not visibly better at these sizes).
pub fn preview_sheet(nodes: &[Node], yaws_deg: &[f64], size: usize) -> Result<Image<f32>> {
    use hifihead_render::preview::{
        contact_sheet, frame_camera, render_preview, PreviewAlpha, PreviewMaterial, PreviewMesh, PreviewOptions,
    };
    let opaque: Vec<&Node> =
        nodes.iter().filter(|n| n.material.alpha_mode != hifihead_export::AlphaMode::Blend).collect();
    let Some(first) = opaque.first() else {
        return Err(PipelineError::Options("nothing to preview".into()));
    };
    let meshes: Vec<PreviewMesh> = opaque
        .iter()
        .map(|n| {
            let c = n.material.base_color_factor;
            PreviewMesh {
                mesh: &n.mesh,
                material: PreviewMaterial {
                    base_colour: [c[0], c[1], c[2]],
                    base_colour_texture: n.material.base_color_texture.as_ref(),
                    normal_texture: n.material.normal_texture.as_ref(),
                    roughness: n.material.roughness,
                    alpha: match n.material.alpha_mode {
                        hifihead_export::AlphaMode::Mask(cutoff) => PreviewAlpha::Mask(cutoff),
                        _ => PreviewAlpha::Opaque,
                    },
                    ..Default::default()
                },
            }
        })
        .collect();
    let opts = PreviewOptions { supersample: 2, ..Default::default() };
    let mut views = Vec::new();
    for &yaw in yaws_deg {
        let (cam, pose) = frame_camera(&first.mesh.positions, size, yaw, 0.0, 30.0);
        views.push(render_preview(&meshes, &cam, &pose, &opts)?);
    }
    Ok(contact_sheet(&views, yaws_deg.len().max(1), opts.background))
}

/// Writes a JSON value atomically.
pub fn write_json(path: &Path, value: &serde_json::Value, stage: &'static str) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    io::write_atomic(path, |p| std::fs::write(p, text.as_bytes()).map_err(|e| hifihead_core::CoreError::io(p, e)))
        .map_err(PipelineError::write(stage))
}
