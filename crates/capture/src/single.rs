//! Single RGB-D frames and TrueDepth PNG folders.
//!
//! **Single frame** (e.g. an iPhone TrueDepth selfie exported by a script): an image
//! `image_N.jpg` (or `rgb_N`/`color_N`, `.jpg`/`.png`), depth `depth_N.npy` (float32
//! or float64, shape (H, W) or (H, W, 1), metres; ≤ 0 / non-finite = invalid) and
//! intrinsics `intrinsic_N.npy` (or `K_N.npy`, 3×3 row-major K at the image
//! resolution). Several N in one folder make a multi-frame capture.
//!
//! **TrueDepth PNG folder** (iPhone `AVDepthData` dumps): `rgb_T.png`, 16-bit
//! `depth_T.png` (default 0.1 mm per code, `OpenOptions::depth_unit_m` overrides) and
//! `DepthMetadata.json`, a list of entries with `Timestamp` (ms), `Width`, `Height`
//! and `IntrinsicMatrix.0..2` rows `"(fx, 0, cx)"` at Width×Height. If the matrix is
//! clearly for `IntrinsicMatrixReferenceDimensions` instead (cx beyond Width), it is
//! scaled down to Width×Height. K is then scaled to the colour size if it differs.

use std::path::{Path, PathBuf};

use hifihead_core::{Camera, DepthMap};

use crate::error::{CaptureError, Result};
use crate::npy::read_npy;
use crate::{check_frames, image_dims, Capture, CaptureFormat, ColorSrc, DepthSrc, FrameRef, OpenOptions};

const IMAGE_PREFIXES: [&str; 4] = ["image", "rgb", "color", "colour"];
const K_PREFIXES: [&str; 3] = ["intrinsic", "intrinsics", "K"];

/// Reads a depth `.npy` in metres.
pub fn read_depth_npy(path: &Path) -> Result<DepthMap> {
    let a = read_npy(path)?;
    let (h, w) = match a.shape.as_slice() {
        [h, w] | [h, w, 1] => (*h, *w),
        s => return Err(CaptureError::invalid(path, format!("depth array has shape {s:?}, expected (H, W)"))),
    };
    crate::check_side(path, w, h)?;
    let data = a.data.iter().map(|&z| if z.is_finite() && z > 0.0 { z as f32 } else { f32::NAN }).collect();
    DepthMap::from_vec(w, h, 1, data).map_err(CaptureError::from)
}

/// Reads a 3×3 row-major K from `.npy`.
pub fn read_k_npy(path: &Path) -> Result<[[f64; 3]; 3]> {
    let a = read_npy(path)?;
    if a.shape != [3, 3] {
        return Err(CaptureError::invalid(path, format!("K has shape {:?}, expected (3, 3)", a.shape)));
    }
    let d = &a.data;
    if d.iter().any(|v| !v.is_finite()) || d[0] <= 0.0 || d[4] <= 0.0 {
        return Err(CaptureError::invalid(path, "K must be finite with fx, fy > 0"));
    }
    Ok([[d[0], d[1], d[2]], [d[3], d[4], d[5]], [d[6], d[7], d[8]]])
}

/// A single-frame triple (image, depth .npy, K .npy).
#[derive(Debug, Clone)]
pub struct SingleFrameFiles {
    pub image: PathBuf,
    pub depth: PathBuf,
    pub k: PathBuf,
}

fn split_prefix(stem: &str) -> Option<(&str, &str)> {
    for p in IMAGE_PREFIXES {
        if let Some(rest) = stem.strip_prefix(p) {
            return Some((p, rest));
        }
    }
    None
}

fn triple_for_image(image: &Path) -> Option<SingleFrameFiles> {
    let dir = image.parent()?;
    let stem = image.file_stem()?.to_str()?;
    let (_, suffix) = split_prefix(stem)?;
    let depth = dir.join(format!("depth{suffix}.npy"));
    if !depth.is_file() {
        return None;
    }
    let k = K_PREFIXES.iter().map(|p| dir.join(format!("{p}{suffix}.npy"))).find(|p| p.is_file())?;
    Some(SingleFrameFiles { image: image.to_path_buf(), depth, k })
}

