//! The canonical capture folder (DESIGN §6): `capture.json`, `color/`, `depth/`.
//!
//! ```text
//! capture.json   {"format": "hifihead-capture", "version": 1,
//!                 "intrinsics": {"fx", "fy", "cx", "cy", "width", "height"},
//!                 "depth_unit_m": 0.001,
//!                 "frames": [{"color": "color/000000.jpg", "depth": "depth/000000.png", "t_s": 0.0}, ...]}
//! ```
//! Depth files are 16-bit PNGs in `depth_unit_m` (0 = invalid) or float32 EXR in metres.

use std::path::{Path, PathBuf};

use hifihead_core::{Camera, DepthMap, Image};
use serde::{Deserialize, Serialize};

use crate::error::{CaptureError, Result};
use crate::{
    check_frames, check_side, safe_relative, Capture, CaptureFormat, ColorSrc, DepthSrc, FrameRef, OpenOptions,
};

/// One entry of `frames`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FrameEntry {
    pub color: String,
    pub depth: String,
    #[serde(default)]
    pub t_s: f64,
}

/// The whole `capture.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub format: String,
    pub version: u32,
    /// `{fx, fy, cx, cy, width, height}`: `Camera`'s own serde form.
    pub intrinsics: Camera,
    pub depth_unit_m: f64,
    pub frames: Vec<FrameEntry>,
}

pub const FORMAT_NAME: &str = "hifihead-capture";

/// Parses and checks `capture.json` bytes (`path` names it in errors).
pub fn parse_manifest(bytes: &[u8], path: &Path) -> Result<Manifest> {
    let m: Manifest = serde_json::from_slice(bytes).map_err(|e| CaptureError::decode(path, e))?;
    if m.format != FORMAT_NAME {
        return Err(CaptureError::invalid(path, format!("format is {:?}, expected {FORMAT_NAME:?}", m.format)));
    }
    if m.version != 1 {
        return Err(CaptureError::unsupported(path, format!("capture version {}", m.version)));
    }
    let k = &m.intrinsics;
    check_side(path, k.width, k.height)?;
    if !(k.fx.is_finite() && k.fy.is_finite() && k.cx.is_finite() && k.cy.is_finite() && k.fx > 0.0 && k.fy > 0.0) {
        return Err(CaptureError::invalid(path, "intrinsics must be finite with fx, fy > 0"));
    }
    if !(m.depth_unit_m.is_finite() && m.depth_unit_m > 0.0 && m.depth_unit_m <= 1.0) {
        return Err(CaptureError::invalid(path, format!("depth_unit_m {} is not in (0, 1]", m.depth_unit_m)));
    }
    check_frames(path, m.frames.len())?;
    for f in &m.frames {
        safe_relative(path, &f.color)?;
        safe_relative(path, &f.depth)?;
        if !f.t_s.is_finite() {
            return Err(CaptureError::invalid(path, "a frame's t_s is not finite"));
        }
    }
    Ok(m)
}

/// Reads a canonical capture folder (frames are decoded lazily).
pub fn read_folder(dir: &Path, options: &OpenOptions) -> Result<Capture> {
    let mpath = dir.join("capture.json");
    let meta = std::fs::metadata(&mpath).map_err(|e| CaptureError::io(&mpath, e))?;
    if meta.len() > 64 << 20 {
        return Err(CaptureError::limit(&mpath, "capture.json is larger than 64 MiB"));
    }
    let bytes = std::fs::read(&mpath).map_err(|e| CaptureError::io(&mpath, e))?;
    let m = parse_manifest(&bytes, &mpath)?;
    let k = m.intrinsics;
    let mut cam = k;
    if let Some([fx, fy, cx, cy]) = options.intrinsics {
        cam = Camera::new(fx, fy, cx, cy, k.width, k.height);
    }
    let mut frames = Vec::with_capacity(m.frames.len());
    for (i, f) in m.frames.iter().enumerate() {
        let color = dir.join(safe_relative(&mpath, &f.color)?);
        let depth_path = dir.join(safe_relative(&mpath, &f.depth)?);
        let ext = depth_path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        let depth = match ext.as_str() {
            "png" => DepthSrc::Png { path: depth_path, unit_m: m.depth_unit_m },
            "exr" => DepthSrc::Exr(depth_path),
            "npy" => DepthSrc::Npy(depth_path),
            e => return Err(CaptureError::unsupported(&mpath, format!("depth file type .{e} (need .png or .exr)"))),
        };
        frames.push(FrameRef { index: i, t_s: f.t_s, color: ColorSrc::File(color), depth });
    }
    // Every listed file must exist (a capture.json that lies about its frames fails at
    // open, naming the first missing one), and frame 0's colour must have the size the
    // intrinsics are for.
    for f in &frames {
        let depth = match &f.depth {
            DepthSrc::Png { path, .. } | DepthSrc::Exr(path) | DepthSrc::Npy(path) => Some(path),
            _ => None,
        };
        let ColorSrc::File(c) = &f.color else { continue };
        for (what, p) in [("colour", Some(c)), ("depth", depth)] {
            if let Some(p) = p.filter(|p| !p.is_file()) {
                return Err(CaptureError::invalid(
                    &mpath,
                    format!("frame {} {what} {} is missing ({} frames listed)", f.index, p.display(), m.frames.len()),
                ));
            }
        }
    }
    if let Some(FrameRef { color: ColorSrc::File(c), .. }) = frames.first() {
        let (w, h) = crate::image_dims(c)?;
        if (w, h) != (k.width, k.height) {
            return Err(CaptureError::invalid(
                c,
                format!("colour is {w}×{h}, but capture.json's intrinsics are for {}×{}", k.width, k.height),
            ));
        }
    }
    Ok(Capture {
        format: CaptureFormat::Folder,
        source: dir.to_path_buf(),
        intrinsics: cam,
        depth_unit_m: m.depth_unit_m,
        frames,
        notes: vec![],
        archive: None,
    })
}

