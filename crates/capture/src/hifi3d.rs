//! The hifi3dface test-data layout (tencent-ailab/hifi3dface, `step0_prepare_frontend_data.py`):
//! a folder with `img_names.txt`, one line per frame `colour_file,depth_file[,…]`,
//! files relative to the folder. No intrinsics are stored: pass them
//! (`OpenOptions::intrinsics`, the CLI's `--intrinsics fx,fy,cx,cy`); without them the
//! constants hard-coded in that script (`fx 592.7247, fy 593.7484, cx 239.7348,
//! cy 319.4659`, for 480×640 portrait frames) are used, with a note.
//!
//! Depth PNGs: hifi3dface's own capture app stores depth in an 8-bit colour PNG,
//! `depth_mm = (R·255 + G) / 10` (its `preProcess.load_one_PNG_depth`, which reads
//! OpenCV BGR channels 2 and 1), i.e. 0.1 mm in two base-255 digits; 0 is invalid. A
//! single-channel 16-bit PNG is read as codes × `depth_unit_m` (default 1 mm).

use std::path::Path;

use hifihead_core::{Camera, DepthMap};

use crate::error::{CaptureError, Result};
use crate::{
    check_frames, check_side, image_dims, safe_relative, Capture, CaptureFormat, ColorSrc, DepthSrc, FrameRef,
    OpenOptions,
};

/// hifi3dface's hard-coded intrinsics (480×640 portrait).
pub const HIFI3D_DEFAULT_K: [f64; 4] = [592.7247, 593.7484, 239.7348, 319.4659];

/// Reads a hifi3dface layout folder.
pub fn read_hifi3d(dir: &Path, options: &OpenOptions) -> Result<Capture> {
    let list = dir.join("img_names.txt");
    let meta = std::fs::metadata(&list).map_err(|e| CaptureError::io(&list, e))?;
    if meta.len() > 16 << 20 {
        return Err(CaptureError::limit(&list, "img_names.txt is larger than 16 MiB"));
    }
    let text = std::fs::read_to_string(&list).map_err(|e| CaptureError::io(&list, e))?;
    let mut pairs = vec![];
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line.split(',').map(str::trim);
        let (Some(c), Some(d)) = (parts.next(), parts.next()) else {
            return Err(CaptureError::invalid(
                &list,
                format!("line {}: expected `colour,depth`, got {line:?}", ln + 1),
            ));
        };
        pairs.push((dir.join(safe_relative(&list, c)?), dir.join(safe_relative(&list, d)?)));
        if pairs.len() > crate::MAX_FRAMES {
            break;
        }
    }
    check_frames(&list, pairs.len())?;
    let (c0, d0) = &pairs[0];
    let (w, h) = image_dims(c0)?;
    let mut notes = vec![];
    let cam = match options.intrinsics {
        Some([fx, fy, cx, cy]) => Camera::new(fx, fy, cx, cy, w, h),
        None => {
            if (w, h) != (480, 640) {
                return Err(CaptureError::invalid(
                    &list,
                    format!("frames are {w}×{h}; hifi3dface's default intrinsics are for 480×640: pass --intrinsics fx,fy,cx,cy"),
                ));
            }
            notes.push(
                "no --intrinsics given: using hifi3dface's default K (fx 592.72, fy 593.75, cx 239.73, cy 319.47)"
                    .into(),
            );
            let [fx, fy, cx, cy] = HIFI3D_DEFAULT_K;
            Camera::new(fx, fy, cx, cy, w, h)
        }
    };
    // The first depth file decides the encoding for all.
    let colour_coded = depth_png_channels(d0)? >= 3;
    let unit = options.depth_unit_m.unwrap_or(1e-3);
    notes.push(if colour_coded {
        "depth PNGs are hifi3dface colour-coded: depth_mm = (R*255 + G) / 10".into()
    } else {
        format!("depth PNGs are single-channel, {unit} m per code")
    });
    let frames = pairs
        .into_iter()
        .enumerate()
        .map(|(i, (c, d))| FrameRef {
            index: i,
            t_s: i as f64 / 30.0,
            color: ColorSrc::File(c),
            depth: if colour_coded { DepthSrc::HifiRgb(d) } else { DepthSrc::Png { path: d, unit_m: unit } },
        })
        .collect();
    Ok(Capture {
        format: CaptureFormat::Hifi3dface,
        source: dir.to_path_buf(),
        intrinsics: cam,
        depth_unit_m: if colour_coded { 1e-4 } else { unit },
        frames,
        notes,
        archive: None,
    })
}

