//! hifihead-capture: RGB-D capture readers and writers (DESIGN §6).
//!
//! Every reader turns its format into one [`Capture`]: the colour camera's
//! intrinsics, the native depth unit and a list of [`FrameRef`]s. Frames are decoded
//! lazily — [`Capture::load_frame`] decodes one (colour as linear `Image<f32>`, depth
//! as a [`DepthMap`] in metres with NaN for invalid pixels, registered to the colour
//! resolution); [`Capture::load_all`] decodes every frame in parallel when asked.
//!
//! Formats ([`CaptureFormat`], detected by [`open_capture`]):
//! - **canonical folder** (`capture.json` + `color/` + `depth/`, [`folder`]); written by
//!   [`folder::CaptureWriter`] (used by `synth`) and [`folder::write_capture`];
//! - **Record3D `.r3d`** (zip: `metadata` JSON, `rgbd/N.jpg`, LZFSE float32 `rgbd/N.depth`, [`r3d`]);
//! - **hifi3dface test-data layout** (`img_names.txt` of `colour,depth` pairs, [`hifi3d`]);
//! - **single RGB-D frame** (`.jpg` + `.npy` depth in metres + `.npy` 3×3 K, [`single`]);
//! - **TrueDepth PNG folder** (`rgb_T.png` + 16-bit `depth_T.png` in 0.1 mm + `DepthMetadata.json`, [`single`]).
//!
//! Ground truth (`gt/` beside `capture.json`, synthetic captures only) is part of the
//! format: [`gt::GroundTruthWriter`] writes it, [`gt::read_ground_truth`] reads it.
//!
//! Depth registration: when a format stores depth at another resolution than colour
//! (Record3D: 256×192 depth for 1920×1440 colour), each colour pixel takes the depth
//! sample whose pixel area contains it (nearest neighbour under the pixel-centre
//! convention of DESIGN §3). Nearest neighbour never blends samples, so no depth is
//! ever invented between a face and the background behind it (no blurring across
//! depth edges); the cost is blocky edges at the depth sensor's resolution.
//!
//! Limits (DESIGN §10): ≤ 10,000 frames, archive entries ≤ 512 MiB unpacked, no `..`
//! or absolute paths in archives or manifests, images ≤ 8192². Every error names the
//! file and the reason ([`CaptureError`]).
//!
//! ```no_run
//! use hifihead_capture::{open_capture, OpenOptions};
//! let cap = open_capture("selfie.r3d".as_ref(), &OpenOptions::default())?;
//! println!("{} frames, fx = {}", cap.len(), cap.intrinsics.fx);
//! let f0 = cap.load_frame(0)?;
//! assert_eq!(f0.depth.dims(), f0.color.dims());
//! # Ok::<(), hifihead_capture::CaptureError>(())
//! ```

pub mod depth_filter;
pub mod error;
pub mod folder;
pub mod gt;
pub mod hifi3d;
pub mod npy;
pub mod r3d;
pub mod register;
pub mod select;
pub mod single;

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use hifihead_core::{Camera, DepthMap, Image};
use rayon::prelude::*;

pub use error::{CaptureError, Result};
pub use folder::{write_capture, CaptureWriter};

/// Most frames a capture may have (DESIGN §10).
pub const MAX_FRAMES: usize = 10_000;
/// Largest unpacked archive entry (DESIGN §10).
pub const MAX_ENTRY_BYTES: u64 = 512 * 1024 * 1024;
/// Largest image side (DESIGN §10).
pub const MAX_IMAGE_SIDE: usize = hifihead_core::image::MAX_IMAGE_SIDE;

/// Which reader produced a capture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CaptureFormat {
    Folder,
    Record3d,
    Hifi3dface,
    SingleFrame,
    TrueDepthPng,
}

/// Options for [`open_capture`].
#[derive(Clone, Debug, Default)]
pub struct OpenOptions {
    /// Intrinsics `fx, fy, cx, cy` at the colour resolution, for formats that do not
    /// store them (hifi3dface layout). Overrides stored intrinsics elsewhere.
    pub intrinsics: Option<[f64; 4]>,
    /// Depth unit in metres for 16-bit depth PNGs whose format does not say it
    /// (TrueDepth folders: default 1e-4; single-channel hifi3dface PNGs: default 1e-3).
    pub depth_unit_m: Option<f64>,
}

