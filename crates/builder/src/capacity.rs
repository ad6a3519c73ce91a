//! The capacity experiment of the paper's Fig. 6 on a built model: per-vertex RMS
//! fitting error (mm) of held-out faces against the number of bases, for the
//! augmented and the plain (non-augmented) basis.
//!
//! Held-out faces: identities of the same source generator drawn with an unused
//! seed (`model seed + 1,000,003`), half of them plus local smooth deformations
//! outside the targets' span (3 Gaussian bumps along the normal, 1–3 mm high,
//! 8–20 mm wide, at random face vertices). Each face is fitted by least squares with
//! the first `k` components on the face region (mask A) and the error is measured
//! there.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use hifihead_morph::model::region;
use hifihead_morph::{MorphableModel, ShapeBasis};

use crate::template::HeadTemplate;
use crate::{BuildError, Result};

/// Numbers of bases evaluated.
pub const DIMS: [usize; 14] = [1, 2, 5, 10, 20, 30, 50, 75, 100, 125, 150, 199, 250, 300];

/// The result (`eval-capacity --json`).
#[derive(Clone, Debug, Serialize)]
pub struct CapacityReport {
    pub dims: Vec<usize>,
    /// Mean per-vertex RMS error (mm); `None` where the basis has fewer components.
    pub augmented_mm: Vec<Option<f64>>,
    pub plain_mm: Vec<Option<f64>>,
    /// The same on the held-out identities without added detail / with detail only.
    pub augmented_identity_mm: Vec<Option<f64>>,
    pub plain_identity_mm: Vec<Option<f64>>,
    pub augmented_detail_mm: Vec<Option<f64>>,
    pub plain_detail_mm: Vec<Option<f64>>,
    /// The held-out identities re-registered differently (rigid alignment on the
    /// nose, mouth and eye regions only, as a user's registration might do): the
    /// alignment ambiguity the augmentation is meant to absorb (paper §5.3).
    pub augmented_realigned_mm: Vec<Option<f64>>,
    pub plain_realigned_mm: Vec<Option<f64>>,
    pub held_out: usize,
    pub face_vertices: usize,
    pub augmented_components: usize,
    pub plain_components: usize,
}

