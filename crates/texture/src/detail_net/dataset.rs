//! The training folder of `hifihead train-detail --dataset DIR`.
//!
//! ```text
//! DIR/
//!   fitted_albedo/NAME.png   input of the albedo network: the fitted albedo (sRGB)
//!   fitted_normal/NAME.png   input of the normal network: the fitted normal map
//!                            (tangent space, stored (n + 1) / 2, MikkTSpace, +Y up)
//!   albedo/NAME.png          target albedo (sRGB)
//!   normal/NAME.png          target normal map
//!   mask/NAME.png            optional: where the losses count (grey; 255 = fully),
//!                            e.g. the face region of the UV layout; default: everywhere
//!   regions.png              optional: the UV layout's region labels (grey level =
//!                            region id, 0 = none) for facial region replacement
//! ```
//!
//! Every `NAME` in `albedo/` needs its three partners; all maps of the folder have one
//! size (the model's UV layout, e.g. 2048²), at least [`MIN_SIDE`] and a multiple of 8.
//! Colour PNGs may be RGB or RGBA (alpha is ignored). The paper trains on 4000 pairs made
//! from 200 artist maps by augmentation and regional fitting; here the augmentation runs
//! on the fly ([`super::augment`]).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use hifihead_core::Image;
use hifihead_face::nn::Tensor;

use super::{DetailNetError, Result};

/// The smallest map side a dataset may have.
pub const MIN_SIDE: usize = 16;
/// Decoded samples are kept in memory while they total at most this many bytes.
const CACHE_BYTES: usize = 1 << 30;

/// The four map folders, in [`RawSample`]'s order.
pub const MAP_DIRS: [&str; 4] = ["fitted_albedo", "fitted_normal", "albedo", "normal"];

/// One pair of maps as decoded (8-bit).
#[derive(Clone, Debug)]
pub struct RawSample {
    /// `fitted_albedo`, `fitted_normal`, `albedo`, `normal` (3 channels each).
    pub maps: [Image<u8>; 4],
    /// 1 channel, or `None` (everywhere).
    pub mask: Option<Image<u8>>,
}

/// One training example, cropped, in the networks' domain (`2v − 1`; the mask in [0, 1]).
#[derive(Clone, Debug)]
pub struct Sample {
    pub fitted_albedo: Tensor<f32>,
    pub fitted_normal: Tensor<f32>,
    pub albedo: Tensor<f32>,
    pub normal: Tensor<f32>,
    pub mask: Tensor<f32>,
    /// The region labels of the crop (`1 × h × w`, ids as numbers), when the dataset has them.
    pub regions: Option<Tensor<f32>>,
}

/// An opened dataset (module doc).
#[derive(Debug)]
pub struct Dataset {
    pub dir: PathBuf,
    pub names: Vec<String>,
    /// Map size `(width, height)`.
    pub size: (usize, usize),
    pub regions: Option<Image<u8>>,
    cache: Mutex<Vec<Option<Arc<RawSample>>>>,
    cacheable: bool,
}

fn dims(path: &Path) -> Result<(usize, usize)> {
    if !path.is_file() {
        return Err(DetailNetError::dataset(path, "missing (every map in albedo/ needs its partners; see the layout)"));
    }
    let (w, h) = image::image_dimensions(path)
        .map_err(|e| DetailNetError::dataset(path, format!("cannot read the PNG header: {e}")))?;
    Ok((w as usize, h as usize))
}