/// Parses intrinsics `fx,fy,cx,cy` (the CLI's `--intrinsics`): four finite numbers
/// with fx, fy > 0; the error says what is wrong with the text.
pub fn parse_intrinsics(text: &str) -> std::result::Result<[f64; 4], String> {
    if text.len() > 256 {
        return Err(format!("{} characters, expected fx,fy,cx,cy", text.len()));
    }
    let v: Vec<f64> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| format!("{text:?}: {e}"))?;
    match v[..] {
        [fx, fy, cx, cy] if v.iter().all(|x| x.is_finite()) && fx > 0.0 && fy > 0.0 => Ok([fx, fy, cx, cy]),
        _ => Err(format!("{text:?}: need fx,fy,cx,cy with fx, fy > 0")),
    }
}

/// One decoded frame.
#[derive(Clone, Debug)]
pub struct Frame {
    pub index: usize,
    pub t_s: f64,
    /// Linear RGB in [0, 1], the capture's colour resolution.
    pub color: Image<f32>,
    /// Metres, NaN = invalid, registered to `color`'s resolution.
    pub depth: DepthMap,
}

#[derive(Clone, Debug)]
pub(crate) enum ColorSrc {
    File(PathBuf),
    Zip(String),
}

#[derive(Clone, Debug)]
pub(crate) enum DepthSrc {
    /// Single-channel 16-bit PNG, codes × unit_m.
    Png { path: PathBuf, unit_m: f64 },
    /// float32 EXR in metres.
    Exr(PathBuf),
    /// float32/float64 `.npy` in metres.
    Npy(PathBuf),
    /// hifi3dface 8-bit colour PNG: depth_mm = (R·255 + G) / 10.
    HifiRgb(PathBuf),
    /// Record3D LZFSE-compressed float32 in an archive.
    ZipLzfse { name: String, width: usize, height: usize },
}

/// One frame of a capture, not yet decoded.
#[derive(Clone, Debug)]
pub struct FrameRef {
    pub index: usize,
    /// Seconds from the first frame.
    pub t_s: f64,
    pub(crate) color: ColorSrc,
    pub(crate) depth: DepthSrc,
}

impl FrameRef {
    /// Where the colour comes from (a path, or an archive entry name).
    pub fn color_name(&self) -> String {
        match &self.color {
            ColorSrc::File(p) => p.display().to_string(),
            ColorSrc::Zip(n) => n.clone(),
        }
    }
}

/// A capture: intrinsics and lazily decoded frames.
#[derive(Debug)]
pub struct Capture {
    pub format: CaptureFormat,
    /// The file or folder it was read from.
    pub source: PathBuf,
    /// The colour camera (depth is registered to it), at the colour resolution.
    pub intrinsics: Camera,
    /// The native unit of the stored depth in metres (1e-3 for mm PNGs; 1.0 for float metres).
    pub depth_unit_m: f64,
    pub frames: Vec<FrameRef>,
    /// Human-readable remarks from the reader (resampling, assumed units).
    pub notes: Vec<String>,
    pub(crate) archive: Option<Mutex<zip::ZipArchive<File>>>,
}

impl Capture {
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Decodes frame `i` (colour + registered depth).
    pub fn load_frame(&self, i: usize) -> Result<Frame> {
        let fr = self.frame_ref(i)?;
        let color = self.load_color(i)?;
        let depth = self.load_depth(i)?;
        Ok(Frame { index: fr.index, t_s: fr.t_s, color, depth })
    }

    /// Decodes every frame in parallel (memory: ~4.9 MB per 640×480 frame).
    pub fn load_all(&self) -> Result<Vec<Frame>> {
        (0..self.len()).into_par_iter().map(|i| self.load_frame(i)).collect()
    }

    fn frame_ref(&self, i: usize) -> Result<&FrameRef> {
        self.frames
            .get(i)
            .ok_or_else(|| CaptureError::invalid(&self.source, format!("frame {i} of {} does not exist", self.len())))
    }

