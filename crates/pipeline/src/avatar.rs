//! Writing an avatar folder's mesh files, the one way for every job: `avatar.obj`
//! (+ `.mtl`) and `albedo.png` (+ `normal.png`) beside it (where `hifihead eval` looks
//! for them), `avatar.glb` with the albedo as base colour (and the normal map), and
//! `preview.png` (three views).

use std::path::Path;

use hifihead_core::{io, Image, TriMesh};
use hifihead_export::{Material, Node, Scene};

use crate::{PipelineError, Result};

/// Writes `avatar.obj`, `albedo.png` (when given), `avatar.glb` and `preview.png` into `dir`.
pub fn write_avatar(dir: &Path, mesh: &TriMesh, albedo: Option<&Image<f32>>) -> Result<()> {
    write_avatar_maps(dir, mesh, albedo, None)
}

/// [`write_avatar`] with a tangent-space normal map too (`normal.png`, stored values
/// `(n + 1) / 2`, no sRGB curve; MikkTSpace tangents in the GLB). With a map, the OBJ
/// gets `avatar.mtl` naming `albedo.png` (`map_Kd`) and `normal.png` (`norm`).
pub fn write_avatar_maps(
    dir: &Path,
    mesh: &TriMesh,
    albedo: Option<&Image<f32>>,
    normal: Option<&Image<f32>>,
) -> Result<()> {
    let mut mesh = mesh.clone();
    if mesh.normals.is_empty() {
        mesh.compute_normals();
    }
    if albedo.is_some() || normal.is_some() {
        let mtl = hifihead_export::obj::ObjMaterial {
            name: "skin".into(),
            diffuse_map: albedo.map(|_| "albedo.png".into()),
            normal_map: normal.map(|_| "normal.png".into()),
            ..Default::default()
        };
        hifihead_export::obj::write_obj(dir.join("avatar.obj"), &mesh, Some(&mtl))?;
    } else {
        hifihead_export::write_mesh(dir.join("avatar.obj"), &mesh)?;
    }
    if let Some(a) = albedo {
        io::write_srgb(dir.join("albedo.png"), a).map_err(PipelineError::write("export"))?;
    }
    if let Some(n) = normal {
        let bytes = n.map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
        io::write_u8(dir.join("normal.png"), &bytes).map_err(PipelineError::write("export"))?;
    }
    let mut node = Node::new("head", mesh.clone());
    node.material = Material {
        name: "skin".into(),
        base_color_texture: albedo.cloned(),
        normal_texture: normal.cloned(),
        ..Default::default()
    };
    hifihead_export::write_scene(dir.join("avatar.glb"), &Scene { nodes: vec![node] })?;
    write_preview_maps(&mesh, albedo, normal, &dir.join("preview.png"))
}

/// Three views (−35°, 0°, +35° yaw) of the head side by side.
pub fn write_preview(mesh: &TriMesh, albedo: Option<&Image<f32>>, path: &Path) -> Result<()> {
    write_preview_maps(mesh, albedo, None, path)
}

/// [`write_preview`] with an optional tangent-space normal map.
pub fn write_preview_maps(
    mesh: &TriMesh,
    albedo: Option<&Image<f32>>,
    normal: Option<&Image<f32>>,
    path: &Path,
) -> Result<()> {
    use hifihead_render::preview::{
        contact_sheet, frame_camera, render_preview, PreviewMaterial, PreviewMesh, PreviewOptions,
    };
    let material =
        PreviewMaterial { base_colour_texture: albedo, normal_texture: normal, roughness: 0.55, ..Default::default() };
    let opts = PreviewOptions::default();
    let mut views = Vec::new();
    for yaw in [-35.0, 0.0, 35.0] {
        let (cam, pose) = frame_camera(&mesh.positions, 384, yaw, 0.0, 30.0);
        let img = render_preview(&[PreviewMesh { mesh, material }], &cam, &pose, &opts)?;
        views.push(img);
    }
    let sheet = contact_sheet(&views, 3, opts.background);
    io::write_srgb(path, &sheet).map_err(PipelineError::write("preview"))
}

/// Writes a JSON value atomically.
pub fn write_json(path: &Path, value: &serde_json::Value, stage: &'static str) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    io::write_atomic(path, |p| std::fs::write(p, text.as_bytes()).map_err(|e| hifihead_core::CoreError::io(p, e)))
        .map_err(PipelineError::write(stage))
}
