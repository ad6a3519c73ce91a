//! Record3D `.r3d` captures: a zip archive with
//! - `metadata`: JSON with `w`, `h` (colour size), `K` (3×3 intrinsics at w×h,
//!   **column-major**: `[fx, 0, 0, 0, fy, 0, cx, cy, 1]`), `dw`, `dh` (depth size),
//!   `fps`, optionally `frameTimestamps` (seconds);
//! - `rgbd/N.jpg`: colour frame N (N = 0, 1, …);
//! - `rgbd/N.depth`: LZFSE-compressed float32 little-endian depth in metres, dw×dh,
//!   row-major (0 / NaN / ∞ = invalid). `rgbd/N.conf` (confidence) is ignored.
//!
//! The depth is registered to the colour resolution by nearest neighbour (see
//! [`crate::register`]). If the JPEGs are not w×h, K is rescaled to their size.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Write};
use std::path::Path;
use std::sync::Mutex;

use hifihead_core::{Camera, DepthMap, Image};

use crate::error::{CaptureError, Result};
use crate::{
    check_frames, check_side, image_dims_bytes, read_zip_entry, safe_relative, Capture, CaptureFormat, ColorSrc,
    DepthSrc, FrameRef, OpenOptions, MAX_ENTRY_BYTES, MAX_FRAMES,
};

/// The parts of `metadata` we use.
#[derive(Debug, Clone, serde::Deserialize, serde::Serialize)]
pub struct R3dMetadata {
    pub w: usize,
    pub h: usize,
    #[serde(rename = "K")]
    pub k: Vec<f64>,
    /// Depth size; when absent it is inferred from the first depth entry (same aspect as colour).
    #[serde(default)]
    pub dw: usize,
    #[serde(default)]
    pub dh: usize,
    #[serde(default)]
    pub fps: Option<f64>,
    #[serde(default, rename = "frameTimestamps")]
    pub frame_timestamps: Option<Vec<f64>>,
}

/// Decodes an LZFSE float32 depth entry of `width`×`height` pixels to metres.
pub fn decode_depth(bytes: &[u8], width: usize, height: usize, path: &Path) -> Result<DepthMap> {
    check_side(path, width, height)?;
    let need = width * height * 4;
    let mut out = Vec::with_capacity(need);
    let mut decoder = lzfse_rust::LzfseRingDecoder::default();
    decoder
        .reader_bytes(bytes)
        .take(need as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| CaptureError::decode(path, format!("LZFSE: {e}")))?;
    if out.len() != need {
        return Err(CaptureError::decode(
            path,
            format!("depth unpacks to {} bytes, {width}×{height} float32 needs {need}", out.len()),
        ));
    }
    let data = out
        .chunks_exact(4)
        .map(|c| {
            let z = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            if z.is_finite() && z > 0.0 {
                z
            } else {
                f32::NAN
            }
        })
        .collect();
    DepthMap::from_vec(width, height, 1, data).map_err(CaptureError::from)
}

/// Encodes depth in metres (NaN → 0) as LZFSE float32, as Record3D stores it.
pub fn encode_depth(depth: &DepthMap) -> Result<Vec<u8>> {
    let raw: Vec<u8> = depth.data().iter().flat_map(|&z| if z.is_finite() { z } else { 0.0 }.to_le_bytes()).collect();
    let mut out = Vec::new();
    lzfse_rust::encode_bytes(&raw, &mut out).map_err(|e| CaptureError::decode("depth", format!("LZFSE: {e}")))?;
    Ok(out)
}