    /// Decodes the colour of frame `i` as linear RGB at the capture's resolution.
    pub fn load_color(&self, i: usize) -> Result<Image<f32>> {
        self.load_colour_with(i, |p| Ok(hifihead_core::io::read_rgb_linear(p)?), decode_color_bytes)
    }

    /// Decodes the colour of frame `i` as 8-bit sRGB codes (3 channels) — what the face
    /// detector and the landmark predictor read — without the linear round trip of
    /// [`Capture::load_color`].
    pub fn load_rgb8(&self, i: usize) -> Result<Image<u8>> {
        self.load_colour_with(i, |p| Ok(hifihead_core::io::read_rgb8(p)?), decode_rgb8_bytes)
    }

    /// Decodes the colour of frame `i` as 8-bit sRGB at 1/`denom` of the capture's
    /// resolution (`denom` 1, 2, 4 or 8; each side rounded up). A JPEG is decoded at
    /// that scale by the DCT itself (`jpeg-decoder`'s scaled inverse DCT: the entropy
    /// decoding is the same, the inverse transform, upsampling and colour conversion
    /// touch 1/`denom`² of the pixels); other formats are decoded in full and
    /// box-averaged. Pixel `(x, y)` of the result covers the full-resolution pixels
    /// `[x·denom, (x+1)·denom)`, so its centre is at `x·denom + (denom − 1)/2`
    /// ([`reduced_to_full`]).
    pub fn load_rgb8_reduced(&self, i: usize, denom: usize) -> Result<Image<u8>> {
        let denom = match denom {
            0 | 1 => return self.load_rgb8(i),
            2 | 4 | 8 => denom,
            d => {
                return Err(CaptureError::invalid(
                    &self.source,
                    format!("reduced decoding by 1/{d}: the DCT scales by 1/2, 1/4 or 1/8 only"),
                ))
            }
        };
        let fr = self.frame_ref(i)?;
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        let want = (w.div_ceil(denom), h.div_ceil(denom));
        let (bytes, path) = match &fr.color {
            ColorSrc::File(p) => {
                let jpeg = p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    let e = e.to_ascii_lowercase();
                    e == "jpg" || e == "jpeg"
                });
                if !jpeg {
                    return Ok(box_reduce(&self.load_rgb8(i)?, denom));
                }
                (std::fs::read(p).map_err(|e| CaptureError::io(p, e))?, p.clone())
            }
            ColorSrc::Zip(name) => (self.read_entry(name)?, self.source.join(name)),
        };
        if !bytes.starts_with(&[0xFF, 0xD8]) {
            let full = decode_rgb8_bytes(&bytes, &path)?;
            if full.dims() != (w, h) {
                return Err(CaptureError::invalid(
                    &path,
                    format!("colour is {}×{}, the capture's intrinsics are for {w}×{h}", full.width(), full.height()),
                ));
            }
            return Ok(box_reduce(&full, denom));
        }
        let img = decode_jpeg_reduced(&bytes, &path, (w, h), denom)?;
        if img.dims() != want {
            return Err(CaptureError::invalid(
                &path,
                format!(
                    "colour decodes to {}×{} at 1/{denom}, the capture's intrinsics ({w}×{h}) want {}×{}",
                    img.width(),
                    img.height(),
                    want.0,
                    want.1
                ),
            ));
        }
        Ok(img)
    }

    /// The one colour loader behind [`Capture::load_color`] and [`Capture::load_rgb8`]:
    /// reads frame `i` from its file or archive entry with the given decoder and checks
    /// its size against the intrinsics.
    fn load_colour_with<T: Copy>(
        &self,
        i: usize,
        read_file: impl Fn(&Path) -> Result<Image<T>>,
        decode_bytes: impl Fn(&[u8], &Path) -> Result<Image<T>>,
    ) -> Result<Image<T>> {
        let fr = self.frame_ref(i)?;
        let img = match &fr.color {
            ColorSrc::File(p) => read_file(p)?,
            ColorSrc::Zip(name) => {
                let bytes = self.read_entry(name)?;
                decode_bytes(&bytes, &self.source.join(name))?
            }
        };
        let (w, h) = img.dims();
        if (w, h) != (self.intrinsics.width, self.intrinsics.height) {
            return Err(CaptureError::invalid(
                self.source.join(fr.color_name()),
                format!(
                    "colour is {w}×{h}, the capture's intrinsics are for {}×{}",
                    self.intrinsics.width, self.intrinsics.height
                ),
            ));
        }
        Ok(img)
    }

    /// Decodes the depth of frame `i` in metres (NaN invalid), registered to colour.
    pub fn load_depth(&self, i: usize) -> Result<DepthMap> {
        let fr = self.frame_ref(i)?;
        let (raw, name) = match &fr.depth {
            DepthSrc::Png { path, unit_m } => (hifihead_core::io::read_depth_png(path, *unit_m)?, path.clone()),
            DepthSrc::Exr(p) => (hifihead_core::io::read_depth_exr(p)?, p.clone()),
            DepthSrc::Npy(p) => (single::read_depth_npy(p)?, p.clone()),
            DepthSrc::HifiRgb(p) => (hifi3d::read_hifi_depth_png(p)?, p.clone()),
            DepthSrc::ZipLzfse { name, width, height } => {
                let bytes = self.read_entry(name)?;
                let path = self.source.join(name);
                (r3d::decode_depth(&bytes, *width, *height, &path)?, path)
            }
        };
        if !raw.data().iter().any(|z| z.is_finite() && *z > 0.0) {
            return Err(CaptureError::invalid(
                &name,
                "depth has no valid pixel: every value is NaN, zero or negative (wrong file, unit or sign?)",
            ));
        }
        register::to_color_resolution(&raw, self.intrinsics.width, self.intrinsics.height, &name)
    }

    /// Checks what a build needs before any work starts, so a broken capture is refused
    /// at once (exit 2) and not after minutes of selection: frame 0 decodes (colour at
    /// the capture's size, depth with at least one valid pixel).
    pub fn check_first_frame(&self) -> Result<()> {
        if self.is_empty() {
            return Err(CaptureError::invalid(&self.source, "the capture has no frames"));
        }
        self.load_rgb8(0)?;
        self.load_depth(0)?;
        Ok(())
    }

    /// Reads one archive entry with the size limit.
    pub(crate) fn read_entry(&self, name: &str) -> Result<Vec<u8>> {
        let archive = self
            .archive
            .as_ref()
            .ok_or_else(|| CaptureError::invalid(&self.source, format!("no archive to read {name} from")))?;
        let mut zip = archive.lock().map_err(|_| CaptureError::invalid(&self.source, "archive lock poisoned"))?;
        read_zip_entry(&mut zip, name, &self.source)
    }
}

