//! Importer for the paper's regional pyramid bases, `AI-NExT-AlbedoNormal-RPB`
//! (tencent-ailab/hifi3dface): a folder with three MAT files per region `R`:
//! `R_uv512.mat` (albedo, 512²), `R_uv.mat` (albedo, 2048²) and `R_normal.mat`
//! (normal, 2048²).
//!
//! Each file holds, as their loader reads them:
//! * `mu` — 1 × 3P, RGB per texel (albedo 0–255 sRGB; normals 0–255 codes of
//!   `(n + 1)/2`);
//! * `basis` — 3P × K (or K × 3P), unit columns; `sigma` — K: the basis times σ is
//!   the scaled basis, so coefficients are in units of σ;
//! * `indices` — P × 2 0-based (row y, column x) texel positions;
//! * `weight` (optional) — P × 1 (or P × 3, the first column is used) blend weights of
//!   the region's texels (their map is the sum of the weighted regions).
//!
//! The three files of a region share the coefficients (same K). Values are brought
//! into ours ([`crate::rpb`]): albedo sRGB in [0, 1] (÷ 255 when `mu` exceeds 1.5),
//! normals as vectors in [−1, 1] (`2·v/255 − 1` from 0–255 codes, `2v − 1` from
//! [0, 1] codes, as stored when `mu` already has negative values); σ of a region is
//! its 512² file's, and the other files' columns are rescaled to it. The files say
//! nothing of their normal maps' frame; they are taken as tangent-space.
//!
//! The bases live in HiFi3D's UV layout: they fit a model imported with
//! `model import-hifi3d` (its topology and UVs), not the default model.

use std::path::{Path, PathBuf};

use super::{file_name, matrix_rows, read_mat, real_f64, var};
use crate::error::{MorphError, Result};
use crate::mat5::MatFile;
use crate::model::ColourEncoding;
use crate::rpb::{BasisPart, Part, RegionBasis, RegionalBases};
use hifihead_core::dot::bf16_from_f32;

/// File-name endings of one region's files ([`Part::ALL`] order) and their map sides.
pub const RPB_FILES: [(&str, u32); 3] = [("_uv512.mat", 512), ("_uv.mat", 2048), ("_normal.mat", 2048)];

/// One file's contents, texels sorted.
struct Read {
    size: u32,
    texels: Vec<u32>,
    weight: Option<Vec<f32>>,
    mean: Vec<f32>,
    /// Row-major `3P × K`, scaled columns (basis · σ) in our units.
    scaled: Vec<f64>,
    k: usize,
    note: serde_json::Value,
}

