//! Image, depth-map and EXR I/O with typed errors naming the file.
//!
//! Colour images are decoded from sRGB to linear f32 in [0, 1]; writers encode back to
//! sRGB. Depth PNGs are 16-bit with an explicit unit (`unit_m`, e.g. 0.001 for mm);
//! code 0 is invalid and reads as NaN. EXR depth is float32 metres in channel `Z`
//! (or the first channel). Every writer writes to a temporary name and renames.

use std::path::{Path, PathBuf};

use crate::colour::{linear_from_srgb8_table, srgb8_from_linear};
use crate::error::{CoreError, Result};
use crate::image::{check_image_size, DepthMap, Image};

fn decode_err(path: &Path, e: impl std::fmt::Display) -> CoreError {
    CoreError::decode(path, e)
}

fn open_dynamic(path: &Path) -> Result<image::DynamicImage> {
    let reader = image::ImageReader::open(path)
        .map_err(|e| CoreError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| CoreError::io(path, e))?;
    let (w, h) = reader.into_dimensions().map_err(|e| decode_err(path, e))?;
    check_image_size(path, w as usize, h as usize)?;
    let reader = image::ImageReader::open(path)
        .map_err(|e| CoreError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| CoreError::io(path, e))?;
    reader.decode().map_err(|e| decode_err(path, e))
}

/// Reads an 8-bit colour image (PNG, JPEG) as linear RGB f32.
pub fn read_rgb_linear(path: impl AsRef<Path>) -> Result<Image<f32>> {
    let path = path.as_ref();
    let rgb = open_dynamic(path)?.to_rgb8();
    Ok(linear_from_rgb8(rgb.width() as usize, rgb.height() as usize, rgb.as_raw()))
}

/// Reads an 8-bit colour image as its raw sRGB codes (3 channels).
pub fn read_rgb8(path: impl AsRef<Path>) -> Result<Image<u8>> {
    let path = path.as_ref();
    let rgb = open_dynamic(path)?.to_rgb8();
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    Image::from_vec(w, h, 3, rgb.into_raw())
}

/// Reads an image as 8-bit greyscale (masks, luminance).
pub fn read_gray8(path: impl AsRef<Path>) -> Result<Image<u8>> {
    let path = path.as_ref();
    let g = open_dynamic(path)?.to_luma8();
    let (w, h) = (g.width() as usize, g.height() as usize);
    Image::from_vec(w, h, 1, g.into_raw())
}

/// Linear f32 RGB from interleaved 8-bit sRGB codes.
pub fn linear_from_rgb8(width: usize, height: usize, rgb: &[u8]) -> Image<f32> {
    let t = linear_from_srgb8_table();
    let data = rgb.iter().map(|&c| t[c as usize]).collect();
    Image::from_vec(width, height, 3, data).unwrap_or_else(|_| Image::new(width, height, 3, 0.0))
}