/// All single-frame triples in a folder, sorted by name.
pub fn find_single_frame(dir: &Path) -> Option<Vec<SingleFrameFiles>> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir).ok()?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    names.sort();
    let v: Vec<SingleFrameFiles> = names
        .iter()
        .filter(|p| {
            let ext = p.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
            matches!(ext.as_str(), "jpg" | "jpeg" | "png")
        })
        .filter_map(|p| triple_for_image(p))
        .collect();
    (!v.is_empty()).then_some(v)
}

/// Reads a single RGB-D frame (a folder of triples, or the image file of one).
pub fn read_single_frame(path: &Path, options: &OpenOptions) -> Result<Capture> {
    let triples = if path.is_dir() {
        find_single_frame(path)
            .ok_or_else(|| CaptureError::invalid(path, "no image_N.jpg + depth_N.npy + intrinsic_N.npy found"))?
    } else {
        vec![triple_for_image(path).ok_or_else(|| {
            CaptureError::invalid(path, "no depth_N.npy and intrinsic_N.npy (or K_N.npy) beside this image")
        })?]
    };
    check_frames(path, triples.len())?;
    let first = &triples[0];
    let (w, h) = image_dims(&first.image)?;
    let k = read_k_npy(&first.k)?;
    let mut cam = Camera::from_k(k, w, h);
    if let Some([fx, fy, cx, cy]) = options.intrinsics {
        cam = Camera::new(fx, fy, cx, cy, w, h);
    }
    for t in &triples[1..] {
        if read_k_npy(&t.k)? != k {
            return Err(CaptureError::unsupported(&t.k, "frames with different intrinsics in one capture"));
        }
    }
    let frames = triples
        .iter()
        .enumerate()
        .map(|(i, t)| FrameRef {
            index: i,
            t_s: i as f64 / 30.0,
            color: ColorSrc::File(t.image.clone()),
            depth: DepthSrc::Npy(t.depth.clone()),
        })
        .collect();
    Ok(Capture {
        format: CaptureFormat::SingleFrame,
        source: path.to_path_buf(),
        intrinsics: cam,
        depth_unit_m: 1.0,
        frames,
        notes: vec![],
        archive: None,
    })
}

/// Whether `dir` looks like a TrueDepth PNG dump.
pub fn is_truedepth_folder(dir: &Path) -> bool {
    dir.join("DepthMetadata.json").is_file() || !truedepth_pairs(dir).is_empty()
}

fn truedepth_pairs(dir: &Path) -> Vec<(u64, PathBuf, PathBuf)> {
    let Ok(rd) = std::fs::read_dir(dir) else { return vec![] };
    let mut v: Vec<(u64, PathBuf, PathBuf)> = rd
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let t: u64 = name.strip_prefix("depth_")?.strip_suffix(".png")?.parse().ok()?;
            let rgb = ["png", "jpg"].iter().map(|x| dir.join(format!("rgb_{t}.{x}"))).find(|p| p.is_file())?;
            Some((t, rgb, e.path()))
        })
        .collect();
    v.sort();
    v
}

fn parse_tuple(s: &str) -> Option<Vec<f64>> {
    let inner = s.trim().strip_prefix('(')?.strip_suffix(')')?;
    inner.split(',').map(|t| t.trim().parse().ok()).collect()
}