fn cholesky_solve(g: &[f64], n: usize, stride: usize, b: &[f64]) -> Option<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = g[i * stride + j];
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                if s <= 0.0 {
                    return None;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    let mut y = vec![0.0; n];
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * y[k];
        }
        y[i] = s / l[i * n + i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let mut s = y[i];
        for k in i + 1..n {
            s -= l[k * n + i] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
    Some(x)
}

/// Errors (mm) of `faces` (residuals from the mean, face rows only) for each dim.
fn curve(basis: &ShapeBasis, rows: &[usize], residuals: &[Vec<f64>], nv: usize, dims: &[usize]) -> Vec<Option<f64>> {
    let k = basis.components();
    let mut g = vec![0.0; k * k];
    for &r in rows {
        let row = &basis.basis[r * k..(r + 1) * k];
        for i in 0..k {
            let a = row[i] as f64;
            if a == 0.0 {
                continue;
            }
            for j in 0..=i {
                g[i * k + j] += a * row[j] as f64;
            }
        }
    }
    for i in 0..k {
        for j in 0..i {
            g[j * k + i] = g[i * k + j];
        }
    }
    let rhs: Vec<Vec<f64>> = residuals
        .iter()
        .map(|res| {
            let mut b = vec![0.0; k];
            for (t, &r) in rows.iter().enumerate() {
                let row = &basis.basis[r * k..(r + 1) * k];
                for i in 0..k {
                    b[i] += row[i] as f64 * res[t];
                }
            }
            b
        })
        .collect();
    dims.iter()
        .map(|&d| {
            if d > k {
                return None;
            }
            let mut tot = 0.0;
            for (res, b) in residuals.iter().zip(&rhs) {
                let n2: f64 = res.iter().map(|v| v * v).sum();
                let fit =
                    cholesky_solve(&g, d, k, &b[..d]).map_or(0.0, |a| a.iter().zip(&b[..d]).map(|(x, y)| x * y).sum());
                tot += ((n2 - fit).max(0.0) / nv as f64).sqrt() * 1e3;
            }
            Some(tot / residuals.len().max(1) as f64)
        })
        .collect()
}

/// Runs the experiment on a model built from the MakeHuman assets in `anny_root`.
pub fn eval_capacity(model: &MorphableModel, anny_root: &Path, held_out: usize) -> Result<CapacityReport> {
    let tpl = HeadTemplate::load(anny_root)?;
    if tpl.fine_count() != model.vertex_count() {
        return Err(BuildError::Invalid(format!(
            "eval-capacity needs a model built from the MakeHuman assets ({} vertices), this one has {}",
            tpl.fine_count(),
            model.vertex_count()
        )));
    }
    let plain = model.shape_plain.as_ref().ok_or_else(|| BuildError::Invalid("the model has no plain basis".into()))?;
    let face = model.regions.vertices(region::FACE).unwrap_or_else(|| (0..model.vertex_count() as u32).collect());
    let rows: Vec<usize> = face.iter().flat_map(|&v| (0..3).map(move |a| 3 * v as usize + a)).collect();
    let seed = model.metadata.get("seed").and_then(|s| s.as_u64()).unwrap_or(0).wrapping_add(1_000_003);
    let mean = model.mean.to_vec();
    let normals = hifihead_core::mesh::vertex_normals(&mean, &model.topology.triangles);
    let mut ident = Vec::new();
    let mut detail = Vec::new();
    let mut realigned = Vec::new();
    let mean64: Vec<[f64; 3]> = mean.iter().map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]).collect();
    let inner: Vec<usize> = {
        let w = |name: &str| model.regions.get(name).map(|m| m.weights.clone()).unwrap_or_default();
        let (a, b, c) = (w(region::NOSE), w(region::MOUTH), w(region::EYES));
        (0..mean.len())
            .filter(|&i| {
                a.get(i)
                    .copied()
                    .unwrap_or(0.0)
                    .max(b.get(i).copied().unwrap_or(0.0))
                    .max(c.get(i).copied().unwrap_or(0.0))
                    > 0.5
            })
            .collect()
    };
    for i in 0..held_out.max(2) {
        let (coarse, _) = tpl.identity(seed, i as u64);
        let mut fine = tpl.subdivide_flat(&coarse);
        let with_detail = i % 2 == 1;
        if with_detail {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (i as u64) << 20);
            for _ in 0..3 {
                let c = face[rng.gen_range(0..face.len())] as usize;
                let h = rng.gen_range(0.001..0.003) * if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
                let w: f64 = rng.gen_range(0.008..0.02);
                for (v, p) in mean.iter().enumerate() {
                    let d2: f64 = (0..3).map(|a| (p[a] as f64 - mean[c][a] as f64).powi(2)).sum();
                    let s = h * (-d2 / (2.0 * w * w)).exp();
                    for a in 0..3 {
                        fine[3 * v + a] += s * normals[v][a] as f64;
                    }
                }
            }
        }
        let res: Vec<f64> = rows.iter().map(|&r| fine[r] - mean[r / 3][r % 3] as f64).collect();
        if !with_detail && !inner.is_empty() {
            // Re-register on the inner face regions only.
            let mut x: Vec<[f64; 3]> = inner.iter().map(|&v| [fine[3 * v], fine[3 * v + 1], fine[3 * v + 2]]).collect();
            let r: Vec<[f64; 3]> = inner.iter().map(|&v| mean64[v]).collect();
            let mut all: Vec<[f64; 3]> = fine.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
            let n_in = x.len();
            x.extend(all.iter().copied());
            crate::population::align_rigid(&mut x, &r, n_in);
            all.copy_from_slice(&x[n_in..]);
            realigned.push(rows.iter().map(|&r| all[r / 3][r % 3] - mean[r / 3][r % 3] as f64).collect::<Vec<f64>>());
        }
        if with_detail {
            detail.push(res);
        } else {
            ident.push(res);
        }
    }
    let nv = face.len();
    let mut dims = DIMS.to_vec();
    dims.push(model.shape.components());
    dims.push(plain.components());
    dims.sort_unstable();
    dims.dedup();
    let all: Vec<Vec<f64>> = ident.iter().chain(detail.iter()).cloned().collect();
    let avg = |a: &[Option<f64>], b: &[Option<f64>]| -> Vec<Option<f64>> {
        a.iter().zip(b).map(|(x, y)| Some((x.as_ref()? + y.as_ref()?) / 2.0)).collect()
    };
    let ai = curve(&model.shape, &rows, &ident, nv, &dims);
    let ad = curve(&model.shape, &rows, &detail, nv, &dims);
    let pi = curve(plain, &rows, &ident, nv, &dims);
    let pd = curve(plain, &rows, &detail, nv, &dims);
    let _ = all;
    let ar = curve(&model.shape, &rows, &realigned, nv, &dims);
    let pr = curve(plain, &rows, &realigned, nv, &dims);
    Ok(CapacityReport {
        augmented_realigned_mm: ar,
        plain_realigned_mm: pr,
        dims,
        augmented_mm: avg(&ai, &ad),
        plain_mm: avg(&pi, &pd),
        augmented_identity_mm: ai,
        plain_identity_mm: pi,
        augmented_detail_mm: ad,
        plain_detail_mm: pd,
        held_out: held_out.max(2),
        face_vertices: nv,
        augmented_components: model.shape.components(),
        plain_components: plain.components(),
    })
}