/// Reads a zip entry by name, refusing entries over [`MAX_ENTRY_BYTES`] (checked on the
/// declared size and again while inflating, so a lying header cannot get past it).
pub(crate) fn read_zip_entry<R: std::io::Read + std::io::Seek>(
    zip: &mut zip::ZipArchive<R>,
    name: &str,
    archive_path: &Path,
) -> Result<Vec<u8>> {
    let path = archive_path.join(name);
    let entry = zip.by_name(name).map_err(|e| CaptureError::decode(&path, e))?;
    if entry.size() > MAX_ENTRY_BYTES {
        return Err(CaptureError::limit(&path, format!("entry unpacks to {} bytes (> 512 MiB)", entry.size())));
    }
    let mut out = Vec::with_capacity(entry.size().min(64 << 20) as usize);
    entry.take(MAX_ENTRY_BYTES + 1).read_to_end(&mut out).map_err(|e| CaptureError::decode(&path, e))?;
    if out.len() as u64 > MAX_ENTRY_BYTES {
        return Err(CaptureError::limit(&path, "entry unpacks to more than 512 MiB"));
    }
    Ok(out)
}

/// Decodes JPEG/PNG bytes to linear RGB, with the image-size limit.
pub(crate) fn decode_color_bytes(bytes: &[u8], path: &Path) -> Result<Image<f32>> {
    let img = decode_rgb8_bytes(bytes, path)?;
    Ok(hifihead_core::io::linear_from_rgb8(img.width(), img.height(), img.data()))
}