fn depth_png_channels(path: &Path) -> Result<usize> {
    let reader = image::ImageReader::open(path)
        .map_err(|e| CaptureError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| CaptureError::io(path, e))?;
    let dec = reader.into_decoder().map_err(|e| CaptureError::decode(path, e))?;
    use image::ImageDecoder;
    Ok(dec.color_type().channel_count() as usize)
}

/// Reads a hifi3dface colour-coded depth PNG to metres (0 → NaN).
pub fn read_hifi_depth_png(path: &Path) -> Result<DepthMap> {
    let (w, h) = image_dims(path)?;
    check_side(path, w, h)?;
    let img = image::ImageReader::open(path)
        .map_err(|e| CaptureError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| CaptureError::io(path, e))?
        .decode()
        .map_err(|e| CaptureError::decode(path, e))?;
    if img.color().channel_count() < 3 {
        return Err(CaptureError::invalid(path, "expected a colour-coded (RGB) depth PNG"));
    }
    let rgb = img.to_rgb8();
    let data = rgb
        .pixels()
        .map(|p| {
            let mm = (p.0[0] as f64 * 255.0 + p.0[1] as f64) / 10.0;
            if mm > 0.0 {
                (mm * 1e-3) as f32
            } else {
                f32::NAN
            }
        })
        .collect();
    DepthMap::from_vec(w, h, 1, data).map_err(CaptureError::from)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use hifihead_core::Image;

    #[test]
    fn colour_coded_depth_and_list() {
        let dir = tempfile::tempdir().unwrap();
        // 480×640 would be slow to write in a test: use --intrinsics with a small frame.
        let (w, h) = (8, 6);
        let c = Image::new(w, h, 3, 128u8);
        hifihead_core::io::write_u8(dir.path().join("0.jpg"), &c).unwrap();
        // depth 523.4 mm = 5234 tenths = 20*255 + 134.
        let mut d = Image::new(w, h, 3, 0u8);
        for y in 0..h {
            for x in 1..w {
                d.set(x, y, 0, 20);
                d.set(x, y, 1, 134);
            }
        }
        hifihead_core::io::write_u8(dir.path().join("0_depth.png"), &d).unwrap();
        std::fs::write(dir.path().join("img_names.txt"), "0.jpg,0_depth.png\n\n").unwrap();
        let opts = OpenOptions { intrinsics: Some([10.0, 10.0, 3.5, 2.5]), ..Default::default() };
        let cap = crate::open_capture(dir.path(), &opts).unwrap();
        assert_eq!(cap.format, CaptureFormat::Hifi3dface);
        let f = cap.load_frame(0).unwrap();
        assert!((f.depth.get(3, 3, 0) - 0.5234).abs() < 1e-6);
        assert!(f.depth.get(0, 3, 0).is_nan());
        // Without intrinsics a non-480×640 frame is refused with the reason.
        let e = crate::open_capture(dir.path(), &OpenOptions::default()).unwrap_err().to_string();
        assert!(e.contains("img_names.txt") && e.contains("--intrinsics"), "{e}");
        std::fs::write(dir.path().join("img_names.txt"), "../0.jpg,0_depth.png\n").unwrap();
        assert!(crate::open_capture(dir.path(), &opts).is_err());
    }
}
