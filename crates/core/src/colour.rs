//! sRGB ↔ linear conversion (IEC 61966-2-1 piecewise curve).
//!
//! Images are decoded from sRGB to linear f32 in [0, 1] on read and encoded back on
//! write; shading, losses and blending run in linear (DESIGN §3).
//!
//! Also the one skin-versus-hair colour test ([`unlike_skin`]) that the fit (which
//! photo pixels are skin data) and the rig (which scalp pixels are hair) share.

/// Linear value from an sRGB-encoded value in [0, 1].
#[inline]
pub fn linear_from_srgb(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// sRGB-encoded value from a linear value; the input is clamped to [0, 1].
#[inline]
pub fn srgb_from_linear(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.0031308 {
        v * 12.92
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Look-up table: linear value of each 8-bit sRGB code.
pub fn linear_from_srgb8_table() -> [f32; 256] {
    let mut t = [0.0; 256];
    for (i, v) in t.iter_mut().enumerate() {
        *v = linear_from_srgb(i as f32 / 255.0);
    }
    t
}

/// 8-bit sRGB code of a linear value (rounded): `round(255 · srgb_from_linear(v))`,
/// NaN → 0. A binary search over the 255 linear values where the code steps up, found
/// once from the curve itself, so the result is the same as evaluating the curve (no
/// `powf` per value: a 2048² map is encoded several times per build).
#[inline]
pub fn srgb8_from_linear(v: f32) -> u8 {
    if v.is_nan() || v <= 0.0 {
        return 0;
    }
    if v >= 1.0 {
        return 255;
    }
    srgb8_steps().partition_point(|&t| t <= v) as u8
}

/// The curve's rounded code, evaluated directly.
fn srgb8_by_curve(v: f32) -> u8 {
    (srgb_from_linear(v) * 255.0 + 0.5) as u8
}

/// `steps[k − 1]`: the smallest non-negative f32 whose code is ≥ k (k = 1..=255),
/// by bisection on the bit patterns (non-negative floats order as their bits).
fn srgb8_steps() -> &'static [f32; 255] {
    static STEPS: std::sync::OnceLock<[f32; 255]> = std::sync::OnceLock::new();
    STEPS.get_or_init(|| {
        let mut steps = [0.0f32; 255];
        for (i, s) in steps.iter_mut().enumerate() {
            let k = i as u8 + 1;
            let (mut lo, mut hi) = (0u32, 1.0f32.to_bits());
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if srgb8_by_curve(f32::from_bits(mid)) >= k {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            *s = f32::from_bits(lo);
        }
        steps
    })
}

/// Rec. 709 luma of a linear RGB colour.
#[inline]
pub fn luma(c: [f32; 3]) -> f32 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

/// Distance between the chromaticities (r, g of r + g + b) of two linear colours:
/// independent of brightness, so of shading.
pub fn chroma_distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    let ch = |c: [f32; 3]| {
        let s = (c[0] + c[1] + c[2]).max(1e-4);
        [c[0] / s, c[1] / s]
    };
    let (ca, cb) = (ch(a), ch(b));
    ((ca[0] - cb[0]).powi(2) + (ca[1] - cb[1]).powi(2)).sqrt()
}

/// A person's skin colour, from samples of their cheeks: the one skin-versus-hair
/// colour test of the fit and the rig.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkinColour {
    /// Per-channel median of the samples (linear RGB).
    pub median: [f32; 3],
    /// Chromaticity distance beyond which a colour is another hue: 1.5 × the 90th
    /// percentile of the samples' own distances to the median, at least 0.06 (sensor
    /// noise and JPEG spread the chromaticity of dark, saturated skin more).
    pub chroma_tolerance: f32,
}

impl SkinColour {
    /// `None` without samples.
    pub fn from_samples(samples: &[[f32; 3]]) -> Option<Self> {
        let median = median_rgb(samples)?;
        let mut d: Vec<f32> = samples.iter().map(|&c| chroma_distance(c, median)).collect();
        d.sort_by(f32::total_cmp);
        let q90 = d[(9 * d.len() / 10).min(d.len() - 1)];
        Some(SkinColour { median, chroma_tolerance: (1.5 * q90).max(0.06) })
    }

    /// Whether the linear colour `c` looks unlike this skin: another hue (beyond the
    /// tolerance), or darker than 0.45 × the median's luma (hair, brows, shadowed
    /// background). Lit skin elsewhere on the head stays within both bounds; hair of a
    /// skin-like hue is caught by the luma bound unless it is as light as the skin.
    pub fn unlike(&self, c: [f32; 3]) -> bool {
        chroma_distance(c, self.median) > self.chroma_tolerance || luma(c) < 0.45 * luma(self.median)
    }
}

/// Per-channel median of colours (`None` when empty); reorders nothing it returns.
pub fn median_rgb(v: &[[f32; 3]]) -> Option<[f32; 3]> {
    if v.is_empty() {
        return None;
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut ch: Vec<f32> = v.iter().map(|c| c[k]).collect();
        ch.sort_by(f32::total_cmp);
        *o = ch[ch.len() / 2];
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb8_search_equals_the_curve() {
        // Every 97th bit pattern from 0 to just past 1, the step values and their
        // neighbours, and the special values.
        let mut vals: Vec<f32> = (0..=1.01f32.to_bits()).step_by(97).map(f32::from_bits).collect();
        for &s in srgb8_steps() {
            vals.extend([s, f32::from_bits(s.to_bits() - 1), f32::from_bits(s.to_bits() + 1)]);
        }
        vals.extend([-1.0, -0.0, 2.0, f32::INFINITY, f32::NEG_INFINITY, f32::NAN]);
        for v in vals {
            assert_eq!(srgb8_from_linear(v), srgb8_by_curve(v), "value {v:e}");
        }
        assert_eq!(srgb8_from_linear(0.5), 188);
    }

    #[test]
    fn known_values() {
        assert_eq!(linear_from_srgb(0.0), 0.0);
        assert!((linear_from_srgb(1.0) - 1.0).abs() < 1e-6);
        // sRGB 0.5 is 0.21404 linear (standard table value).
        assert!((linear_from_srgb(0.5) - 0.214_041).abs() < 1e-5);
        // The two pieces meet at the threshold.
        assert!((linear_from_srgb(0.04045) - 0.04045 / 12.92).abs() < 1e-7);
        assert_eq!(srgb8_from_linear(2.0), 255);
        assert_eq!(srgb8_from_linear(-1.0), 0);
    }

    #[test]
    fn round_trip_every_code() {
        let t = linear_from_srgb8_table();
        for (code, &lin) in t.iter().enumerate() {
            assert_eq!(srgb8_from_linear(lin) as usize, code);
        }
    }
}