// Tiny 3×5 digit font for the plot's tick labels.
const DIGITS: [[u8; 5]; 11] = [
    [7, 5, 5, 5, 7],
    [2, 6, 2, 2, 7],
    [7, 1, 7, 4, 7],
    [7, 1, 7, 1, 7],
    [5, 5, 7, 1, 1],
    [7, 4, 7, 1, 7],
    [7, 4, 7, 5, 7],
    [7, 1, 1, 1, 1],
    [7, 5, 7, 5, 7],
    [7, 5, 7, 1, 7],
    [0, 0, 0, 0, 2],
];

fn draw_text(img: &mut hifihead_core::Image<f32>, x: i64, y: i64, text: &str, scale: i64, col: [f32; 3]) {
    let mut cx = x;
    for ch in text.chars() {
        let g = match ch {
            '0'..='9' => DIGITS[ch as usize - '0' as usize],
            '.' => DIGITS[10],
            _ => {
                cx += 4 * scale;
                continue;
            }
        };
        for (row, bits) in g.iter().enumerate() {
            for b in 0..3 {
                if bits & (4 >> b) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            put(img, cx + b * scale + dx, y + row as i64 * scale + dy, col);
                        }
                    }
                }
            }
        }
        cx += 4 * scale;
    }
}

fn put(img: &mut hifihead_core::Image<f32>, x: i64, y: i64, c: [f32; 3]) {
    let (w, h) = img.dims();
    if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
        img.pixel_mut(x as usize, y as usize).copy_from_slice(&c);
    }
}

fn line(img: &mut hifihead_core::Image<f32>, a: (f64, f64), b: (f64, f64), c: [f32; 3], thick: i64) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) as usize).max(1);
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        for dy in -thick / 2..=thick / 2 {
            for dx in -thick / 2..=thick / 2 {
                put(img, x.round() as i64 + dx, y.round() as i64 + dy, c);
            }
        }
    }
}

/// Draws the two curves (red: augmented, blue: plain; log-scaled x axis of the
/// number of bases, linear y in mm with tick labels) into a linear-RGB image.
pub fn plot(report: &CapacityReport) -> hifihead_core::Image<f32> {
    let (w, h) = (800usize, 500usize);
    let mut img = hifihead_core::Image::new(w, h, 3, 1.0f32);
    let (x0, x1, y0, y1) = (70.0, 770.0, 450.0, 30.0);
    let ymax = report.augmented_mm.iter().chain(&report.plain_mm).flatten().fold(0.0f64, |a, &b| a.max(b)).max(1e-3);
    let step = [0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0].into_iter().find(|s| ymax / s <= 8.0).unwrap_or(10.0);
    let ytop = (ymax / step).ceil() * step;
    let lx = |d: usize| x0 + (x1 - x0) * (d as f64).ln() / (*DIMS.last().unwrap_or(&300) as f64).ln();
    let ly = |v: f64| y0 + (y1 - y0) * v / ytop;
    let grey = [0.8f32, 0.8, 0.8];
    let black = [0.0f32; 3];
    let mut v = 0.0;
    while v <= ytop + 1e-9 {
        line(&mut img, (x0, ly(v)), (x1, ly(v)), grey, 1);
        draw_text(&mut img, 8, ly(v) as i64 - 7, &format!("{v:.1}"), 3, black);
        v += step;
    }
    for &d in &report.dims {
        line(&mut img, (lx(d), y0), (lx(d), y0 + 6.0), black, 1);
        draw_text(&mut img, lx(d) as i64 - 6, y0 as i64 + 12, &d.to_string(), 2, black);
    }
    line(&mut img, (x0, y0), (x1, y0), black, 2);
    line(&mut img, (x0, y0), (x0, y1), black, 2);
    for (vals, col) in [(&report.plain_mm, [0.1f32, 0.3, 0.9]), (&report.augmented_mm, [0.9f32, 0.1, 0.1])] {
        let pts: Vec<(f64, f64)> =
            report.dims.iter().zip(vals.iter()).filter_map(|(&d, v)| Some((lx(d), ly((*v)?)))).collect();
        for p in pts.windows(2) {
            line(&mut img, p[0], p[1], col, 3);
        }
        for p in &pts {
            line(&mut img, (p.0 - 3.0, p.1), (p.0 + 3.0, p.1), col, 5);
        }
    }
    // Legend boxes: red = augmented, blue = plain.
    line(&mut img, (x1 - 120.0, 50.0), (x1 - 90.0, 50.0), [0.9, 0.1, 0.1], 5);
    line(&mut img, (x1 - 120.0, 70.0), (x1 - 90.0, 70.0), [0.1, 0.3, 0.9], 5);
    img
}