/// Writes a canonical capture folder frame by frame; `write_frame` may be called from
/// several threads; `finish` writes `capture.json` last (a folder without it is not a
/// capture, so an interrupted write is never mistaken for a complete one).
#[derive(Debug, Clone)]
pub struct CaptureWriter {
    pub dir: PathBuf,
    pub intrinsics: Camera,
    pub depth_unit_m: f64,
    /// JPEG quality 1–100 for colour; `None` writes PNG.
    pub jpeg_quality: Option<u8>,
}

impl CaptureWriter {
    /// Creates `dir/color` and `dir/depth`.
    pub fn create(dir: &Path, intrinsics: Camera, depth_unit_m: f64, jpeg_quality: Option<u8>) -> Result<Self> {
        for sub in ["color", "depth"] {
            let p = dir.join(sub);
            std::fs::create_dir_all(&p).map_err(|e| CaptureError::io(&p, e))?;
        }
        Ok(CaptureWriter { dir: dir.to_path_buf(), intrinsics, depth_unit_m, jpeg_quality })
    }

    /// Writes frame `i`: colour as 8-bit sRGB codes (3 channels), depth in metres.
    pub fn write_frame(&self, i: usize, color_srgb: &Image<u8>, depth: &DepthMap, t_s: f64) -> Result<FrameEntry> {
        let ext = if self.jpeg_quality.is_some() { "jpg" } else { "png" };
        let color = format!("color/{i:06}.{ext}");
        let depth_rel = format!("depth/{i:06}.png");
        let cpath = self.dir.join(&color);
        let bytes = encode_color(color_srgb, self.jpeg_quality, &cpath)?;
        hifihead_core::io::write_atomic(&cpath, |tmp| {
            std::fs::write(tmp, &bytes).map_err(|e| hifihead_core::CoreError::io(tmp, e))
        })?;
        hifihead_core::io::write_depth_png(self.dir.join(&depth_rel), depth, self.depth_unit_m)?;
        Ok(FrameEntry { color, depth: depth_rel, t_s })
    }

    /// Writes `capture.json`.
    pub fn finish(&self, frames: Vec<FrameEntry>) -> Result<()> {
        let c = &self.intrinsics;
        let m = Manifest {
            format: FORMAT_NAME.into(),
            version: 1,
            intrinsics: *c,
            depth_unit_m: self.depth_unit_m,
            frames,
        };
        let path = self.dir.join("capture.json");
        let text = serde_json::to_string_pretty(&m).map_err(|e| CaptureError::invalid(&path, e))?;
        hifihead_core::io::write_atomic(&path, |tmp| {
            std::fs::write(tmp, text.as_bytes()).map_err(|e| hifihead_core::CoreError::io(tmp, e))
        })?;
        Ok(())
    }
}