impl Dataset {
    /// Opens `dir`: lists the pairs and checks that every file exists and that all maps
    /// have one valid size (PNG headers only; pixels are decoded on use).
    pub fn open(dir: &Path) -> Result<Self> {
        if !dir.is_dir() {
            return Err(DetailNetError::dataset(dir, "not a folder"));
        }
        let albedo_dir = dir.join("albedo");
        let entries =
            std::fs::read_dir(&albedo_dir).map_err(|e| DetailNetError::dataset(&albedo_dir, format!("{e}")))?;
        let mut names = Vec::new();
        for e in entries {
            let e = e.map_err(|e| DetailNetError::Io { path: albedo_dir.clone(), source: e })?;
            let p = e.path();
            if p.extension().and_then(|x| x.to_str()).is_some_and(|x| x.eq_ignore_ascii_case("png")) {
                if let Some(stem) = p.file_stem().and_then(|s| s.to_str()) {
                    names.push(stem.to_string());
                }
            }
        }
        names.sort();
        if names.is_empty() {
            return Err(DetailNetError::dataset(&albedo_dir, "no PNG maps"));
        }
        let mut size = None;
        let mut check = |p: &Path| -> Result<()> {
            let d = dims(p)?;
            match size {
                None => {
                    if d.0 < MIN_SIDE || d.1 < MIN_SIDE || !d.0.is_multiple_of(8) || !d.1.is_multiple_of(8) {
                        return Err(DetailNetError::dataset(
                            p,
                            format!(
                                "{}×{}: maps must be at least {MIN_SIDE} and a multiple of 8 on each side",
                                d.0, d.1
                            ),
                        ));
                    }
                    size = Some(d);
                }
                Some(s) if s != d => {
                    return Err(DetailNetError::dataset(
                        p,
                        format!("{}×{}, but the dataset's maps are {}×{}", d.0, d.1, s.0, s.1),
                    ))
                }
                _ => {}
            }
            Ok(())
        };
        for name in &names {
            for sub in MAP_DIRS {
                check(&dir.join(sub).join(format!("{name}.png")))?;
            }
            let m = dir.join("mask").join(format!("{name}.png"));
            if m.exists() {
                check(&m)?;
            }
        }
        let rp = dir.join("regions.png");
        let regions = if rp.exists() {
            check(&rp)?;
            Some(hifihead_core::io::read_gray8(&rp)?)
        } else {
            None
        };
        let size = size.unwrap_or((0, 0));
        let per_sample = size.0 * size.1 * 13;
        let cacheable = per_sample * names.len() <= CACHE_BYTES;
        let n = names.len();
        Ok(Dataset { dir: dir.to_path_buf(), names, size, regions, cache: Mutex::new(vec![None; n]), cacheable })
    }

    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The path of map `sub` (one of [`MAP_DIRS`] or `"mask"`) of pair `i`.
    pub fn path(&self, sub: &str, i: usize) -> PathBuf {
        self.dir.join(sub).join(format!("{}.png", self.names[i]))
    }

    /// Decodes pair `i` (kept in memory when the whole dataset fits [`CACHE_BYTES`]).
    pub fn load(&self, i: usize) -> Result<Arc<RawSample>> {
        if let Some(s) = self.cache.lock().ok().and_then(|c| c.get(i).cloned().flatten()) {
            return Ok(s);
        }
        let read = |sub: &str| -> Result<Image<u8>> {
            let p = self.path(sub, i);
            let img = hifihead_core::io::read_rgb8(&p)?;
            if img.dims() != self.size {
                return Err(DetailNetError::dataset(
                    &p,
                    format!("{:?} changed size since the dataset was opened", img.dims()),
                ));
            }
            Ok(img)
        };
        let maps = [read(MAP_DIRS[0])?, read(MAP_DIRS[1])?, read(MAP_DIRS[2])?, read(MAP_DIRS[3])?];
        let mp = self.path("mask", i);
        let mask = if mp.exists() { Some(hifihead_core::io::read_gray8(&mp)?) } else { None };
        let s = Arc::new(RawSample { maps, mask });
        if self.cacheable {
            if let Ok(mut c) = self.cache.lock() {
                c[i] = Some(s.clone());
            }
        }
        Ok(s)
    }

    /// The `side²` crop of pair `i` at `(x0, y0)` in the networks' domain.
    pub fn sample(&self, i: usize, x0: usize, y0: usize, side: usize) -> Result<Sample> {
        let raw = self.load(i)?;
        let to = |img: &Image<u8>| crop_tensor(img, x0, y0, side, |v| v as f32 / 255.0 * 2.0 - 1.0);
        let mask = match &raw.mask {
            Some(m) => crop_tensor(m, x0, y0, side, |v| v as f32 / 255.0),
            None => Tensor { c: 1, h: side, w: side, data: vec![1.0; side * side] },
        };
        Ok(Sample {
            fitted_albedo: to(&raw.maps[0]),
            fitted_normal: to(&raw.maps[1]),
            albedo: to(&raw.maps[2]),
            normal: to(&raw.maps[3]),
            mask,
            regions: self.regions.as_ref().map(|r| crop_tensor(r, x0, y0, side, |v| v as f32)),
        })
    }
}