/// `model eval-capacity`: runs the experiment (40 held-out faces) and writes the
/// plot to `plot` when given.
pub fn run(model: &MorphableModel, anny_root: &Path, plot_path: Option<&Path>) -> Result<CapacityReport> {
    let r = eval_capacity(model, anny_root, 40)?;
    if let Some(p) = plot_path {
        hifihead_core::io::write_srgb(p, &plot(&r))
            .map_err(|source| BuildError::Image { path: p.to_path_buf(), source })?;
    }
    Ok(r)
}

impl CapacityReport {
    /// A text table of the curves.
    pub fn table(&self) -> String {
        let f = |v: &Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.3}"));
        let mut s = String::from("bases  augmented_mm  plain_mm\n");
        for (i, d) in self.dims.iter().enumerate() {
            s += &format!("{d:>5}  {:>12}  {:>8}\n", f(&self.augmented_mm[i]), f(&self.plain_mm[i]));
        }
        s
    }
}

/// How well a model represents raw scans (`eval-capacity --meshes DIR`): each scan
/// registered to the model ([`crate::register`]), rigidly aligned to the mean, and
/// its face-region offset from the mean projected on the first `d` components
/// (least squares); the error is the RMS of what is left, per scan and per `d`.
#[derive(Clone, Debug, Serialize)]
pub struct ScanCapacityReport {
    pub dims: Vec<usize>,
    pub scans: Vec<ScanCapacity>,
    /// Mean over the scans per `d` (mm).
    pub mean_mm: Vec<Option<f64>>,
    pub face_vertices: usize,
    pub components: usize,
}

/// One scan of a [`ScanCapacityReport`].
#[derive(Clone, Debug, Serialize)]
pub struct ScanCapacity {
    pub name: String,
    /// RMS error (mm) of the face region per number of components.
    pub error_mm: Vec<Option<f64>>,
    /// The registration's own face residual (mm, registered vertex → scan).
    pub registration_face_mm: f64,
}

/// Runs the scan experiment on registered meshes (`(name, head-frame vertices in
/// metres, registration face residual mm)`).
pub fn eval_scans(model: &MorphableModel, registered: &[(String, Vec<[f32; 3]>, f64)]) -> Result<ScanCapacityReport> {
    let nv = model.mean.len();
    let face: Vec<usize> = match model.regions.get(region::FACE) {
        Some(m) if m.weights.len() == nv => (0..nv).filter(|&i| m.weights[i] > 0.5).collect(),
        _ => (0..nv).collect(),
    };
    let rows: Vec<usize> = face.iter().flat_map(|&i| [3 * i, 3 * i + 1, 3 * i + 2]).collect();
    let reference: Vec<[f64; 3]> = model.mean.iter().map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]).collect();
    let dims: Vec<usize> = DIMS.iter().copied().filter(|&d| d <= model.shape.components()).collect();
    let mut scans = Vec::new();
    for (name, v, reg_mm) in registered {
        if v.len() != nv {
            return Err(BuildError::Invalid(format!("{name}: {} vertices, the model has {nv}", v.len())));
        }
        let mut x: Vec<[f64; 3]> = v.iter().map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]).collect();
        crate::population::align_rigid(&mut x, &reference, nv);
        let res: Vec<f64> = rows.iter().map(|&r| x[r / 3][r % 3] - reference[r / 3][r % 3]).collect();
        let error_mm = curve(&model.shape, &rows, &[res], face.len(), &dims);
        scans.push(ScanCapacity { name: name.clone(), error_mm, registration_face_mm: *reg_mm });
    }
    let mean_mm = (0..dims.len())
        .map(|k| {
            let v: Vec<f64> = scans.iter().filter_map(|s| s.error_mm[k]).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect();
    Ok(ScanCapacityReport { dims, scans, mean_mm, face_vertices: face.len(), components: model.shape.components() })
}

impl ScanCapacityReport {
    /// A plain-text table: one row per scan, one column per number of components.
    pub fn table(&self) -> String {
        let mut s = format!("{:<24}", "scan \\ components");
        for d in &self.dims {
            s += &format!("{d:>8}");
        }
        s += "   reg. face mm\n";
        let cell = |v: &Option<f64>| v.map_or(format!("{:>8}", "-"), |x| format!("{x:>8.3}"));
        for sc in &self.scans {
            s += &format!("{:<24}", sc.name);
            for v in &sc.error_mm {
                s += &cell(v);
            }
            s += &format!("   {:.3}\n", sc.registration_face_mm);
        }
        s += &format!("{:<24}", "mean");
        for v in &self.mean_mm {
            s += &cell(v);
        }
        s + "\n"
    }
}
