//! Ground truth of a capture: the `gt/` folder beside `capture.json` (DESIGN §6).
//!
//! Only synthetic captures have one (`hifihead synth` writes it through
//! [`GroundTruthWriter`]); `hifihead eval` and the demo read it with
//! [`read_ground_truth`]. It is part of the capture format, so it lives here, below
//! both the generator and the evaluation.
//!
//! ```text
//! gt/mesh.obj         the subject in the head frame (metres), with UVs when it has them
//! gt/albedo.png       sRGB albedo in the mesh's UV layout (only when the albedo is a texture)
//! gt/face_mask.json   {"vertices": [i, ...]}: the face region (vertex indices of mesh.obj),
//!                     when the generator knows it (a model subject: the model's face
//!                     mask). Absent for an external mesh: the evaluation then uses its
//!                     NoW-like crop (`hifihead_eval::regions::external_face_region`)
//! gt/landmarks3d.json 68 iBUG landmarks [[x, y, z], ...] in the head frame, neutral, or null
//! gt/subject.json     {"kind", "notes", "blendshapes", ...}: free-form description
//! gt/frames.json      [{"frame", "camera_from_head": {"rotation", "translation"}, "matrix",
//!                       "yaw_deg", "pitch_deg", "roll_deg", "distance_m",
//!                       "landmarks": [[u, v] × 68] | null, "blink", "mouth_open", "blur"}]
//! ```
//! `blink` and `mouth_open` are the blendshape weights used (0–1), `blur` the motion
//! blur length in pixels (0 = sharp). `mesh.obj` is required; an absent
//! `face_mask.json`, `landmarks3d.json` or `frames.json` reads as "not known"; a file
//! that is present but unreadable or malformed is an error naming it.

use std::path::{Path, PathBuf};

use hifihead_core::{Image, Pose, TriMesh};
use serde::{Deserialize, Serialize};

use crate::{CaptureError, Result};

/// The folder name inside a capture.
pub const GT_DIR: &str = "gt";
/// The ground-truth mesh inside `gt/`.
pub const MESH_FILE: &str = "mesh.obj";
/// The ground-truth albedo inside `gt/`.
pub const ALBEDO_FILE: &str = "albedo.png";
/// The face-region mask inside `gt/`.
pub const FACE_MASK_FILE: &str = "face_mask.json";
/// The 3D landmarks inside `gt/`.
pub const LANDMARKS_FILE: &str = "landmarks3d.json";
/// The per-frame truth inside `gt/`.
pub const FRAMES_FILE: &str = "frames.json";
/// The subject description inside `gt/`.
pub const SUBJECT_FILE: &str = "subject.json";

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

/// Everything [`read_ground_truth`] reads from `gt/` (`subject.json` excepted).
#[derive(Clone, Debug)]
pub struct GroundTruthFiles {
    pub mesh: TriMesh,
    /// The face region (vertex indices of `mesh`); `None` when `face_mask.json` is
    /// absent (an external mesh: the evaluation defines the region).
    pub face: Option<Vec<u32>>,
    pub landmarks3d: Option<Vec<[f64; 3]>>,
    /// Linear RGB.
    pub albedo: Option<Image<f32>>,
    pub frames: Vec<FrameTruth>,
}

/// Reads a mesh file (OBJ, PLY, GLB, glTF) through `hifihead-export`, checks its
/// indices and gives it vertex normals when it has none. The one mesh loader of the
/// ground truth and of the results it is compared with.
pub fn read_mesh(path: &Path) -> Result<TriMesh> {
    let mut m = hifihead_export::read_mesh(path)?;
    m.validate().map_err(|e| CaptureError::invalid(path, e))?;
    if m.normals.len() != m.positions.len() {
        m.compute_normals();
    }
    Ok(m)
}