/// Reads a `.r3d` archive (frames decoded lazily).
pub fn read_r3d(path: &Path, options: &OpenOptions) -> Result<Capture> {
    let file = File::open(path).map_err(|e| CaptureError::io(path, e))?;
    let mut zip =
        zip::ZipArchive::new(file).map_err(|e| CaptureError::decode(path, format!("not a zip archive: {e}")))?;
    if zip.len() > 4 * MAX_FRAMES + 16 {
        return Err(CaptureError::limit(path, format!("{} archive entries", zip.len())));
    }
    let mut jpgs: BTreeMap<usize, String> = BTreeMap::new();
    let mut depths: BTreeMap<usize, String> = BTreeMap::new();
    let mut has_meta = false;
    for i in 0..zip.len() {
        let entry = zip.by_index_raw(i).map_err(|e| CaptureError::decode(path, e))?;
        let name = entry.name().to_string();
        safe_relative(path, &name)?;
        if entry.enclosed_name().is_none() {
            return Err(CaptureError::limit(path, format!("entry {name:?} leaves the archive")));
        }
        if entry.size() > MAX_ENTRY_BYTES {
            return Err(CaptureError::limit(
                path,
                format!("entry {name} unpacks to {} bytes (> 512 MiB)", entry.size()),
            ));
        }
        if name == "metadata" {
            has_meta = true;
        } else if let Some(rest) = name.strip_prefix("rgbd/") {
            if let Some((stem, ext)) = rest.rsplit_once('.') {
                if let Ok(n) = stem.parse::<usize>() {
                    match ext {
                        "jpg" | "jpeg" | "png" => {
                            jpgs.insert(n, name);
                        }
                        "depth" => {
                            depths.insert(n, name);
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    if !has_meta {
        return Err(CaptureError::invalid(path, "the archive has no `metadata` entry (not a Record3D file?)"));
    }
    let meta_bytes = read_zip_entry(&mut zip, "metadata", path)?;
    let meta: R3dMetadata = serde_json::from_slice(&meta_bytes)
        .map_err(|e| CaptureError::decode(path.join("metadata"), format!("metadata JSON: {e}")))?;
    let mpath = path.join("metadata");
    if meta.k.len() != 9 || meta.k.iter().any(|v| !v.is_finite()) {
        return Err(CaptureError::invalid(&mpath, format!("K must be 9 finite numbers, has {}", meta.k.len())));
    }
    check_side(&mpath, meta.w, meta.h)?;
    let mut meta = meta;
    if meta.dw == 0 || meta.dh == 0 {
        // Older files: infer the depth size from the first depth entry and the colour aspect.
        let name = depths.values().next().cloned().unwrap_or_default();
        let bytes = read_zip_entry(&mut zip, &name, path)?;
        let mut out = Vec::new();
        let mut dec = lzfse_rust::LzfseRingDecoder::default();
        dec.reader_bytes(&bytes)
            .take(4 * 8192 * 8192 + 1)
            .read_to_end(&mut out)
            .map_err(|e| CaptureError::decode(path.join(&name), format!("LZFSE: {e}")))?;
        let n = out.len() / 4;
        let dw = ((n as f64 * meta.w as f64 / meta.h as f64).sqrt()).round() as usize;
        let dh = n.checked_div(dw).unwrap_or(0);
        if dw == 0 || dw * dh != n {
            return Err(CaptureError::invalid(
                &mpath,
                format!("no dw/dh and {n} depth samples do not fit the colour aspect"),
            ));
        }
        meta.dw = dw;
        meta.dh = dh;
    }
    check_side(&mpath, meta.dw, meta.dh)?;
    // Column-major: K = [fx, 0, 0, s, fy, 0, cx, cy, 1].
    let (fx, fy, cx, cy) = (meta.k[0], meta.k[4], meta.k[6], meta.k[7]);
    if !(fx > 0.0 && fy > 0.0) {
        return Err(CaptureError::invalid(&mpath, format!("K has fx = {fx}, fy = {fy}")));
    }
    if (meta.k[2] != 0.0 || meta.k[5] != 0.0) && meta.k[8] == 1.0 && meta.k[6] == 0.0 {
        return Err(CaptureError::invalid(&mpath, "K looks row-major; Record3D writes it column-major"));
    }
    check_frames(path, jpgs.len())?;
    let mut notes = vec![];
    let first_name = jpgs.values().next().cloned().unwrap_or_default();
    let first = read_zip_entry(&mut zip, &first_name, path)?;
    let (cw, ch) = image_dims_bytes(&first, &path.join(&first_name))?;
    let mut cam = Camera::new(fx, fy, cx, cy, meta.w, meta.h);
    if (cw, ch) != (meta.w, meta.h) {
        cam = cam.resized(cw, ch);
        notes.push(format!("colour JPEGs are {cw}×{ch}, metadata says {}×{}: K rescaled", meta.w, meta.h));
    }
    if let Some([fx, fy, cx, cy]) = options.intrinsics {
        cam = Camera::new(fx, fy, cx, cy, cw, ch);
    }
    if (meta.dw, meta.dh) != (cw, ch) {
        notes.push(format!(
            "depth {}×{} registered to colour {cw}×{ch} by nearest-neighbour resampling (no blending across depth edges)",
            meta.dw, meta.dh
        ));
    }
    let fps = meta.fps.filter(|f| f.is_finite() && *f > 0.0).unwrap_or(30.0);
    let mut frames = Vec::with_capacity(jpgs.len());
    for (k, (n, jpg)) in jpgs.iter().enumerate() {
        let depth = depths
            .get(n)
            .ok_or_else(|| CaptureError::invalid(path, format!("{jpg} has no rgbd/{n}.depth beside it")))?;
        let t0 = meta.frame_timestamps.as_ref().and_then(|t| t.first().copied()).unwrap_or(0.0);
        let t_s = meta
            .frame_timestamps
            .as_ref()
            .and_then(|t| t.get(*n).copied())
            .filter(|t| t.is_finite())
            .map(|t| t - t0)
            .unwrap_or(*n as f64 / fps);
        frames.push(FrameRef {
            index: k,
            t_s,
            color: ColorSrc::Zip(jpg.clone()),
            depth: DepthSrc::ZipLzfse { name: depth.clone(), width: meta.dw, height: meta.dh },
        });
    }
    Ok(Capture {
        format: CaptureFormat::Record3d,
        source: path.to_path_buf(),
        intrinsics: cam,
        depth_unit_m: 1.0,
        frames,
        notes,
        archive: Some(Mutex::new(zip)),
    })
}

/// Writes a Record3D-layout `.r3d` (for tests and conversions): colour JPEGs at the
/// camera's resolution, depth maps at their own (all equal) resolution.
pub fn write_r3d(path: &Path, cam: &Camera, frames: &[(Image<u8>, DepthMap)], fps: f64) -> Result<()> {
    let (dw, dh) = frames.first().map(|f| f.1.dims()).unwrap_or((cam.width, cam.height));
    let meta = R3dMetadata {
        w: cam.width,
        h: cam.height,
        k: vec![cam.fx, 0.0, 0.0, 0.0, cam.fy, 0.0, cam.cx, cam.cy, 1.0],
        dw,
        dh,
        fps: Some(fps),
        frame_timestamps: Some((0..frames.len()).map(|i| 100.0 + i as f64 / fps).collect()),
    };
    let file = File::create(path).map_err(|e| CaptureError::io(path, e))?;
    let mut zw = zip::ZipWriter::new(file);
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    let zerr = |e: zip::result::ZipError| CaptureError::decode(path, e);
    let ioerr = |e: std::io::Error| CaptureError::io(path, e);
    zw.start_file("metadata", opts).map_err(zerr)?;
    zw.write_all(&serde_json::to_vec(&meta).map_err(|e| CaptureError::invalid(path, e))?).map_err(ioerr)?;
    for (i, (c, d)) in frames.iter().enumerate() {
        if d.dims() != (dw, dh) {
            return Err(CaptureError::invalid(path, "all depth maps must have one size"));
        }
        let jpg = crate::folder::encode_color(c, Some(95), path)?;
        zw.start_file(format!("rgbd/{i}.jpg"), opts).map_err(zerr)?;
        zw.write_all(&jpg).map_err(ioerr)?;
        zw.start_file(format!("rgbd/{i}.depth"), opts).map_err(zerr)?;
        zw.write_all(&encode_depth(d)?).map_err(ioerr)?;
    }
    zw.finish().map_err(zerr)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn frames(n: usize) -> Vec<(Image<u8>, DepthMap)> {
        (0..n)
            .map(|k| {
                let c: Vec<u8> = (0..64 * 48 * 3).map(|i| ((i / 3 + k * 10) % 200) as u8).collect();
                let d: Vec<f32> = (0..16 * 12).map(|i| if i == 5 { 0.0 } else { 0.3 + i as f32 * 0.001 }).collect();
                (Image::from_vec(64, 48, 3, c).unwrap(), DepthMap::from_vec(16, 12, 1, d).unwrap())
            })
            .collect()
    }

    #[test]
    fn round_trip_and_registration() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.r3d");
        let cam = Camera::new(50.0, 51.0, 31.5, 23.5, 64, 48);
        let fr = frames(3);
        write_r3d(&p, &cam, &fr, 30.0).unwrap();
        let cap = crate::open_capture(&p, &OpenOptions::default()).unwrap();
        assert_eq!(cap.format, CaptureFormat::Record3d);
        assert_eq!(cap.len(), 3);
        assert_eq!(cap.intrinsics, cam);
        assert!((cap.frames[2].t_s - 2.0 / 30.0).abs() < 1e-9);
        let f = cap.load_frame(1).unwrap();
        assert_eq!(f.depth.dims(), (64, 48));
        // Colour pixel (4..8, 0..4) lies in depth pixel (1, 0) = 0.301.
        assert!((f.depth.get(5, 2, 0) - 0.301).abs() < 1e-6);
        assert!(f.depth.get(21, 0, 0).is_nan(), "depth pixel 5 was 0");
        assert!(cap.notes.iter().any(|n| n.contains("nearest")));
    }

    #[test]
    fn depth_codec_rejects_wrong_sizes() {
        let d = DepthMap::from_vec(4, 2, 1, vec![0.5; 8]).unwrap();
        let enc = encode_depth(&d).unwrap();
        assert!(decode_depth(&enc, 4, 2, Path::new("x.depth")).is_ok());
        let e = decode_depth(&enc, 4, 3, Path::new("x.depth")).unwrap_err().to_string();
        assert!(e.contains("x.depth"), "{e}");
        assert!(decode_depth(&enc, 2, 2, Path::new("x.depth")).is_err());
        assert!(decode_depth(&enc[..enc.len() / 2], 4, 2, Path::new("x.depth")).is_err());
    }
}

#[cfg(test)]
mod infer_tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn depth_size_inferred_without_dw_dh() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("old.r3d");
        let cam = Camera::new(50.0, 50.0, 31.5, 23.5, 64, 48);
        let c = Image::new(64, 48, 3, 90u8);
        let d = DepthMap::new(16, 12, 1, 0.42);
        write_r3d(&p, &cam, &[(c, d)], 30.0).unwrap();
        // Rewrite the metadata without dw/dh.
        let bytes = std::fs::read(&p).unwrap();
        let mut zin = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
        let p2 = dir.path().join("old2.r3d");
        let mut zw = zip::ZipWriter::new(File::create(&p2).unwrap());
        let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
        for i in 0..zin.len() {
            let mut e = zin.by_index(i).unwrap();
            let name = e.name().to_string();
            let mut buf = vec![];
            e.read_to_end(&mut buf).unwrap();
            if name == "metadata" {
                let mut v: serde_json::Value = serde_json::from_slice(&buf).unwrap();
                v.as_object_mut().unwrap().remove("dw");
                v.as_object_mut().unwrap().remove("dh");
                buf = serde_json::to_vec(&v).unwrap();
            }
            zw.start_file(name, opts).unwrap();
            zw.write_all(&buf).unwrap();
        }
        zw.finish().unwrap();
        let cap = crate::open_capture(&p2, &OpenOptions::default()).unwrap();
        let f = cap.load_frame(0).unwrap();
        assert_eq!(f.depth.dims(), (64, 48));
        assert!((f.depth.get(10, 10, 0) - 0.42).abs() < 1e-6);
    }
}
