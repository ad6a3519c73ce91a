//! Readers for the CC0 MakeHuman assets of the `anny==0.6.2` wheel (DESIGN §5):
//! the hm08 base mesh (`mpfb2/3dobjs/base.obj`), sparse morph targets
//! (`.target` / `.target.gz`: lines `vertex dx dy dz`), the left/right vertex
//! correspondence `hm08.mirror`, the UV segmentation label map and the vertex groups.
//!
//! Everything here is in MakeHuman's own units and axes: decimetres, +Y up, +Z out
//! of the face, +X the subject's left (the `l` side of `hm08.mirror`, checked by a
//! test) — i.e. already DESIGN §3's head frame up to the unit.

mod head;
mod obj;
mod segmentation;
mod target;

pub use head::{extract_head, CoarseHead, HEAD_LABELS};
pub use obj::{parse_base_obj, read_base_obj, BaseMesh, ObjFace};
pub use segmentation::{parse_label_yaml, read_label_map, LabelMap};
pub use target::{parse_mirror, parse_target, read_mirror, read_target, read_target_json, Target, TargetCategory};

use std::path::{Path, PathBuf};

/// The paths of the anny data tree that the builder reads.
#[derive(Clone, Debug)]
pub struct AnnyPaths {
    /// `.../anny/data`.
    pub root: PathBuf,
}

impl AnnyPaths {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        AnnyPaths { root: root.into() }
    }
    pub fn base_obj(&self) -> PathBuf {
        self.root.join("mpfb2/3dobjs/base.obj")
    }
    pub fn mirror(&self) -> PathBuf {
        self.root.join("mpfb2/mesh_metadata/hm08.mirror")
    }
    pub fn targets(&self) -> PathBuf {
        self.root.join("mpfb2/targets")
    }
    pub fn target_json(&self) -> PathBuf {
        self.root.join("mpfb2/targets/target.json")
    }
    pub fn macrodetails(&self) -> PathBuf {
        self.root.join("mpfb2/targets/macrodetails")
    }
    pub fn faceunits(&self) -> PathBuf {
        self.root.join("faceunits01/targets/faceunits")
    }
    pub fn label_map(&self) -> PathBuf {
        self.root.join("segmentation/body_parts_segmentation.png")
    }
    pub fn label_yaml(&self) -> PathBuf {
        self.root.join("segmentation/body_parts_segmentation.yaml")
    }
    pub fn texture_mask(&self, name: &str) -> PathBuf {
        self.root.join(format!("mpfb2/textures/mpfb_{name}.jpg"))
    }
    /// A target of a family folder, `.target.gz` or `.target`.
    pub fn target(&self, family: &str, name: &str) -> PathBuf {
        let gz = self.targets().join(family).join(format!("{name}.target.gz"));
        if gz.exists() {
            gz
        } else {
            self.targets().join(family).join(format!("{name}.target"))
        }
    }
}

pub(crate) fn path_err(path: &Path, reason: impl std::fmt::Display) -> hifihead_morph::MorphError {
    hifihead_morph::MorphError::import(path, reason)
}
