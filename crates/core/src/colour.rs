//! sRGB ↔ linear conversion (IEC 61966-2-1 piecewise curve).
//!
//! Images are decoded from sRGB to linear f32 in [0, 1] on read and encoded back on
//! write; shading, losses and blending run in linear (DESIGN §3).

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

/// 8-bit sRGB code of a linear value (rounded).
#[inline]
pub fn srgb8_from_linear(v: f32) -> u8 {
    (srgb_from_linear(v) * 255.0 + 0.5) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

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