fn read_part(path: &Path, part: Part, size: u32) -> Result<Read> {
    let mat: MatFile = read_mat(path)?;
    let mu = real_f64(var(&mat, "mu", path)?, path)?;
    if mu.is_empty() || mu.len() % 3 != 0 {
        return Err(MorphError::import(path, format!("mu has {} values, not a multiple of 3", mu.len())));
    }
    let p = mu.len() / 3;
    let (idx_rows, idx) = matrix_rows(var(&mat, "indices", path)?, 2, path)?;
    if idx_rows != p {
        return Err(MorphError::import(path, format!("indices lists {idx_rows} texels, mu has {p}")));
    }
    if idx.iter().any(|&x| x < 0.0 || x.fract() != 0.0 || x >= size as f64) {
        return Err(MorphError::import(path, format!("indices must be integers in 0..{size} (a {size}² map)")));
    }
    let (k, data, sigma) = super::texture_basis(&mat, p, path)?;
    let rows = 3 * p;
    let weight = match mat.get("weight") {
        None => None,
        Some(w) => {
            let v = real_f64(w, path)?;
            let per = if v.len() == p {
                v
            } else if v.len() == 3 * p {
                let (_, rows) = matrix_rows(w, 3, path)?;
                rows.chunks_exact(3).map(|c| c[0]).collect()
            } else {
                return Err(MorphError::import(path, format!("weight has {} values for {p} texels", v.len())));
            };
            if per.iter().any(|&x| x < 0.0) {
                return Err(MorphError::import(path, "weight has negative values"));
            }
            Some(per)
        }
    };
    // Units: 0–255 codes when mu exceeds 1.5; normals from codes to vectors.
    let maxmu = mu.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let minmu = mu.iter().copied().fold(f64::INFINITY, f64::min);
    let (scale, offset, units) = match (part, maxmu > 1.5, minmu < 0.0) {
        (Part::NormalHi, true, _) => (2.0 / 255.0, -1.0, "0-255 codes of (n+1)/2"),
        (Part::NormalHi, false, false) => (2.0, -1.0, "[0,1] codes of (n+1)/2"),
        (Part::NormalHi, false, true) => (1.0, 0.0, "vectors in [-1,1]"),
        (_, true, _) => (1.0 / 255.0, 0.0, "sRGB 0-255"),
        (_, false, _) => (1.0, 0.0, "sRGB [0,1]"),
    };
    let mut order: Vec<(u32, usize)> =
        (0..p).map(|j| ((idx[2 * j] as u32) * size + idx[2 * j + 1] as u32, j)).collect();
    order.sort_unstable();
    if order.windows(2).any(|w| w[0].0 == w[1].0) {
        return Err(MorphError::import(path, "indices lists a texel twice"));
    }
    let mut scaled = vec![0.0f64; rows * k];
    let mut mean = vec![0.0f32; 3 * p];
    for (new, &(_, old)) in order.iter().enumerate() {
        for c in 0..3 {
            mean[3 * new + c] = (mu[3 * old + c] * scale + offset) as f32;
            for q in 0..k {
                scaled[(3 * new + c) * k + q] = data[(3 * old + c) * k + q] * sigma[q] * scale;
            }
        }
    }
    Ok(Read {
        size,
        texels: order.iter().map(|o| o.0).collect(),
        weight: weight.map(|w| order.iter().map(|&(_, old)| w[old] as f32).collect()),
        mean,
        scaled,
        k,
        note: serde_json::json!({"file": file_name(path), "texels": p, "components": k, "units": units}),
    })
}

/// The region names of an RPB folder: the stems of its `*_uv512.mat` files (sorted).
pub fn region_names(dir: &Path) -> Result<Vec<String>> {
    let entries = std::fs::read_dir(dir).map_err(|e| MorphError::io(dir, e))?;
    let mut names = Vec::new();
    for e in entries {
        let e = e.map_err(|e| MorphError::io(dir, e))?;
        if let Some(stem) = e.file_name().to_string_lossy().strip_suffix(RPB_FILES[0].0) {
            names.push(stem.to_string());
        }
    }
    names.sort();
    if names.is_empty() {
        return Err(MorphError::import(dir, "no *_uv512.mat file: not an AI-NExT-AlbedoNormal-RPB folder"));
    }
    Ok(names)
}