/// Decodes JPEG/PNG bytes to 8-bit sRGB (3 channels), with the image-size limit.
/// Full-resolution pixel coordinate of a coordinate in an image decoded at 1/`denom`
/// ([`Capture::load_rgb8_reduced`]).
pub fn reduced_to_full(v: f64, denom: usize) -> f64 {
    v * denom as f64 + 0.5 * (denom as f64 - 1.0)
}

/// A JPEG decoded at 1/`denom` by the scaled inverse DCT (RGB or greyscale JPEGs).
fn decode_jpeg_reduced(bytes: &[u8], path: &Path, (w, h): (usize, usize), denom: usize) -> Result<Image<u8>> {
    let mut dec = jpeg_decoder::Decoder::new(std::io::Cursor::new(bytes));
    dec.read_info().map_err(|e| CaptureError::decode(path, e))?;
    let info = dec.info().ok_or_else(|| CaptureError::decode(path, "no JPEG header"))?;
    if (info.width as usize, info.height as usize) != (w, h) {
        return Err(CaptureError::invalid(
            path,
            format!("colour is {}×{}, the capture's intrinsics are for {w}×{h}", info.width, info.height),
        ));
    }
    check_side(path, w, h)?;
    let (sw, sh) =
        dec.scale(w.div_ceil(denom) as u16, h.div_ceil(denom) as u16).map_err(|e| CaptureError::decode(path, e))?;
    let pixels = dec.decode().map_err(|e| CaptureError::decode(path, e))?;
    let info = dec.info().ok_or_else(|| CaptureError::decode(path, "no JPEG header"))?;
    let (sw, sh) = (sw as usize, sh as usize);
    let data = match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 => pixels,
        jpeg_decoder::PixelFormat::L8 => pixels.iter().flat_map(|&v| [v, v, v]).collect(),
        f => return Err(CaptureError::unsupported(path, format!("JPEG pixel format {f:?} (need RGB or greyscale)"))),
    };
    Ok(Image::from_vec(sw, sh, 3, data)?)
}

/// Box-average by `denom` (sides rounded up; the last row/column averages what exists).
pub fn box_reduce(img: &Image<u8>, denom: usize) -> Image<u8> {
    let (w, h) = img.dims();
    let c = img.channels();
    let d = denom.max(1);
    let (tw, th) = (w.div_ceil(d).max(1), h.div_ceil(d).max(1));
    let mut out = Image::new(tw, th, c, 0u8);
    let src = img.data();
    let mut acc = vec![0u32; tw * c];
    let mut cnt = vec![0u32; tw];
    for ty in 0..th {
        acc.iter_mut().for_each(|a| *a = 0);
        cnt.iter_mut().for_each(|a| *a = 0);
        for y in ty * d..((ty + 1) * d).min(h) {
            let row = &src[y * w * c..(y + 1) * w * c];
            for x in 0..w {
                let tx = x / d;
                cnt[tx] += 1;
                for k in 0..c {
                    acc[tx * c + k] += row[x * c + k] as u32;
                }
            }
        }
        for tx in 0..tw {
            let n = cnt[tx].max(1);
            for k in 0..c {
                out.set(tx, ty, k, ((acc[tx * c + k] + n / 2) / n) as u8);
            }
        }
    }
    out
}

pub(crate) fn decode_rgb8_bytes(bytes: &[u8], path: &Path) -> Result<Image<u8>> {
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| CaptureError::decode(path, e))?;
    let (w, h) = reader.into_dimensions().map_err(|e| CaptureError::decode(path, e))?;
    check_side(path, w as usize, h as usize)?;
    let img = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| CaptureError::decode(path, e))?
        .decode()
        .map_err(|e| CaptureError::decode(path, e))?
        .to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok(Image::from_vec(w, h, 3, img.into_raw())?)
}

/// Width and height of an image file without decoding it.
pub(crate) fn image_dims(path: &Path) -> Result<(usize, usize)> {
    let reader = image::ImageReader::open(path)
        .map_err(|e| CaptureError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| CaptureError::io(path, e))?;
    let (w, h) = reader.into_dimensions().map_err(|e| CaptureError::decode(path, e))?;
    check_side(path, w as usize, h as usize)?;
    Ok((w as usize, h as usize))
}

