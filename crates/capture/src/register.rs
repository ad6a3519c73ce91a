//! Registering depth to the colour resolution.
//!
//! Depth sensors (TrueDepth, LiDAR) deliver depth at a lower resolution than colour
//! but over the same field of view (the same optical centre after the phone's own
//! registration). We resample the depth to the colour resolution by **nearest
//! neighbour** under the pixel-centre convention of DESIGN §3: colour pixel x takes
//! the depth pixel `floor((x + ½)·Wd/Wc)`. No two depth samples are ever blended, so
//! no depth appears between a face and the wall behind it (edge-preserving); NaN
//! (invalid) stays NaN. The aspect ratios must agree within 1 %.

use std::path::Path;

use hifihead_core::DepthMap;

use crate::error::{CaptureError, Result};

/// `depth` resampled to `width`×`height` by nearest neighbour (a copy when equal).
pub fn to_color_resolution(depth: &DepthMap, width: usize, height: usize, path: &Path) -> Result<DepthMap> {
    let (dw, dh) = depth.dims();
    if (dw, dh) == (width, height) {
        return Ok(depth.clone());
    }
    if dw == 0 || dh == 0 || width == 0 || height == 0 {
        return Err(CaptureError::invalid(path, "empty depth map"));
    }
    let ar_d = dw as f64 / dh as f64;
    let ar_c = width as f64 / height as f64;
    if (ar_d / ar_c - 1.0).abs() > 0.01 {
        return Err(CaptureError::invalid(
            path,
            format!("depth is {dw}×{dh} but colour is {width}×{height}: the aspect ratios differ, cannot register"),
        ));
    }
    let xs: Vec<usize> =
        (0..width).map(|x| (((x as f64 + 0.5) * dw as f64 / width as f64) as usize).min(dw - 1)).collect();
    let mut out = Vec::with_capacity(width * height);
    let src = depth.data();
    for y in 0..height {
        let sy = (((y as f64 + 0.5) * dh as f64 / height as f64) as usize).min(dh - 1);
        let row = &src[sy * dw..(sy + 1) * dw];
        out.extend(xs.iter().map(|&sx| row[sx]));
    }
    DepthMap::from_vec(width, height, 1, out).map_err(CaptureError::from)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn nearest_keeps_edges_and_nan() {
        // 2×2 depth: a step edge 0.4 | 1.5 and one NaN.
        let d = DepthMap::from_vec(2, 2, 1, vec![0.4, 1.5, f32::NAN, 1.5]).unwrap();
        let r = to_color_resolution(&d, 8, 8, Path::new("d")).unwrap();
        let vals: std::collections::BTreeSet<u32> =
            r.data().iter().filter(|v| v.is_finite()).map(|v| v.to_bits()).collect();
        assert_eq!(vals.len(), 2, "no blended values");
        assert_eq!(r.get(3, 0, 0), 0.4);
        assert_eq!(r.get(4, 0, 0), 1.5);
        assert!(r.get(0, 7, 0).is_nan());
        assert!(to_color_resolution(&d, 8, 4, Path::new("d")).is_err());
    }
}
