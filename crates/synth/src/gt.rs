//! The `gt/` folder of a synthetic capture (DESIGN §6), written by [`crate::synthesize`]
//! and read by `hifihead-eval`:
//!
//! ```text
//! gt/mesh.obj         the subject in the head frame (metres), with UVs when it has them
//! gt/albedo.png       sRGB albedo in the mesh's UV layout (only when the albedo is a texture)
//! gt/face_mask.json   {"vertices": [i, ...]}: the face region (vertex indices of mesh.obj)
//! gt/landmarks3d.json 68 iBUG landmarks [[x, y, z], ...] in the head frame, neutral, or null
//! gt/subject.json     {"kind", "notes", "has_blendshapes", ...}
//! gt/frames.json      [{"frame", "camera_from_head": {"rotation", "translation"}, "matrix",
//!                       "yaw_deg", "pitch_deg", "roll_deg", "distance_m",
//!                       "landmarks": [[u, v] × 68] | null, "blink", "mouth_open", "blur"}]
//! ```
//! `blink` and `mouth_open` are the blendshape weights used (0–1), `blur` the motion
//! blur length in pixels (0 = sharp).

use std::io::Write;
use std::path::Path;

use hifihead_core::{Image, Pose, TriMesh};
use serde::{Deserialize, Serialize};

use crate::{Result, SynthError};

/// One entry of `frames.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FrameTruth {
    pub frame: usize,
    pub camera_from_head: Pose,
    /// Row-major 4×4 of `camera_from_head`.
    pub matrix: [[f64; 4]; 4],
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    pub roll_deg: f64,
    pub distance_m: f64,
    pub landmarks: Option<Vec<[f64; 2]>>,
    pub blink: f64,
    pub mouth_open: f64,
    pub blur: f64,
}

/// `gt/face_mask.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FaceMask {
    pub vertices: Vec<u32>,
}

/// Everything in `gt/` (frames excluded).
#[derive(Clone, Debug)]
pub struct GroundTruthFiles {
    pub mesh: TriMesh,
    pub face: Vec<u32>,
    pub landmarks3d: Option<Vec<[f64; 3]>>,
    /// Linear RGB.
    pub albedo: Option<Image<f32>>,
    pub frames: Vec<FrameTruth>,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> SynthError {
    SynthError::Io(format!("{}: {e}", path.display()))
}

/// Writes the ground-truth mesh (OBJ through `hifihead-export`, UVs included).
pub fn write_obj(path: &Path, mesh: &TriMesh) -> Result<()> {
    hifihead_export::write_mesh(path, mesh).map_err(|e| SynthError::Io(e.to_string()))
}

/// Reads a mesh file (OBJ, PLY, GLB, glTF) through `hifihead-export`, with normals.
pub fn read_mesh(path: &Path) -> Result<TriMesh> {
    let mut m = hifihead_export::read_mesh(path).map_err(|e| SynthError::Input(e.to_string()))?;
    m.validate().map_err(|e| SynthError::Input(format!("{}: {e}", path.display())))?;
    if m.normals.len() != m.positions.len() {
        m.compute_normals();
    }
    Ok(m)
}

/// Reads a subject mesh with its base-colour texture when it has one (GLB/glTF
/// materials, OBJ `map_Kd`); the nodes are merged and the first textured node's
/// texture is used (linear RGB).
pub fn read_subject(path: &Path) -> Result<(TriMesh, Option<Image<f32>>)> {
    let scene = hifihead_export::read_scene(path).map_err(|e| SynthError::Input(e.to_string()))?;
    let mut mesh = scene.merged_mesh();
    mesh.validate().map_err(|e| SynthError::Input(format!("{}: {e}", path.display())))?;
    mesh.compute_normals();
    let tex = scene.nodes.iter().find_map(|n| n.material.base_color_texture.clone()).map(|t| {
        if t.channels() == 3 {
            t
        } else {
            let (w, h) = t.dims();
            let c = t.channels();
            let data: Vec<f32> = (0..w * h).flat_map(|i| [0, 1, 2].map(|k| t.data()[i * c + k.min(c - 1)])).collect();
            Image::from_vec(w, h, 3, data).unwrap_or_else(|_| Image::new(w, h, 3, 0.5))
        }
    });
    // A texture beside the file (e.g. a GLB whose colour map ships as color.jpg).
    let tex = tex.or_else(|| {
        if !mesh.has_uvs() {
            return None;
        }
        let dir = path.parent()?;
        let stem = path.file_stem()?.to_string_lossy().into_owned();
        ["color", "albedo", "texture", "diffuse", stem.as_str()]
            .iter()
            .flat_map(|n| ["png", "jpg", "jpeg"].map(|e| dir.join(format!("{n}.{e}"))))
            .find(|p| p.is_file())
            .and_then(|p| hifihead_core::io::read_rgb_linear(p).ok())
            .map(|t| {
                // A loose texture beside a glTF file follows the OpenGL/three.js
                // convention (v = 0 at the bottom, `flipY`): flip it to ours.
                let (w, h) = t.dims();
                let mut f = t.clone();
                for y in 0..h {
                    for x in 0..w {
                        f.pixel_mut(x, y).copy_from_slice(t.pixel(x, h - 1 - y));
                    }
                }
                f
            })
    });
    Ok((mesh, tex))
}

fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    hifihead_core::io::write_atomic(path, |tmp| {
        let mut f = std::fs::File::create(tmp).map_err(|e| hifihead_core::CoreError::io(tmp, e))?;
        f.write_all(bytes).map_err(|e| hifihead_core::CoreError::io(tmp, e))
    })
    .map_err(|e| SynthError::Io(e.to_string()))
}

pub(crate) fn write_json(path: &Path, v: &impl Serialize) -> Result<()> {
    let s = serde_json::to_string_pretty(v).map_err(|e| io_err(path, e))?;
    write_bytes(path, s.as_bytes())
}

/// Reads `gt/` of a synthetic capture folder.
pub fn read_ground_truth(capture_dir: &Path) -> Result<GroundTruthFiles> {
    let gt = capture_dir.join("gt");
    if !gt.is_dir() {
        return Err(SynthError::Input(format!("{}: no gt/ folder (not a synthetic capture)", capture_dir.display())));
    }
    let mesh = read_mesh(&gt.join("mesh.obj"))?;
    let read = |name: &str| -> Result<Vec<u8>> { std::fs::read(gt.join(name)).map_err(|e| io_err(&gt.join(name), e)) };
    let mask: FaceMask =
        serde_json::from_slice(&read("face_mask.json")?).map_err(|e| io_err(&gt.join("face_mask.json"), e))?;
    let landmarks3d: Option<Vec<[f64; 3]>> = match read("landmarks3d.json") {
        Ok(b) => serde_json::from_slice(&b).map_err(|e| io_err(&gt.join("landmarks3d.json"), e))?,
        Err(_) => None,
    };
    let frames: Vec<FrameTruth> = match read("frames.json") {
        Ok(b) => serde_json::from_slice(&b).map_err(|e| io_err(&gt.join("frames.json"), e))?,
        Err(_) => vec![],
    };
    let ap = gt.join("albedo.png");
    let albedo = if ap.is_file() {
        Some(hifihead_core::io::read_rgb_linear(&ap).map_err(|e| SynthError::Io(e.to_string()))?)
    } else {
        None
    };
    Ok(GroundTruthFiles { mesh, face: mask.vertices, landmarks3d, albedo, frames })
}