/// 8-bit sRGB codes of a linear image with 1, 3 or 4 channels (alpha is stored linearly).
pub fn rgb8_from_linear(img: &Image<f32>) -> Image<u8> {
    let c = img.channels();
    let data = img
        .data()
        .iter()
        .enumerate()
        .map(
            |(i, &v)| if c == 4 && i % 4 == 3 { (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8 } else { srgb8_from_linear(v) },
        )
        .collect();
    Image::from_vec(img.width(), img.height(), c, data).unwrap_or_else(|_| Image::new(0, 0, 1, 0))
}

/// A sibling temporary path for atomic writes: `dir/.name.tmp-PID`.
pub fn temp_sibling(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Writes with `write` to a temporary sibling, then renames onto `path`.
pub fn write_atomic(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = temp_sibling(path);
    match write(&tmp) {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            CoreError::io(path, e)
        }),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn format_for(path: &Path) -> Result<image::ImageFormat> {
    image::ImageFormat::from_path(path).map_err(|e| CoreError::Param(format!("{}: {e}", path.display())))
}

/// Writes 8-bit codes (1, 3 or 4 channels) as PNG or JPEG (chosen by extension; JPEG quality 95).
pub fn write_u8(path: impl AsRef<Path>, img: &Image<u8>) -> Result<()> {
    let path = path.as_ref();
    let colour = match img.channels() {
        1 => image::ExtendedColorType::L8,
        3 => image::ExtendedColorType::Rgb8,
        4 => image::ExtendedColorType::Rgba8,
        c => return Err(CoreError::Param(format!("cannot write a {c}-channel 8-bit image"))),
    };
    let fmt = format_for(path)?;
    write_atomic(path, |tmp| {
        let file = std::fs::File::create(tmp).map_err(|e| CoreError::io(tmp, e))?;
        let mut w = std::io::BufWriter::new(file);
        let (wd, ht) = (img.width() as u32, img.height() as u32);
        let res = match fmt {
            image::ImageFormat::Jpeg => {
                image::codecs::jpeg::JpegEncoder::new_with_quality(&mut w, 95).encode(img.data(), wd, ht, colour)
            }
            // Fast deflate: 2048² maps encode in ~20 ms instead of ~360 ms for ~12 % more
            // bytes (measured on a 2048² albedo).
            image::ImageFormat::Png => {
                use image::ImageEncoder;
                image::codecs::png::PngEncoder::new_with_quality(
                    &mut w,
                    image::codecs::png::CompressionType::Fast,
                    image::codecs::png::FilterType::Adaptive,
                )
                .write_image(img.data(), wd, ht, colour)
            }
            _ => image::write_buffer_with_format(&mut w, img.data(), wd, ht, colour, fmt),
        };
        res.map_err(|e| decode_err(path, e))?;
        use std::io::Write;
        w.flush().map_err(|e| CoreError::io(tmp, e))
    })
}

/// Writes a linear image (1, 3 or 4 channels) as sRGB PNG/JPEG.
pub fn write_srgb(path: impl AsRef<Path>, img: &Image<f32>) -> Result<()> {
    write_u8(path, &rgb8_from_linear(img))
}

/// Reads a 16-bit (or 8-bit) single-channel depth PNG; each code times `unit_m` is
/// metres and code 0 is invalid (NaN).
pub fn read_depth_png(path: impl AsRef<Path>, unit_m: f64) -> Result<DepthMap> {
    let path = path.as_ref();
    let img = open_dynamic(path)?;
    if img.color().channel_count() != 1 {
        return Err(decode_err(path, format!("depth PNG must have one channel, found {:?}", img.color())));
    }
    let g = img.to_luma16();
    let scale = if img.color().bytes_per_pixel() == 1 { 257.0 } else { 1.0 };
    let (w, h) = (g.width() as usize, g.height() as usize);
    let data = g.as_raw().iter().map(|&c| if c == 0 { f32::NAN } else { (c as f64 / scale * unit_m) as f32 }).collect();
    Image::from_vec(w, h, 1, data)
}

/// Writes a depth map as a 16-bit PNG in `unit_m`; NaN, ≤ 0 and out-of-range values become 0.
pub fn write_depth_png(path: impl AsRef<Path>, depth: &DepthMap, unit_m: f64) -> Result<()> {
    let path = path.as_ref();
    if depth.channels() != 1 {
        return Err(CoreError::Param("a depth map has one channel".into()));
    }
    let codes: Vec<u16> = depth
        .data()
        .iter()
        .map(|&z| {
            let c = (z as f64 / unit_m).round();
            if z.is_finite() && z > 0.0 && (1.0..=65535.0).contains(&c) {
                c as u16
            } else {
                0
            }
        })
        .collect();
    let buf: image::ImageBuffer<image::Luma<u16>, Vec<u16>> =
        image::ImageBuffer::from_raw(depth.width() as u32, depth.height() as u32, codes)
            .ok_or_else(|| CoreError::Param("depth size mismatch".into()))?;
    write_atomic(path, |tmp| buf.save_with_format(tmp, image::ImageFormat::Png).map_err(|e| decode_err(path, e)))
}

/// The most bytes the channels of an EXR we read may decode to (every layer, 4 bytes a
/// sample): 1 GiB, four float channels at 8192².
pub const MAX_EXR_BYTES: u64 = 1 << 30;

/// Reads float32 depth in metres from an EXR (channel `Z`, else `Y`/`R`/the first one).
pub fn read_depth_exr(path: impl AsRef<Path>) -> Result<DepthMap> {
    use exr::prelude::*;
    let path = path.as_ref();
    // The header first: the decoder allocates every channel of the declared data window
    // up front, so a lying header must be refused before it (found by fuzzing).
    let meta = exr::meta::MetaData::read_from_file(path, false).map_err(|e| decode_err(path, e))?;
    let mut bytes = 0u64;
    for header in meta.headers.iter() {
        let (w, h) = (header.layer_size.width(), header.layer_size.height());
        check_image_size(path, w, h)?;
        bytes = bytes.saturating_add((w as u64 * h as u64 * 4).saturating_mul(header.channels.list.len() as u64));
    }
    if bytes > MAX_EXR_BYTES {
        return Err(CoreError::Limit {
            path: path.to_path_buf(),
            what: "EXR decoded bytes",
            value: bytes,
            limit: MAX_EXR_BYTES,
        });
    }
    let img = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| decode_err(path, e))?;
    let layer = &img.layer_data;
    let (w, h) = (layer.size.width(), layer.size.height());
    check_image_size(path, w, h)?;
    let chans = &layer.channel_data.list;
    let pick = ["Z", "Y", "R"]
        .iter()
        .find_map(|n| chans.iter().find(|c| c.name.to_string() == *n))
        .or(chans.first())
        .ok_or_else(|| decode_err(path, "EXR has no channels"))?;
    let data: Vec<f32> =
        pick.sample_data.values_as_f32().map(|z| if z.is_finite() && z > 0.0 { z } else { f32::NAN }).collect();
    crate::image::Image::from_vec(w, h, 1, data).map_err(|e| decode_err(path, e))
}

/// Writes depth in metres as a one-channel float32 EXR (channel `Z`).
pub fn write_depth_exr(path: impl AsRef<Path>, depth: &DepthMap) -> Result<()> {
    use exr::prelude::*;
    let path = path.as_ref();
    let (w, h) = depth.dims();
    let channel = AnyChannel::new("Z", FlatSamples::F32(depth.data().to_vec()));
    let layer = Layer::new(
        (w, h),
        LayerAttributes::named("depth"),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(smallvec::smallvec![channel]),
    );
    let image = exr::image::Image::from_layer(layer);
    write_atomic(path, |tmp| image.write().to_file(tmp).map_err(|e| decode_err(path, e)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_is_exact_on_codes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.png");
        let codes: Vec<u8> = (0..(7 * 5 * 3)).map(|i| (i * 37 % 256) as u8).collect();
        let img = Image::from_vec(7, 5, 3, codes.clone()).unwrap();
        write_u8(&p, &img).unwrap();
        assert_eq!(read_rgb8(&p).unwrap().data(), &codes[..]);
        let lin = read_rgb_linear(&p).unwrap();
        assert_eq!(rgb8_from_linear(&lin).data(), &codes[..]);
        write_srgb(&p, &lin).unwrap();
        assert_eq!(read_rgb8(&p).unwrap().data(), &codes[..]);
    }

    #[test]
    fn depth_png_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.png");
        let d = Image::from_vec(3, 1, 1, vec![0.5f32, f32::NAN, 0.731]).unwrap();
        write_depth_png(&p, &d, 0.001).unwrap();
        let r = read_depth_png(&p, 0.001).unwrap();
        assert!((r.get(0, 0, 0) - 0.5).abs() < 1e-6);
        assert!(r.get(1, 0, 0).is_nan());
        assert!((r.get(2, 0, 0) - 0.731).abs() < 1e-6);
    }

    #[test]
    fn exr_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.exr");
        let d = Image::from_vec(4, 2, 1, vec![0.41f32, 0.5, 0.6, 0.7, f32::NAN, 0.9, 1.0, 1.1]).unwrap();
        write_depth_exr(&p, &d).unwrap();
        let r = read_depth_exr(&p).unwrap();
        assert_eq!(r.dims(), (4, 2));
        assert_eq!(r.get(1, 0, 0), 0.5);
        assert!(r.get(0, 1, 0).is_nan());
    }

    #[test]
    fn errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("broken.png");
        std::fs::write(&p, b"\x89PNG\r\n\x1a\nnot really").unwrap();
        let e = read_rgb_linear(&p).unwrap_err().to_string();
        assert!(e.contains("broken.png"), "{e}");
        let e = read_rgb_linear(dir.path().join("missing.jpg")).unwrap_err().to_string();
        assert!(e.contains("missing.jpg"), "{e}");
    }

    #[test]
    fn real_truedepth_depth_png() {
        let p =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/truedepth-depth-sample/depth_1233714.png");
        if !p.exists() {
            hifihead_assets::skip_or_fail(format_args!("shared test data {} absent", p.display()));
            return;
        }
        // 0.1 mm units.
        let d = read_depth_png(&p, 1e-4).unwrap();
        assert_eq!(d.dims(), (640, 480));
        let valid: Vec<f32> = d.data().iter().copied().filter(|z| z.is_finite()).collect();
        assert!(valid.len() > 1000);
        let mean = valid.iter().sum::<f32>() / valid.len() as f32;
        assert!(mean > 0.1 && mean < 3.0, "mean depth {mean} m");
    }
}