/// Encodes 8-bit RGB codes as JPEG (quality `q`) or PNG.
pub fn encode_color(img: &Image<u8>, jpeg_quality: Option<u8>, path: &Path) -> Result<Vec<u8>> {
    if img.channels() != 3 {
        return Err(CaptureError::invalid(path, format!("colour must have 3 channels, has {}", img.channels())));
    }
    let mut out = Vec::new();
    let (w, h) = (img.width() as u32, img.height() as u32);
    let res = match jpeg_quality {
        Some(q) => image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, q.clamp(1, 100)).encode(
            img.data(),
            w,
            h,
            image::ExtendedColorType::Rgb8,
        ),
        None => {
            use image::ImageEncoder;
            image::codecs::png::PngEncoder::new(&mut out).write_image(img.data(), w, h, image::ExtendedColorType::Rgb8)
        }
    };
    res.map_err(|e| CaptureError::decode(path, e))?;
    Ok(out)
}

/// Converts any capture to a canonical folder (colour PNG when `jpeg_quality` is None,
/// depth 16-bit PNG in mm). Frames are decoded one at a time.
pub fn write_capture(cap: &Capture, dir: &Path, jpeg_quality: Option<u8>) -> Result<()> {
    let w = CaptureWriter::create(dir, cap.intrinsics, 0.001, jpeg_quality)?;
    let mut entries = Vec::with_capacity(cap.len());
    for i in 0..cap.len() {
        let f = cap.load_frame(i)?;
        let codes = hifihead_core::io::rgb8_from_linear(&f.color);
        entries.push(w.write_frame(i, &codes, &f.depth, f.t_s)?);
    }
    w.finish(entries)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    pub(crate) fn tiny_frames(n: usize, w: usize, h: usize) -> Vec<(Image<u8>, DepthMap)> {
        (0..n)
            .map(|k| {
                let c: Vec<u8> = (0..w * h * 3).map(|i| ((i * 7 + k * 31) % 256) as u8).collect();
                let d: Vec<f32> =
                    (0..w * h).map(|i| if i % 11 == 0 { f32::NAN } else { 0.4 + (i % 50) as f32 * 0.01 }).collect();
                (Image::from_vec(w, h, 3, c).unwrap(), DepthMap::from_vec(w, h, 1, d).unwrap())
            })
            .collect()
    }

    #[test]
    fn folder_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let cam = Camera::new(500.0, 501.0, 15.5, 11.5, 32, 24);
        let w = CaptureWriter::create(dir.path(), cam, 0.001, None).unwrap();
        let frames = tiny_frames(3, 32, 24);
        let entries: Vec<_> =
            frames.iter().enumerate().map(|(i, (c, d))| w.write_frame(i, c, d, i as f64 / 30.0).unwrap()).collect();
        w.finish(entries).unwrap();
        let cap = crate::open_capture(dir.path(), &OpenOptions::default()).unwrap();
        assert_eq!(cap.format, CaptureFormat::Folder);
        assert_eq!(cap.len(), 3);
        assert_eq!(cap.intrinsics, cam);
        let f = cap.load_frame(2).unwrap();
        assert_eq!(hifihead_core::io::rgb8_from_linear(&f.color).data(), frames[2].0.data());
        for (a, b) in f.depth.data().iter().zip(frames[2].1.data()) {
            assert!(a.is_nan() == b.is_nan() && (a.is_nan() || (a - b).abs() < 0.0006), "{a} {b}");
        }
        assert!((cap.frames[1].t_s - 1.0 / 30.0).abs() < 1e-12);
    }

    #[test]
    fn manifest_rejects_escapes_and_limits() {
        let p = Path::new("capture.json");
        let base = |frames: &str| {
            format!(
                r#"{{"format":"hifihead-capture","version":1,"intrinsics":{{"fx":1,"fy":1,"cx":0,"cy":0,"width":4,"height":4}},"depth_unit_m":0.001,"frames":{frames}}}"#
            )
        };
        assert!(parse_manifest(base(r#"[{"color":"c.jpg","depth":"d.png"}]"#).as_bytes(), p).is_ok());
        for bad in
            [r#"[{"color":"../c.jpg","depth":"d.png"}]"#, r#"[{"color":"/etc/passwd","depth":"d.png"}]"#, r#"[]"#]
        {
            let e = parse_manifest(base(bad).as_bytes(), p).unwrap_err().to_string();
            assert!(e.contains("capture.json"), "{e}");
        }
        let big = base(r#"[{"color":"c.jpg","depth":"d.png"}]"#).replace("\"width\":4", "\"width\":9000");
        assert!(matches!(parse_manifest(big.as_bytes(), p), Err(CaptureError::Limit { .. })));
    }
}
