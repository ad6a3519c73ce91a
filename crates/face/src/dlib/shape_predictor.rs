//! Reader of dlib's `shape_predictor` serialisation (ensemble of regression trees,
//! Kazemi & Sullivan 2014): `shape_predictor_68_face_landmarks.dat`,
//! `shape_predictor_5_face_landmarks.dat`.
//!
//! Layout: int version 1; `initial_shape` (a dlib matrix: `-nr, -nc` then the elements
//! as dlib floats; `(x0, y0, x1, y1, …)` in the unit box); `forests`: a vector (one per
//! cascade level) of vectors of trees, each tree = vector of splits `(idx1: ulong, idx2:
//! ulong, thresh: float)` + vector of leaf matrices; `anchor_idx`: per level a vector of
//! ulong; `deltas`: per level a vector of 2-D float vectors `(x, y)`.

use std::path::Path;

use super::ser::{Reader, R};
use crate::error::{DlibFormatError, FaceError, FormatProblem};

/// One split node: go left when `pixel[idx1] - pixel[idx2] > thresh`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Split {
    pub idx1: u32,
    pub idx2: u32,
    pub thresh: f32,
}

/// A regression tree: splits in breadth-first order (children of `i` are `2i+1`,
/// `2i+2`), `splits.len() + 1` leaves of `2·num_parts` values each, flattened.
#[derive(Debug, Clone, PartialEq)]
pub struct Tree {
    pub splits: Vec<Split>,
    pub leaves: Vec<f32>,
}

/// One cascade level: its trees and its feature pixels (anchor landmark + offset in
/// the normalised reference shape).
#[derive(Debug, Clone, PartialEq)]
pub struct Cascade {
    pub trees: Vec<Tree>,
    pub anchor_idx: Vec<u32>,
    pub deltas: Vec<[f32; 2]>,
}

/// A whole shape predictor model as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapePredictorModel {
    pub num_parts: usize,
    /// `(x, y)` per part, in the unit square of the face box.
    pub initial_shape: Vec<f32>,
    pub cascades: Vec<Cascade>,
}

/// Read a shape predictor file.
pub fn read_shape_predictor(path: impl AsRef<Path>) -> Result<ShapePredictorModel, FaceError> {
    let path = path.as_ref();
    let data = std::fs::read(path).map_err(|source| FaceError::Io { path: path.to_path_buf(), source })?;
    parse_shape_predictor(&data).map_err(|e| FaceError::malformed(path, "shape predictor", e))
}

fn vec_len(r: &mut Reader, what: &'static str, min_elem_bytes: usize) -> R<usize> {
    let n = r.size(what, usize::MAX >> 8)?;
    if n.saturating_mul(min_elem_bytes) > r.remaining() {
        return Err(r.err(FormatProblem::Truncated { what }));
    }
    Ok(n)
}

/// A dlib column matrix of floats.
fn read_col(r: &mut Reader, what: &'static str) -> R<Vec<f32>> {
    let nr = r.i64(what)?.unsigned_abs() as usize;
    let nc = r.i64(what)?.unsigned_abs() as usize;
    let n = nr.saturating_mul(nc);
    if n.saturating_mul(4) > r.remaining() {
        return Err(r.err(FormatProblem::Truncated { what }));
    }
    let mut v = Vec::with_capacity(n);
    for _ in 0..n {
        v.push(r.finite(what)? as f32);
    }
    Ok(v)
}

fn bad(r: &Reader, what: &'static str, detail: String) -> DlibFormatError {
    r.err(FormatProblem::Invalid { what, detail })
}

/// Parse a shape predictor from bytes.
pub fn parse_shape_predictor(data: &[u8]) -> Result<ShapePredictorModel, DlibFormatError> {
    let mut r = Reader::new(data);
    r.expect_version("shape_predictor version", &[1])?;
    let initial_shape = read_col(&mut r, "initial_shape")?;
    if initial_shape.is_empty() || initial_shape.len() % 2 != 0 {
        return Err(bad(&r, "initial_shape", format!("{} values is not a positive even count", initial_shape.len())));
    }
    let num_parts = initial_shape.len() / 2;
    let levels = vec_len(&mut r, "forest count", 2)?;
    let mut forests = Vec::with_capacity(levels);
    for _ in 0..levels {
        let ntrees = vec_len(&mut r, "tree count", 4)?;
        let mut trees = Vec::with_capacity(ntrees);
        for _ in 0..ntrees {
            let ns = vec_len(&mut r, "split count", 6)?;
            let mut splits = Vec::with_capacity(ns);
            for _ in 0..ns {
                let idx1 = r.u64("split idx1")?;
                let idx2 = r.u64("split idx2")?;
                let thresh = r.finite("split thresh")? as f32;
                if idx1 > u32::MAX as u64 || idx2 > u32::MAX as u64 {
                    return Err(bad(&r, "split", "feature index too large".into()));
                }
                splits.push(Split { idx1: idx1 as u32, idx2: idx2 as u32, thresh });
            }
            let nl = vec_len(&mut r, "leaf count", 4)?;
            if nl != ns + 1 {
                return Err(bad(&r, "tree", format!("{nl} leaves for {ns} splits")));
            }
            let mut leaves = Vec::with_capacity(nl * 2 * num_parts);
            for _ in 0..nl {
                let leaf = read_col(&mut r, "leaf value")?;
                if leaf.len() != 2 * num_parts {
                    return Err(bad(&r, "leaf value", format!("{} values for {num_parts} parts", leaf.len())));
                }
                leaves.extend_from_slice(&leaf);
            }
            trees.push(Tree { splits, leaves });
        }
        forests.push(trees);
    }
    let n_anchor = vec_len(&mut r, "anchor_idx levels", 2)?;
    if n_anchor != levels {
        return Err(bad(&r, "anchor_idx", format!("{n_anchor} levels, forests have {levels}")));
    }
    let mut anchors = Vec::with_capacity(levels);
    for _ in 0..levels {
        let n = vec_len(&mut r, "anchor count", 2)?;
        let mut a = Vec::with_capacity(n);
        for _ in 0..n {
            let v = r.u64("anchor index")?;
            if v as usize >= num_parts {
                return Err(bad(&r, "anchor index", format!("{v} >= {num_parts} parts")));
            }
            a.push(v as u32);
        }
        anchors.push(a);
    }
    let n_delta = vec_len(&mut r, "deltas levels", 2)?;
    if n_delta != levels {
        return Err(bad(&r, "deltas", format!("{n_delta} levels, forests have {levels}")));
    }
    let mut cascades = Vec::with_capacity(levels);
    for (trees, anchor_idx) in forests.into_iter().zip(anchors) {
        let n = vec_len(&mut r, "delta count", 8)?;
        if n != anchor_idx.len() {
            return Err(bad(&r, "deltas", format!("{n} deltas for {} anchors", anchor_idx.len())));
        }
        let mut deltas = Vec::with_capacity(n);
        for _ in 0..n {
            let x = r.finite("delta x")? as f32;
            let y = r.finite("delta y")? as f32;
            deltas.push([x, y]);
        }
        for t in &trees {
            if let Some(s) = t.splits.iter().find(|s| s.idx1 as usize >= n || s.idx2 as usize >= n) {
                return Err(bad(&r, "split", format!("feature index {s:?} outside the {n} feature pixels")));
            }
        }
        cascades.push(Cascade { trees, anchor_idx, deltas });
    }
    r.finish()?;
    Ok(ShapePredictorModel { num_parts, initial_shape, cascades })
}