/// A `side²` crop of an interleaved image as a `c × side × side` tensor through `f`.
pub fn crop_tensor(img: &Image<u8>, x0: usize, y0: usize, side: usize, f: impl Fn(u8) -> f32) -> Tensor<f32> {
    let c = img.channels();
    let mut t = Tensor::zeros(c, side, side);
    for y in 0..side.min(img.height().saturating_sub(y0)) {
        for x in 0..side.min(img.width().saturating_sub(x0)) {
            let px = img.pixel(x0 + x, y0 + y);
            for (ci, &v) in px.iter().enumerate() {
                t.data[(ci * side + y) * side + x] = f(v);
            }
        }
    }
    t
}

/// Writes a small **synthetic** dataset in the layout above to `dir` (tests, and a
/// first run of `hifihead train-detail`; not face maps): targets with a dot pattern (albedo: darker
/// dots on a per-pair skin tone; normal: bumps on the dots), inputs that lost it
/// (the fitted albedo a blurred, paler copy; the fitted normal flat), regions (left
/// and right halves) and a mask that leaves out a border.
pub fn write_synthetic(dir: &Path, pairs: usize, side: usize) -> Result<()> {
    for sub in ["fitted_albedo", "fitted_normal", "albedo", "normal", "mask"] {
        let d = dir.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| DetailNetError::Io { path: d.clone(), source: e })?;
    }
    for p in 0..pairs {
        let q = (p % 5) as f32;
        let tone = [0.75 - 0.1 * q, 0.55 - 0.08 * q, 0.45 - 0.07 * q];
        let mut albedo = Image::new(side, side, 3, 0u8);
        let mut fitted = Image::new(side, side, 3, 0u8);
        let mut normal = Image::new(side, side, 3, 0u8);
        let mut flat = Image::new(side, side, 3, 0u8);
        let mut mask = Image::new(side, side, 1, 0u8);
        let dot = |x: usize, y: usize| {
            let (dx, dy) = (((x + 3 * p) % 6) as f32 - 2.5, ((y + p) % 6) as f32 - 2.5);
            (1.0 - (dx * dx + dy * dy) / 4.0).max(0.0)
        };
        for y in 0..side {
            for x in 0..side {
                let d = dot(x, y);
                for c in 0..3 {
                    albedo.set(x, y, c, ((tone[c] * (1.0 - 0.5 * d)) * 255.0) as u8);
                    // The fitted albedo: the dots blurred to a third of their
                    // contrast, the whole paler (what a low-frequency fit keeps).
                    let blurred = (0..9).map(|k| dot(x + k % 3, y + k / 3)).sum::<f32>() / 9.0;
                    fitted.set(x, y, c, ((0.85 * tone[c] * (1.0 - 0.5 * blurred / 1.5) + 0.08) * 255.0) as u8);
                }
                let (gx, gy) = (dot(x + 1, y) - d, dot(x, y + 1) - d);
                let n = [-0.8 * gx, 0.8 * gy, 1.0];
                let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                for c in 0..3 {
                    normal.set(x, y, c, ((0.5 * n[c] / l + 0.5) * 255.0) as u8);
                }
                flat.pixel_mut(x, y).copy_from_slice(&[128, 128, 255]);
                let inside = x >= 4 && y >= 4 && x + 4 < side && y + 4 < side;
                mask.set(x, y, 0, if inside { 255 } else { 0 });
            }
        }
        let name = format!("pair{p:02}.png");
        hifihead_core::io::write_u8(dir.join("albedo").join(&name), &albedo)?;
        hifihead_core::io::write_u8(dir.join("fitted_albedo").join(&name), &fitted)?;
        hifihead_core::io::write_u8(dir.join("normal").join(&name), &normal)?;
        hifihead_core::io::write_u8(dir.join("fitted_normal").join(&name), &flat)?;
        hifihead_core::io::write_u8(dir.join("mask").join(&name), &mask)?;
    }
    let mut regions = Image::new(side, side, 1, 0u8);
    for y in 0..side {
        for x in 0..side {
            regions.set(x, y, 0, if x < side / 2 { 1 } else { 2 });
        }
    }
    hifihead_core::io::write_u8(dir.join("regions.png"), &regions)?;
    Ok(())
}
