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

/// Writes a mesh as OBJ (`v`, `vt` with v flipped to OBJ's bottom-up convention, `f v/vt`).
pub fn write_obj(path: &Path, mesh: &TriMesh) -> Result<()> {
    let mut s = String::with_capacity(mesh.positions.len() * 40);
    s.push_str("# hifihead synthetic ground truth, head frame, metres\n");
    for p in &mesh.positions {
        s.push_str(&format!("v {:.7} {:.7} {:.7}\n", p[0], p[1], p[2]));
    }
    let uv = mesh.has_uvs() && mesh.uv_triangles.len() == mesh.triangles.len();
    if uv {
        for t in &mesh.uvs {
            s.push_str(&format!("vt {:.7} {:.7}\n", t[0], 1.0 - t[1]));
        }
    }
    for (k, t) in mesh.triangles.iter().enumerate() {
        if uv {
            let u = mesh.uv_triangles[k];
            s.push_str(&format!("f {}/{} {}/{} {}/{}\n", t[0] + 1, u[0] + 1, t[1] + 1, u[1] + 1, t[2] + 1, u[2] + 1));
        } else {
            s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
        }
    }
    write_bytes(path, s.as_bytes())
}

/// Reads the OBJ subset [`write_obj`] writes (triangles or polygons fanned, `v`, `vt`, `f`).
pub fn read_obj(path: &Path) -> Result<TriMesh> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    let mut m = TriMesh::default();
    let bad = |ln: usize, what: &str| SynthError::Input(format!("{}: line {}: {what}", path.display(), ln + 1));
    for (ln, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let v: Vec<f32> =
                    it.take(3).map(|t| t.parse().map_err(|_| bad(ln, "bad number"))).collect::<Result<_>>()?;
                if v.len() != 3 {
                    return Err(bad(ln, "a vertex needs 3 numbers"));
                }
                m.positions.push([v[0], v[1], v[2]]);
            }
            Some("vt") => {
                let v: Vec<f32> =
                    it.take(2).map(|t| t.parse().map_err(|_| bad(ln, "bad number"))).collect::<Result<_>>()?;
                if v.len() != 2 {
                    return Err(bad(ln, "a texture coordinate needs 2 numbers"));
                }
                m.uvs.push([v[0], 1.0 - v[1]]);
            }
            Some("f") => {
                let mut vi = vec![];
                let mut ti = vec![];
                for tok in it {
                    let mut parts = tok.split('/');
                    let v: i64 = parts.next().and_then(|t| t.parse().ok()).ok_or_else(|| bad(ln, "bad face index"))?;
                    let v = if v < 0 { m.positions.len() as i64 + v } else { v - 1 };
                    vi.push(u32::try_from(v).map_err(|_| bad(ln, "face index out of range"))?);
                    if let Some(t) = parts.next().filter(|t| !t.is_empty()).and_then(|t| t.parse::<i64>().ok()) {
                        let t = if t < 0 { m.uvs.len() as i64 + t } else { t - 1 };
                        ti.push(u32::try_from(t).map_err(|_| bad(ln, "uv index out of range"))?);
                    }
                }
                for k in 1..vi.len().saturating_sub(1) {
                    m.triangles.push([vi[0], vi[k], vi[k + 1]]);
                    if ti.len() == vi.len() {
                        m.uv_triangles.push([ti[0], ti[k], ti[k + 1]]);
                    }
                }
            }
            _ => {}
        }
    }
    if m.uv_triangles.len() != m.triangles.len() {
        m.uvs.clear();
        m.uv_triangles.clear();
    }
    m.validate().map_err(|e| SynthError::Input(format!("{}: {e}", path.display())))?;
    m.compute_normals();
    Ok(m)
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
    let mesh = read_obj(&gt.join("mesh.obj"))?;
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
