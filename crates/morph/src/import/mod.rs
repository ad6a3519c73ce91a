//! Importers for scan-based morphable models that users may have: the paper's
//! HiFi3D MAT files ([`hifi3d`]) and the Basel Face Model 2009 ([`bfm`]).
//!
//! Both produce a [`MorphableModel`](crate::MorphableModel) in our conventions:
//! metres, the head frame of DESIGN §3 (+Y up, +Z out of the face, +X the
//! subject's left), 0-based indices, counter-clockwise triangles seen from
//! outside (the winding is checked and flipped when needed), unit-norm basis
//! columns with σ, v = 0 at the top of the texture.

pub mod bfm;
pub mod hifi3d;
pub mod hifi3d_rpb;

use std::path::Path;

use crate::error::{MorphError, Result};
use crate::mat5::{MatArray, MatFile};

/// Length unit of an imported file's positions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Units {
    /// Guess from the size of the mean shape (its x extent must come out between
    /// 8 cm and 60 cm for exactly one of m, cm, mm).
    Auto,
    Metres,
    Centimetres,
    Millimetres,
}

impl Units {
    /// Metres per file unit.
    pub fn to_metres(self) -> Option<f64> {
        match self {
            Units::Auto => None,
            Units::Metres => Some(1.0),
            Units::Centimetres => Some(0.01),
            Units::Millimetres => Some(0.001),
        }
    }

    /// Parses `m`, `cm`, `mm` or `auto`.
    pub fn parse(s: &str) -> Option<Units> {
        Some(match s {
            "auto" => Units::Auto,
            "m" => Units::Metres,
            "cm" => Units::Centimetres,
            "mm" => Units::Millimetres,
            _ => return None,
        })
    }

    /// Resolves `Auto` from the x extent of interleaved xyz positions.
    pub(crate) fn resolve(self, xyz: &[f64], path: &Path) -> Result<(Units, f64)> {
        if let Some(s) = self.to_metres() {
            return Ok((self, s));
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in xyz.chunks_exact(3) {
            lo = lo.min(p[0]);
            hi = hi.max(p[0]);
        }
        let w = hi - lo;
        let fits: Vec<Units> = [Units::Metres, Units::Centimetres, Units::Millimetres]
            .into_iter()
            .filter(|u| u.to_metres().is_some_and(|s| (0.08..=0.6).contains(&(w * s))))
            .collect();
        match fits.as_slice() {
            [u] => Ok((*u, u.to_metres().unwrap_or(1.0))),
            _ => Err(MorphError::import(
                path,
                format!("cannot tell the length unit from the mean shape's width {w:.4}; pass the units explicitly"),
            )),
        }
    }
}

pub(crate) fn read_mat(path: &Path) -> Result<MatFile> {
    Ok(MatFile::read(path)?)
}

pub(crate) fn var<'a>(mat: &'a MatFile, key: &str, path: &Path) -> Result<&'a MatArray> {
    mat.get(key).ok_or_else(|| {
        let have: Vec<&str> = mat.arrays.iter().map(|a| a.name.as_str()).collect();
        MorphError::import(path, format!("no variable '{key}' (the file has: {})", have.join(", ")))
    })
}

pub(crate) fn real_f64(a: &MatArray, path: &Path) -> Result<Vec<f64>> {
    let v = a.real().ok_or_else(|| MorphError::import(path, format!("'{}' is not a numeric array", a.name)))?;
    if a.is_complex() {
        return Err(MorphError::import(path, format!("'{}' is complex", a.name)));
    }
    let v = v.to_f64();
    if v.iter().any(|x| !x.is_finite()) {
        return Err(MorphError::import(path, format!("'{}' has non-finite values", a.name)));
    }
    Ok(v)
}

/// A `rows × cols` matrix in row-major order from a MAT array that is either
/// `rows × cols` or `cols × rows` (MAT data are column-major). `rows` may be `None`
/// (take whichever dimension is not `cols`).
pub(crate) fn matrix_rows(a: &MatArray, cols: usize, path: &Path) -> Result<(usize, Vec<f64>)> {
    let d = real_f64(a, path)?;
    if a.dims.len() != 2 {
        return Err(MorphError::import(path, format!("'{}' has {} dimensions, expected 2", a.name, a.dims.len())));
    }
    let (r, c) = (a.dims[0], a.dims[1]);
    if c == cols {
        // Column-major r × cols → row-major.
        let mut out = vec![0.0; r * cols];
        for j in 0..cols {
            for i in 0..r {
                out[i * cols + j] = d[j * r + i];
            }
        }
        Ok((r, out))
    } else if r == cols {
        // Column-major cols × c: column j is row j of the result, already contiguous.
        Ok((c, d))
    } else {
        Err(MorphError::import(path, format!("'{}' is {r} × {c}, expected N × {cols}", a.name)))
    }
}