/// Imports an `AI-NExT-AlbedoNormal-RPB` folder (module docs).
pub fn import_rpb(dir: &Path) -> Result<RegionalBases> {
    let names = region_names(dir)?;
    let mut regions = Vec::new();
    let mut notes = Vec::new();
    for name in &names {
        let paths: Vec<PathBuf> = RPB_FILES.iter().map(|(suf, _)| dir.join(format!("{name}{suf}"))).collect();
        for p in &paths {
            if !p.is_file() {
                return Err(MorphError::import(p, format!("missing: region '{name}' needs all three files")));
            }
        }
        let reads: Vec<Read> = Part::ALL
            .iter()
            .zip(&paths)
            .map(|(&part, p)| read_part(p, part, RPB_FILES[part.index()].1))
            .collect::<Result<_>>()?;
        let k = reads[0].k;
        for (r, p) in reads.iter().zip(&paths).skip(1) {
            if r.k != k {
                return Err(MorphError::import(
                    p,
                    format!(
                        "{} components, but {} has {k}: the files of a region share coefficients",
                        r.k,
                        file_name(&paths[0])
                    ),
                ));
            }
        }
        // σ of the region: the norms of the 512² file's scaled columns.
        let lo = &reads[0];
        let sigma: Vec<f64> = (0..k)
            .map(|q| (0..lo.scaled.len() / k.max(1)).map(|r| lo.scaled[r * k + q].powi(2)).sum::<f64>().sqrt())
            .collect();
        let parts: Vec<BasisPart> = reads
            .iter()
            .map(|r| BasisPart {
                size: r.size,
                texels: r.texels.clone(),
                weight: r.weight.clone(),
                mean: r.mean.clone(),
                basis: r
                    .scaled
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| {
                        let s = sigma[i % k];
                        bf16_from_f32(if s > 0.0 { (v / s) as f32 } else { 0.0 })
                    })
                    .collect(),
            })
            .collect();
        notes.push(
            serde_json::json!({"region": name, "files": reads.iter().map(|r| r.note.clone()).collect::<Vec<_>>()}),
        );
        let [a, b, c]: [BasisPart; 3] = parts.try_into().map_err(|_| MorphError::Invalid("parts".into()))?;
        regions.push(RegionBasis {
            name: name.clone(),
            sigma: sigma.iter().map(|&s| s as f32).collect(),
            parts: [a, b, c],
        });
    }
    let rb = RegionalBases {
        regions,
        encoding: ColourEncoding::Srgb,
        synthetic: false,
        description: format!(
            "HiFi3D regional pyramid bases imported from {} (albedo sRGB, normals as stored)",
            dir.display()
        ),
        part_weights: [1.0; 3],
        metadata: serde_json::json!({"imported": "AI-NExT-AlbedoNormal-RPB", "regions": notes}),
    };
    rb.validate().map_err(|e| MorphError::import(dir, e))?;
    Ok(rb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mat5::{self, MatArray};

    /// A region's file in the RPB layout: `p` texels along row `row`, `k`
    /// components; `mu` in 0–255; basis 3P × K unit columns; sigma 1 × K.
    fn write_file(path: &Path, row: usize, p: usize, k: usize, mu_val: f64, skip: Option<&str>, weight: bool) {
        let mu: Vec<f64> = (0..3 * p).map(|i| mu_val + (i % 3) as f64).collect();
        let mut idx = vec![0.0f64; 2 * p]; // column-major p × 2: rows first
        for j in 0..p {
            idx[j] = row as f64;
            idx[p + j] = (10 + j) as f64;
        }
        // Column q: a unit vector on texel q's red channel.
        let mut basis = vec![0.0f64; 3 * p * k]; // column-major 3P × K
        for q in 0..k {
            basis[q * 3 * p + 3 * q] = 1.0;
        }
        let sigma: Vec<f64> = (0..k).map(|q| 10.0 * (q + 1) as f64).collect();
        let mut arrays = vec![
            MatArray::f64_matrix("mu", 1, 3 * p, mu),
            MatArray::f64_matrix("basis", 3 * p, k, basis),
            MatArray::f64_matrix("sigma", 1, k, sigma),
            MatArray::f64_matrix("indices", p, 2, idx),
        ];
        if weight {
            arrays.push(MatArray::f64_matrix("weight", p, 1, vec![0.5; p]));
        }
        arrays.retain(|a| Some(a.name.as_str()) != skip);
        mat5::write(path, &arrays, false).unwrap();
    }

    fn folder(dir: &Path, regions: &[&str]) {
        for r in regions {
            write_file(&dir.join(format!("{r}_uv512.mat")), 3, 4, 2, 128.0, None, true);
            write_file(&dir.join(format!("{r}_uv.mat")), 12, 16, 2, 128.0, None, false);
            write_file(&dir.join(format!("{r}_normal.mat")), 12, 16, 2, 127.5, None, false);
        }
    }

    #[test]
    fn imports_the_rpb_layout() {
        let d = tempfile::tempdir().unwrap();
        folder(d.path(), &["nose", "cheek"]);
        let rb = import_rpb(d.path()).unwrap();
        assert_eq!(rb.regions.iter().map(|r| r.name.as_str()).collect::<Vec<_>>(), ["cheek", "nose"]);
        assert_eq!((rb.size(Part::AlbedoLo), rb.size(Part::AlbedoHi), rb.size(Part::NormalHi)), (512, 2048, 2048));
        let r = &rb.regions[0];
        // σ from the 512² file in our units: 10·(q+1)/255.
        assert!((r.sigma[1] - 20.0 / 255.0).abs() < 1e-6, "{:?}", r.sigma);
        let lo = r.part(Part::AlbedoLo);
        assert_eq!(lo.texels, vec![3 * 512 + 10, 3 * 512 + 11, 3 * 512 + 12, 3 * 512 + 13]);
        assert!((lo.mean[0] - 128.0 / 255.0).abs() < 1e-6 && (lo.mean[2] - 130.0 / 255.0).abs() < 1e-6);
        assert_eq!(lo.weight.as_deref(), Some(&[0.5f32; 4][..]));
        // Coefficient 1 (in σ) moves texel 1's red by σ_1 in the 512² map (both
        // fixture regions hold the same texels, so both move)…
        let (img, w) = rb.render(Part::AlbedoLo, &[&[0.0, 1.0], &[0.0, 1.0]]);
        assert!((img.get(11, 3, 0) - (128.0 + 20.0) / 255.0).abs() < 2e-3, "{}", img.get(11, 3, 0));
        assert!(w.get(11, 3, 0) > 0.0 && w.get(100, 100, 0) == 0.0);
        // …and the 2048² albedo by its own file's σ (same numbers here).
        let (hi, _) = rb.render(Part::AlbedoHi, &[&[0.0, 1.0], &[0.0, 1.0]]);
        assert!((hi.get(11, 12, 0) - (128.0 + 20.0) / 255.0).abs() < 2e-3);
        // Normals from 0–255 codes: 127.5 → 0, 129.5 → 2/255·… in [−1, 1].
        let n = r.part(Part::NormalHi);
        assert!(n.mean[0].abs() < 1e-6 && (n.mean[2] - (2.0 * 129.5 / 255.0 - 1.0)).abs() < 1e-6);
        // Round trip through our file.
        let out = d.path().join("out.rpb.safetensors");
        rb.save(&out).unwrap();
        assert_eq!(RegionalBases::load(&out).unwrap(), rb);
    }

    #[test]
    fn bad_folders_name_the_file_and_the_problem() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path();
        let e = import_rpb(dir).unwrap_err().to_string();
        assert!(e.contains("no *_uv512.mat"), "{e}");
        folder(dir, &["eye"]);
        // A missing file.
        std::fs::remove_file(dir.join("eye_normal.mat")).unwrap();
        let e = import_rpb(dir).unwrap_err().to_string();
        assert!(e.contains("eye_normal.mat") && e.contains("missing"), "{e}");
        // A missing field.
        write_file(&dir.join("eye_normal.mat"), 12, 16, 2, 127.5, Some("sigma"), false);
        let e = import_rpb(dir).unwrap_err().to_string();
        assert!(e.contains("eye_normal.mat") && e.contains("no variable 'sigma'"), "{e}");
        // Components that disagree between the files of a region.
        write_file(&dir.join("eye_normal.mat"), 12, 16, 3, 127.5, None, false);
        let e = import_rpb(dir).unwrap_err().to_string();
        assert!(e.contains("eye_normal.mat") && e.contains("share coefficients"), "{e}");
        // indices and mu of different lengths.
        write_file(&dir.join("eye_normal.mat"), 12, 16, 2, 127.5, None, false);
        let mut arrays = vec![
            MatArray::f64_matrix("mu", 1, 9, vec![1.0; 9]),
            MatArray::f64_matrix("basis", 9, 1, vec![0.0; 9]),
            MatArray::f64_matrix("sigma", 1, 1, vec![1.0]),
            MatArray::f64_matrix("indices", 4, 2, vec![0.0; 8]),
        ];
        mat5::write(&dir.join("eye_uv.mat"), &arrays, false).unwrap();
        let e = import_rpb(dir).unwrap_err().to_string();
        assert!(e.contains("eye_uv.mat") && e.contains("indices lists 4 texels, mu has 3"), "{e}");
        // An index outside the 512² map.
        arrays[3] = MatArray::f64_matrix("indices", 3, 2, vec![0.0, 1.0, 600.0, 0.0, 0.0, 0.0]);
        mat5::write(&dir.join("eye_uv512.mat"), &arrays, false).unwrap();
        let e = import_rpb(dir).unwrap_err().to_string();
        assert!(e.contains("eye_uv512.mat") && e.contains("0..512"), "{e}");
        // Not a MAT file at all.
        std::fs::write(dir.join("eye_uv512.mat"), b"garbage").unwrap();
        let e = import_rpb(dir).unwrap_err().to_string();
        assert!(e.contains("eye_uv512.mat"), "{e}");
    }
}