pub(crate) fn image_dims_bytes(bytes: &[u8], path: &Path) -> Result<(usize, usize)> {
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| CaptureError::decode(path, e))?;
    let (w, h) = reader.into_dimensions().map_err(|e| CaptureError::decode(path, e))?;
    check_side(path, w as usize, h as usize)?;
    Ok((w as usize, h as usize))
}

pub(crate) fn check_side(path: &Path, w: usize, h: usize) -> Result<()> {
    if w == 0 || h == 0 {
        return Err(CaptureError::invalid(path, "image has zero size"));
    }
    if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(CaptureError::limit(path, format!("image is {w}×{h} (> {MAX_IMAGE_SIDE})")));
    }
    Ok(())
}

pub(crate) fn check_frames(path: &Path, n: usize) -> Result<()> {
    if n == 0 {
        return Err(CaptureError::invalid(path, "the capture has no frames"));
    }
    if n > MAX_FRAMES {
        return Err(CaptureError::limit(path, format!("{n} frames (> {MAX_FRAMES})")));
    }
    Ok(())
}

/// A relative path without `..`, root or prefix components (archives and manifests).
pub(crate) fn safe_relative(path_of_list: &Path, rel: &str) -> Result<PathBuf> {
    use std::path::Component;
    let p = Path::new(rel);
    if rel.is_empty() || rel.contains('\0') {
        return Err(CaptureError::invalid(path_of_list, format!("empty or invalid path {rel:?}")));
    }
    for c in p.components() {
        match c {
            Component::Normal(_) | Component::CurDir => {}
            _ => {
                return Err(CaptureError::limit(
                    path_of_list,
                    format!("path {rel:?} is absolute or leaves the capture (`..`)"),
                ))
            }
        }
    }
    if rel.starts_with('/') || rel.starts_with('\\') || rel.contains(":\\") {
        return Err(CaptureError::limit(path_of_list, format!("path {rel:?} is absolute")));
    }
    Ok(p.to_path_buf())
}

/// Opens a capture of any supported format, detected from the path:
/// a `.r3d` file; a folder with `capture.json` (canonical), `img_names.txt`
/// (hifi3dface), `DepthMetadata.json` or `depth_*.png` + `rgb_*.png` (TrueDepth), or
/// `*.npy` depth beside a `.jpg` (single frame); a `.jpg`/`.png` file with a `depth*.npy`
/// beside it; or a `capture.json` file.
pub fn open_capture(path: &Path, options: &OpenOptions) -> Result<Capture> {
    if !path.exists() {
        return Err(CaptureError::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
        ));
    }
    if path.is_dir() {
        if path.join("capture.json").is_file() {
            return folder::read_folder(path, options);
        }
        if path.join("img_names.txt").is_file() {
            return hifi3d::read_hifi3d(path, options);
        }
        if single::is_truedepth_folder(path) {
            return single::read_truedepth_folder(path, options);
        }
        if single::find_single_frame(path).is_some() {
            return single::read_single_frame(path, options);
        }
        return Err(CaptureError::unsupported(
            path,
            "no capture.json, img_names.txt, DepthMetadata.json/depth_*.png or image + depth .npy found",
        ));
    }
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    match ext.as_str() {
        "r3d" | "zip" => r3d::read_r3d(path, options),
        "json" => {
            let dir = path.parent().unwrap_or(Path::new("."));
            folder::read_folder(dir, options)
        }
        "jpg" | "jpeg" | "png" => single::read_single_frame(path, options),
        _ => {
            // Sniff: a zip archive is a Record3D file.
            let mut magic = [0u8; 4];
            let n = File::open(path).and_then(|mut f| f.read(&mut magic)).map_err(|e| CaptureError::io(path, e))?;
            if n == 4 && &magic == b"PK\x03\x04" {
                r3d::read_r3d(path, options)
            } else {
                Err(CaptureError::unsupported(path, "not a capture folder, .r3d archive or image file"))
            }
        }
    }
}