/// Intrinsics `[fx, fy, cx, cy]` and their image size from a `DepthMetadata.json` entry.
fn truedepth_k(entry: &serde_json::Value, path: &Path) -> Result<([f64; 4], usize, usize)> {
    let row = |i: usize| -> Result<Vec<f64>> {
        entry
            .get(format!("IntrinsicMatrix.{i}"))
            .and_then(|v| v.as_str())
            .and_then(parse_tuple)
            .filter(|r| r.len() == 3 && r.iter().all(|v| v.is_finite()))
            .ok_or_else(|| CaptureError::invalid(path, format!("IntrinsicMatrix.{i} missing or not \"(a, b, c)\"")))
    };
    let (r0, r1) = (row(0)?, row(1)?);
    let dim = |k: &str| entry.get(k).and_then(|v| v.as_f64()).filter(|v| *v >= 1.0 && *v <= 8192.0);
    let (w, h) = match (dim("Width"), dim("Height")) {
        (Some(w), Some(h)) => (w as usize, h as usize),
        _ => return Err(CaptureError::invalid(path, "Width/Height missing or out of range")),
    };
    let mut k = [r0[0], r1[1], r0[2], r1[2]];
    if k[0] <= 0.0 || k[1] <= 0.0 {
        return Err(CaptureError::invalid(path, "fx, fy must be > 0"));
    }
    if k[2] > w as f64 {
        // The matrix is at the reference dimensions: scale it to Width × Height.
        let refd = entry
            .get("IntrinsicMatrixReferenceDimensions")
            .and_then(|v| v.as_str())
            .and_then(parse_tuple)
            .filter(|r| r.len() == 2 && r[0] > 0.0)
            .ok_or_else(|| CaptureError::invalid(path, "cx beyond Width and no IntrinsicMatrixReferenceDimensions"))?;
        let cam = Camera::new(k[0], k[1], k[2], k[3], refd[0] as usize, refd[1] as usize).resized(w, h);
        k = [cam.fx, cam.fy, cam.cx, cam.cy];
    }
    Ok((k, w, h))
}

/// Reads a TrueDepth PNG folder.
pub fn read_truedepth_folder(dir: &Path, options: &OpenOptions) -> Result<Capture> {
    let pairs = truedepth_pairs(dir);
    check_frames(dir, pairs.len())?;
    let (w, h) = image_dims(&pairs[0].1)?;
    let mpath = dir.join("DepthMetadata.json");
    let mut notes = vec![];
    let cam = if let Some([fx, fy, cx, cy]) = options.intrinsics {
        Camera::new(fx, fy, cx, cy, w, h)
    } else {
        let meta = std::fs::metadata(&mpath).map_err(|e| CaptureError::io(&mpath, e))?;
        if meta.len() > 64 << 20 {
            return Err(CaptureError::limit(&mpath, "larger than 64 MiB"));
        }
        let bytes = std::fs::read(&mpath).map_err(|e| CaptureError::io(&mpath, e))?;
        let v: serde_json::Value = serde_json::from_slice(&bytes).map_err(|e| CaptureError::decode(&mpath, e))?;
        let entries: Vec<serde_json::Value> = match v {
            serde_json::Value::Array(a) => a,
            o @ serde_json::Value::Object(_) => vec![o],
            _ => return Err(CaptureError::invalid(&mpath, "expected a list of objects")),
        };
        let t0 = pairs[0].0;
        let entry = entries
            .iter()
            .find(|e| e.get("Timestamp").and_then(|t| t.as_u64()) == Some(t0))
            .or(entries.first())
            .ok_or_else(|| CaptureError::invalid(&mpath, "no entries"))?;
        let ([fx, fy, cx, cy], kw, kh) = truedepth_k(entry, &mpath)?;
        let cam = Camera::new(fx, fy, cx, cy, kw, kh);
        if (kw, kh) != (w, h) {
            notes.push(format!("intrinsics given for {kw}×{kh}, rescaled to the colour's {w}×{h}"));
            cam.resized(w, h)
        } else {
            cam
        }
    };
    let unit = options.depth_unit_m.unwrap_or(1e-4);
    notes.push(format!("TrueDepth depth PNG codes × {unit} m"));
    let t0 = pairs[0].0;
    let frames = pairs
        .into_iter()
        .enumerate()
        .map(|(i, (t, rgb, d))| FrameRef {
            index: i,
            t_s: (t - t0) as f64 / 1000.0,
            color: ColorSrc::File(rgb),
            depth: DepthSrc::Png { path: d, unit_m: unit },
        })
        .collect();
    Ok(Capture {
        format: CaptureFormat::TrueDepthPng,
        source: dir.to_path_buf(),
        intrinsics: cam,
        depth_unit_m: unit,
        frames,
        notes,
        archive: None,
    })
}