/// The bytes of an optional file: `None` when it does not exist, an error naming it
/// when it exists but cannot be read.
fn read_optional(path: &Path) -> Result<Option<Vec<u8>>> {
    match std::fs::read(path) {
        Ok(b) => Ok(Some(b)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(CaptureError::io(path, e)),
    }
}

fn parse_json<T: for<'de> Deserialize<'de>>(path: &Path, bytes: &[u8]) -> Result<T> {
    serde_json::from_slice(bytes).map_err(|e| CaptureError::decode(path, e))
}

/// Reads `gt/` of a capture folder (module doc).
pub fn read_ground_truth(capture_dir: &Path) -> Result<GroundTruthFiles> {
    let gt = capture_dir.join(GT_DIR);
    if !gt.is_dir() {
        return Err(CaptureError::invalid(capture_dir, "no gt/ folder (not a synthetic capture)"));
    }
    let mesh = read_mesh(&gt.join(MESH_FILE))?;
    let path = gt.join(FACE_MASK_FILE);
    let face = match read_optional(&path)? {
        Some(b) => {
            let mask: FaceMask = parse_json(&path, &b)?;
            let n = mesh.positions.len();
            if let Some(v) = mask.vertices.iter().find(|&&v| v as usize >= n) {
                return Err(CaptureError::invalid(&path, format!("vertex {v} ≥ the mesh's {n} vertices")));
            }
            Some(mask.vertices)
        }
        None => None,
    };
    let path = gt.join(LANDMARKS_FILE);
    let landmarks3d: Option<Vec<[f64; 3]>> = match read_optional(&path)? {
        Some(b) => parse_json(&path, &b)?,
        None => None,
    };
    let path = gt.join(FRAMES_FILE);
    let frames: Vec<FrameTruth> = match read_optional(&path)? {
        Some(b) => parse_json(&path, &b)?,
        None => vec![],
    };
    let path = gt.join(ALBEDO_FILE);
    let albedo = if path.is_file() { Some(hifihead_core::io::read_rgb_linear(&path)?) } else { None };
    Ok(GroundTruthFiles { mesh, face, landmarks3d, albedo, frames })
}

/// Writes the files of `gt/` (module doc); the JSON files atomically (temporary
/// name + rename). A whole capture is written under a temporary folder
/// name by its callers (`hifihead synth`, the demo) and renamed when complete.
#[derive(Clone, Debug)]
pub struct GroundTruthWriter {
    dir: PathBuf,
}

impl GroundTruthWriter {
    /// Creates `capture_dir/gt/`.
    pub fn create(capture_dir: &Path) -> Result<Self> {
        let dir = capture_dir.join(GT_DIR);
        std::fs::create_dir_all(&dir).map_err(|e| CaptureError::io(&dir, e))?;
        Ok(GroundTruthWriter { dir })
    }

    /// The `gt/` folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `mesh.obj` (through `hifihead-export`, UVs included).
    pub fn write_mesh(&self, mesh: &TriMesh) -> Result<()> {
        Ok(hifihead_export::write_mesh(self.dir.join(MESH_FILE), mesh)?)
    }

    /// `albedo.png` (linear RGB in, sRGB PNG out).
    pub fn write_albedo(&self, albedo: &Image<f32>) -> Result<()> {
        Ok(hifihead_core::io::write_srgb(self.dir.join(ALBEDO_FILE), albedo)?)
    }

    /// `face_mask.json`.
    pub fn write_face_mask(&self, vertices: &[u32]) -> Result<()> {
        self.write_json(FACE_MASK_FILE, &FaceMask { vertices: vertices.to_vec() })
    }

    /// `landmarks3d.json` (`null` when the subject has no landmarks).
    pub fn write_landmarks3d(&self, landmarks: Option<&[[f64; 3]]>) -> Result<()> {
        self.write_json(LANDMARKS_FILE, &landmarks)
    }

    /// `frames.json`.
    pub fn write_frames(&self, frames: &[FrameTruth]) -> Result<()> {
        self.write_json(FRAMES_FILE, &frames)
    }

    /// `subject.json`.
    pub fn write_subject(&self, subject: &serde_json::Value) -> Result<()> {
        self.write_json(SUBJECT_FILE, subject)
    }

    fn write_json(&self, name: &str, value: &impl Serialize) -> Result<()> {
        let path = self.dir.join(name);
        let text = serde_json::to_string_pretty(value).map_err(|e| CaptureError::invalid(&path, e))?;
        hifihead_core::io::write_atomic(&path, |tmp| {
            std::fs::write(tmp, text.as_bytes()).map_err(|e| hifihead_core::CoreError::io(tmp, e))
        })?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn tetra() -> TriMesh {
        TriMesh::new(
            vec![[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
    }

    fn truth(i: usize) -> FrameTruth {
        let pose = Pose::from_translation([0.0, 0.0, 0.45]);
        FrameTruth {
            frame: i,
            camera_from_head: pose,
            matrix: pose.to_matrix4(),
            yaw_deg: 10.0 * i as f64,
            pitch_deg: 0.0,
            roll_deg: 0.0,
            distance_m: 0.45,
            landmarks: None,
            blink: 0.0,
            mouth_open: 0.5,
            blur: 0.0,
        }
    }

    #[test]
    fn round_trip_and_optional_files() {
        let tmp = tempfile::tempdir().unwrap();
        let w = GroundTruthWriter::create(tmp.path()).unwrap();
        w.write_mesh(&tetra()).unwrap();
        // Only the mesh: the rest reads as "not known".
        let g = read_ground_truth(tmp.path()).unwrap();
        assert_eq!(g.mesh.positions.len(), 4);
        assert_eq!(g.mesh.normals.len(), 4, "normals are computed");
        assert!(g.face.is_none() && g.landmarks3d.is_none() && g.albedo.is_none() && g.frames.is_empty());
        w.write_face_mask(&[1, 2]).unwrap();
        w.write_landmarks3d(Some(&[[0.0, 0.1, 0.2]; 68])).unwrap();
        w.write_frames(&[truth(0), truth(1)]).unwrap();
        w.write_albedo(&Image::new(4, 4, 3, 0.25f32)).unwrap();
        w.write_subject(&serde_json::json!({"kind": "test"})).unwrap();
        let g = read_ground_truth(tmp.path()).unwrap();
        assert_eq!(g.face, Some(vec![1, 2]));
        assert_eq!(g.landmarks3d.as_ref().map(Vec::len), Some(68));
        assert_eq!(g.frames, vec![truth(0), truth(1)]);
        let a = g.albedo.unwrap();
        assert_eq!(a.dims(), (4, 4));
        assert!((a.get(1, 1, 0) - 0.25).abs() < 0.01, "{}", a.get(1, 1, 0));
        // Nothing is left under a temporary name.
        let names: Vec<String> = std::fs::read_dir(w.dir())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
        assert_eq!(names.len(), 6, "{names:?}");
    }

    #[test]
    fn broken_files_are_named() {
        let tmp = tempfile::tempdir().unwrap();
        let w = GroundTruthWriter::create(tmp.path()).unwrap();
        w.write_mesh(&tetra()).unwrap();
        w.write_face_mask(&[0, 1, 2]).unwrap();
        w.write_landmarks3d(None).unwrap();
        w.write_frames(&[truth(0)]).unwrap();
        assert!(read_ground_truth(tmp.path()).is_ok());
        for (file, bytes) in [
            (FACE_MASK_FILE, &b"{\"vertices\": [1, 2"[..]),
            (FACE_MASK_FILE, &b"{\"vertices\": [1, 99]}"[..]),
            (FRAMES_FILE, &b"[{\"frame\": \"x\"}]"[..]),
            (LANDMARKS_FILE, &b"[[1, 2]]"[..]),
            (MESH_FILE, &b"v 0 0 0\nf 1 2 3\n"[..]),
        ] {
            let p = w.dir().join(file);
            let good = std::fs::read(&p).unwrap();
            std::fs::write(&p, bytes).unwrap();
            let e = read_ground_truth(tmp.path()).unwrap_err().to_string();
            assert!(e.contains(file), "{file}: {e}");
            std::fs::write(&p, good).unwrap();
        }
        std::fs::remove_file(w.dir().join(MESH_FILE)).unwrap();
        let e = read_ground_truth(tmp.path()).unwrap_err().to_string();
        assert!(e.contains(MESH_FILE), "{e}");
        let other = tempfile::tempdir().unwrap();
        let e = read_ground_truth(other.path()).unwrap_err().to_string();
        assert!(e.contains("gt/"), "{e}");
    }
}
