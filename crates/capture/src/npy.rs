//! A small reader for NumPy `.npy` files: float32/float64 (and uint16), little-endian,
//! C order, format versions 1–3. Enough for depth maps and 3×3 intrinsics.

use std::path::Path;

use crate::error::{CaptureError, Result};

/// Largest accepted element count (an 8192² image with 4 channels).
pub const MAX_NPY_ELEMENTS: usize = 8192 * 8192 * 4;

/// An n-dimensional array, values widened to f64, in C (row-major) order.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

/// Reads and parses a `.npy` file.
pub fn read_npy(path: &Path) -> Result<NpyArray> {
    let meta = std::fs::metadata(path).map_err(|e| CaptureError::io(path, e))?;
    if meta.len() > (MAX_NPY_ELEMENTS as u64) * 8 + 65_536 {
        return Err(CaptureError::limit(path, format!("{} bytes is too large for a .npy array", meta.len())));
    }
    let bytes = std::fs::read(path).map_err(|e| CaptureError::io(path, e))?;
    parse_npy(&bytes, path)
}

/// Parses `.npy` bytes; `path` only names the source in errors.
pub fn parse_npy(bytes: &[u8], path: &Path) -> Result<NpyArray> {
    let bad = |r: &str| CaptureError::decode(path, format!(".npy: {r}"));
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("missing the \\x93NUMPY magic"));
    }
    let major = bytes[6];
    let (header_len, start): (usize, usize) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(bad("truncated header"));
            }
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(bad(&format!("unknown format version {v}"))),
    };
    let end = start.checked_add(header_len).ok_or_else(|| bad("header length overflows"))?;
    if end > bytes.len() || header_len > 65_536 {
        return Err(bad("truncated header"));
    }
    let header = std::str::from_utf8(&bytes[start..end]).map_err(|_| bad("header is not text"))?;
    let descr = dict_value(header, "descr").ok_or_else(|| bad("header has no 'descr'"))?;
    let descr = descr.trim().trim_matches(|c| c == '\'' || c == '"');
    let fortran = dict_value(header, "fortran_order").ok_or_else(|| bad("header has no 'fortran_order'"))?;
    if fortran.trim().starts_with("True") {
        return Err(CaptureError::unsupported(path, ".npy in Fortran order"));
    }
    let shape_txt = dict_value(header, "shape").ok_or_else(|| bad("header has no 'shape'"))?;
    let shape = parse_shape(shape_txt).ok_or_else(|| bad(&format!("cannot read shape {shape_txt}")))?;
    let mut count: usize = 1;
    for &d in &shape {
        count = count.checked_mul(d).ok_or_else(|| bad("shape overflows"))?;
    }
    if count > MAX_NPY_ELEMENTS {
        return Err(CaptureError::limit(path, format!(".npy with {count} elements")));
    }
    let body = &bytes[end..];
    let item = match descr {
        "<f4" | "=f4" => 4,
        "<f8" | "=f8" => 8,
        "<u2" | "=u2" => 2,
        d => return Err(CaptureError::unsupported(path, format!(".npy dtype {d} (need <f4, <f8 or <u2)"))),
    };
    let need = count * item;
    if body.len() < need {
        return Err(bad(&format!("data has {} bytes, shape needs {need}", body.len())));
    }
    let body = &body[..need];
    let data: Vec<f64> = match item {
        4 => body.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64).collect(),
        8 => {
            body.chunks_exact(8).map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])).collect()
        }
        _ => body.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]]) as f64).collect(),
    };
    Ok(NpyArray { shape, data })
}

/// Writes a float32 or float64 C-order `.npy` (version 1), for tests and tools.
pub fn write_npy(path: &Path, shape: &[usize], data: &[f64], f32_dtype: bool) -> Result<()> {
    let descr = if f32_dtype { "<f4" } else { "<f8" };
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_txt = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_txt}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for &v in data {
        if f32_dtype {
            out.extend_from_slice(&(v as f32).to_le_bytes());
        } else {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(path, out).map_err(|e| CaptureError::io(path, e))
}

/// The text after `'key':` up to the next top-level comma (a tuple counts as one value).
fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let pat1 = format!("'{key}'");
    let pat2 = format!("\"{key}\"");
    let at = header.find(&pat1).map(|i| i + pat1.len()).or_else(|| header.find(&pat2).map(|i| i + pat2.len()))?;
    let rest = header[at..].trim_start();
    let rest = rest.strip_prefix(':')?.trim_start();
    let mut depth = 0i32;
    for (i, ch) in rest.char_indices() {
        match ch {
            '(' => depth += 1,
            ')' => {
                depth -= 1;
                if depth == 0 {
                    return Some(&rest[..=i]);
                }
            }
            ',' | '}' if depth == 0 => return Some(&rest[..i]),
            _ => {}
        }
    }
    None
}

fn parse_shape(s: &str) -> Option<Vec<usize>> {
    let inner = s.trim().strip_prefix('(')?.strip_suffix(')')?;
    inner.split(',').map(str::trim).filter(|t| !t.is_empty()).map(|t| t.trim_end_matches('L').parse().ok()).collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn round_trip_f32_f64() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        let data: Vec<f64> = (0..6).map(|i| i as f64 * 0.5).collect();
        write_npy(&p, &[2, 3], &data, true).unwrap();
        let a = read_npy(&p).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.data, data);
        write_npy(&p, &[3, 3], &[1.0, 0.0, 2.0, 0.0, 1.0, 3.0, 0.0, 0.0, 1.0], false).unwrap();
        assert_eq!(read_npy(&p).unwrap().data[5], 3.0);
    }

    #[test]
    fn rejects_bad_headers() {
        let p = Path::new("x.npy");
        assert!(parse_npy(b"hello", p).is_err());
        assert!(parse_npy(b"\x93NUMPY\x01\x00\xff\xff{", p).is_err());
        let mut h = b"\x93NUMPY\x01\x00".to_vec();
        let txt = b"{'descr': '<f4', 'fortran_order': False, 'shape': (100000, 100000), }";
        h.extend_from_slice(&(txt.len() as u16).to_le_bytes());
        h.extend_from_slice(txt);
        let e = parse_npy(&h, p).unwrap_err().to_string();
        assert!(e.contains("x.npy"), "{e}");
    }
}
