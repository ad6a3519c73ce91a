//! The contact sheet of `synth --preview`: for 12 evenly spaced frames, the colour
//! thumbnail, a flag strip above it (blue: blink, green: mouth open, red: motion
//! blur; grey otherwise) and the depth (at its own resolution) colour-mapped below it (0.3 m blue → 0.7 m red,
//! farther dark grey, holes black); the ground-truth landmarks are yellow dots.

use std::path::Path;

use hifihead_core::{DepthMap, Image};

use hifihead_capture::gt::FrameTruth;

use crate::{Result, SynthError};

/// The frames a contact sheet shows for a capture of `n` frames.
pub fn sheet_frames(n: usize) -> Vec<usize> {
    let k = n.min(12);
    if k <= 1 {
        return (0..k).collect();
    }
    (0..k).map(|j| j * (n - 1) / (k - 1)).collect()
}

fn depth_colour(z: f32) -> [u8; 3] {
    if !z.is_finite() {
        return [0, 0, 0];
    }
    if z > 0.9 {
        return [60, 60, 60];
    }
    let t = ((z - 0.3) / 0.4).clamp(0.0, 1.0) as f64;
    let c = [
        (1.5 - (4.0 * t - 3.0).abs()).clamp(0.0, 1.0),
        (1.5 - (4.0 * t - 2.0).abs()).clamp(0.0, 1.0),
        (1.5 - (4.0 * t - 1.0).abs()).clamp(0.0, 1.0),
    ];
    c.map(|v| (v * 255.0) as u8)
}

/// Writes the sheet to `path`.
pub fn contact_sheet(path: &Path, thumbs: &[(usize, (Image<u8>, DepthMap))], truths: &[FrameTruth]) -> Result<()> {
    let Some((_, (c0, _))) = thumbs.first() else { return Ok(()) };
    let (w, h) = c0.dims();
    let s = (w / 213).max(1);
    let (tw, th) = (w / s, h / s);
    let cols = 4usize;
    let rows = thumbs.len().div_ceil(cols);
    let strip = 8;
    let cell_h = strip + 2 * th + 6;
    let (sw, sh) = (cols * (tw + 4) + 4, rows * cell_h + 4);
    let mut sheet = Image::new(sw, sh, 3, 255u8);
    for (k, (frame, (col, dep))) in thumbs.iter().enumerate() {
        let (ox, oy) = (4 + (k % cols) * (tw + 4), 4 + (k / cols) * cell_h);
        let t = truths.iter().find(|t| t.frame == *frame);
        let flags = [
            (t.is_some_and(|t| t.blink >= 0.5), [40u8, 80, 230]),
            (t.is_some_and(|t| t.mouth_open >= 0.2), [40, 180, 60]),
            (t.is_some_and(|t| t.blur > 0.0), [220, 40, 40]),
        ];
        for x in 0..tw {
            let seg = (x * 3 / tw).min(2);
            let c = if flags[seg].0 { flags[seg].1 } else { [200, 200, 200] };
            for y in 0..strip - 2 {
                sheet.pixel_mut(ox + x, oy + y).copy_from_slice(&c);
            }
        }
        for y in 0..th {
            for x in 0..tw {
                let (sx, sy) = ((x * s).min(w - 1), (y * s).min(h - 1));
                sheet.pixel_mut(ox + x, oy + strip + y).copy_from_slice(col.pixel(sx, sy));
                // Depth may be at the sensor's own (lower) resolution.
                let (dw, dh) = dep.dims();
                let dc = depth_colour(dep.get((sx * dw / w).min(dw - 1), (sy * dh / h).min(dh - 1), 0));
                sheet.pixel_mut(ox + x, oy + strip + th + 2 + y).copy_from_slice(&dc);
            }
        }
        // Ground-truth landmarks as yellow dots on the colour thumbnail.
        if let Some(lms) = t.and_then(|t| t.landmarks.as_ref()) {
            for l in lms {
                let (x, y) = (l[0] / s as f64, l[1] / s as f64);
                if x >= 0.0 && y >= 0.0 && (x as usize) < tw && (y as usize) < th {
                    sheet.pixel_mut(ox + x as usize, oy + strip + y as usize).copy_from_slice(&[255, 230, 0]);
                }
            }
        }
    }
    hifihead_core::io::write_u8(path, &sheet).map_err(|source| SynthError::Write { path: path.to_path_buf(), source })
}