/// Index base of an imported index array.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IndexBase {
    Zero,
    One,
}

/// Converts float indices to 0-based `u32` triples, detecting the base: 1-based
/// when an index equals `count` (or the smallest is 1 and `prefer_one`), else 0-based.
pub(crate) fn triangles(
    rows: &[f64],
    count: usize,
    prefer_one: bool,
    what: &str,
    path: &Path,
) -> Result<(IndexBase, Vec<[u32; 3]>)> {
    if rows.iter().any(|&x| x < 0.0 || x.fract() != 0.0 || x > u32::MAX as f64) {
        return Err(MorphError::import(path, format!("{what}: indices must be non-negative integers")));
    }
    let min = rows.iter().copied().fold(f64::INFINITY, f64::min);
    let max = rows.iter().copied().fold(0.0, f64::max);
    let base = if max as usize == count || (prefer_one && min >= 1.0) { IndexBase::One } else { IndexBase::Zero };
    let off = if base == IndexBase::One { 1 } else { 0 };
    let mut out = Vec::with_capacity(rows.len() / 3);
    for t in rows.chunks_exact(3) {
        let mut tri = [0u32; 3];
        for k in 0..3 {
            let i = t[k] as usize;
            if i < off || i - off >= count {
                return Err(MorphError::import(path, format!("{what}: index {i} out of range for {count} entries")));
            }
            tri[k] = (i - off) as u32;
        }
        out.push(tri);
    }
    Ok((base, out))
}

/// Whether the triangles face inwards (negative signed volume about the centroid);
/// the importers then flip them so that they are counter-clockwise from outside.
pub(crate) fn faces_inward(positions: &[[f32; 3]], tris: &[[u32; 3]]) -> bool {
    let n = positions.len().max(1) as f64;
    let mut c = [0.0f64; 3];
    for p in positions {
        for k in 0..3 {
            c[k] += p[k] as f64 / n;
        }
    }
    let mut vol = 0.0f64;
    for t in tris {
        let q = |i: u32| {
            let p = positions[i as usize];
            [p[0] as f64 - c[0], p[1] as f64 - c[1], p[2] as f64 - c[2]]
        };
        let (a, b, d) = (q(t[0]), q(t[1]), q(t[2]));
        vol += a[0] * (b[1] * d[2] - b[2] * d[1]) - a[1] * (b[0] * d[2] - b[2] * d[0])
            + a[2] * (b[0] * d[1] - b[1] * d[0]);
    }
    vol < 0.0
}

/// A texture basis of `p` texels from `mat`: `basis` (`K × 3P` or `3P × K`) as `3P` rows
/// of `K` values, and `sigma` (`K` values); sizes that do not agree are errors naming
/// `path`. Returns `(K, rows, sigma)`.
pub(crate) fn texture_basis(mat: &MatFile, p: usize, path: &Path) -> Result<(usize, Vec<f64>, Vec<f64>)> {
    let b = var(mat, "basis", path)?;
    let k = if b.dims.len() == 2 && b.dims[1] == 3 * p { b.dims[0] } else { b.dims.get(1).copied().unwrap_or(0) };
    let (rows, data) = matrix_rows(b, k, path)?;
    if rows != 3 * p {
        return Err(MorphError::import(path, format!("basis has {rows} rows per component, mu has {}", 3 * p)));
    }
    let sigma = real_f64(var(mat, "sigma", path)?, path)?;
    if sigma.len() != k {
        return Err(MorphError::import(path, format!("sigma has {} values for {k} components", sigma.len())));
    }
    Ok((k, data, sigma))
}

pub(crate) fn file_name(p: &Path) -> String {
    p.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default()
}

/// A shape basis from a row-major `rows × K` matrix (metres per unit after
/// `scale`) whose columns carry their σ in their norm (`sigma = None`) or are
/// scaled by the given σ: columns are normalised and σ_k = norm_k · sigma_k.
pub(crate) fn basis_from_rows(
    rows: usize,
    k: usize,
    data: &[f64],
    sigma: Option<&[f64]>,
    scale: f64,
) -> crate::ShapeBasis {
    let mut norm = vec![0.0f64; k];
    for r in 0..rows {
        for c in 0..k {
            norm[c] += data[r * k + c] * data[r * k + c];
        }
    }
    let norm: Vec<f64> = norm.into_iter().map(f64::sqrt).collect();
    let basis: Vec<f32> = (0..rows * k)
        .map(|i| {
            let c = i % k;
            if norm[c] > 0.0 {
                (data[i] / norm[c]) as f32
            } else {
                0.0
            }
        })
        .collect();
    let sigma = (0..k).map(|c| (norm[c] * sigma.map_or(1.0, |s| s[c]) * scale) as f32).collect();
    crate::ShapeBasis { basis: basis.into(), sigma }
}
