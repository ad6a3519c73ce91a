//! The regional fit (paper §6.2): the low-resolution part of the regional pyramid
//! bases ([`hifihead_morph::rpb`]) fitted to `I_init`, its coefficients applied to the
//! high-resolution albedo and normal parts.
//!
//! # The problem
//! With `x` the coefficients of every region (σ units) and `p_t(x)` the bases' albedo
//! at low-resolution texel `t` (the regions' weighted mean, linear in `x`):
//!
//! ```text
//! E(x) = Σ_t c_t ‖p_t(x) − I_t‖²  +  ω_tv Σ_(t,t′) ‖p_t(x) − p_t′(x)‖²  +  ω_alb ‖x‖²
//! ```
//!
//! over the texels the bases hold, `I` = `I_init` reduced to the bases' low size
//! (confidence-weighted area means) in the bases' colour encoding, `c_t` =
//! smoothstep(confidence / `confidence_full`) (0 where no view saw the texel: there the
//! fit is the bases' prediction from what was seen), and `(t, t′)` the pairs of
//! horizontally and vertically adjacent texels both held whose regions differ (a
//! border between regions, or the feathered band where two regions share texels;
//! inside one region the term would be 10⁴ times weaker than the data and cost half
//! the solve, so it is left out there). The total variation is
//! squared (a quadratic, so `E` is minimised by one linear solve: the normal
//! equations, `K × K` for `K` coefficients over all regions, by Cholesky), where the
//! paper's is presumably the absolute one; its job is the same — no step where two
//! regions' fits meet, since adjacent texels of different regions are tied.
//!
//! **Units.** We read the paper's data term as the squared colour error summed over
//! the 512² map with colours in [0, 1] and its coefficients in σ units (as its code's
//! bases are scaled by σ). In those units its weights carry over unchanged:
//! `ω_tv = 10⁻⁴` per unit of summed squared neighbour difference, `ω_alb = 10⁻³` per
//! σ². The data term here is the same sum, weighted by `c_t ∈ [0, 1]`. With ≈ 10⁴–10⁵
//! observed texels the prior is weak: it matters only for components the observed
//! texels do not determine.

use std::time::Instant;

use hifihead_core::colour::{linear_from_srgb, srgb_from_linear};
use hifihead_core::Image;
use hifihead_morph::rpb::{Part, RegionalBases};
use hifihead_morph::ColourEncoding;
use rayon::prelude::*;
use serde::Serialize;

use crate::{pyramid, TextureError};

/// Options of [`fit_regional`] (module docs).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct RegionalFitOptions {
    /// ω_tv per unit of Σ over adjacent texel pairs of the squared colour difference.
    pub tv_weight: f64,
    /// ω_alb per σ² of the coefficients.
    pub prior_weight: f64,
    /// Confidence at which a texel counts fully.
    pub confidence_full: f32,
}

impl Default for RegionalFitOptions {
    fn default() -> Self {
        RegionalFitOptions { tv_weight: 1e-4, prior_weight: 1e-3, confidence_full: 0.3 }
    }
}

/// What the fit did (`report.json` → `texture.regional`).
#[derive(Clone, Debug, Serialize)]
pub struct RegionalFitReport {
    pub regions: usize,
    pub components: usize,
    /// Side of the map the fit ran at.
    pub size: usize,
    /// Texels the bases hold at that size, and those with data weight > 0.
    pub texels: usize,
    pub observed_texels: usize,
    /// Weighted RMS colour error over the observed texels (bases' encoding) at the
    /// bases' mean and at the fit.
    pub rms_mean: f64,
    pub rms_fit: f64,
    /// RMS of the coefficients (σ units).
    pub coefficient_rms: f64,
    pub options: RegionalFitOptions,
    pub fit_ms: f64,
}

/// Coefficients per region (σ units) and the report.
#[derive(Clone, Debug)]
pub struct RegionalFit {
    pub coefficients: Vec<Vec<f32>>,
    pub report: RegionalFitReport,
}

/// The entries of one low texel's prediction: (region, row of the region's part,
/// normalised weight).
type Entries = Vec<(u16, u32, f32)>;

/// Fits the bases' low part to `target` (linear RGB, any square size; 0 where
/// unseen) with its `confidence` (module docs).
pub fn fit_regional(
    bases: &RegionalBases,
    target: &Image<f32>,
    confidence: &Image<f32>,
    opts: &RegionalFitOptions,
) -> Result<RegionalFit, TextureError> {
    let t0 = Instant::now();
    let l = bases.size(Part::AlbedoLo) as usize;
    let (n, nh) = target.dims();
    if n != nh || confidence.dims() != (n, n) || target.channels() != 3 {
        return Err(TextureError::Input(format!(
            "regional fit: target {}×{}×{} and confidence {}×{} must be the same square",
            n,
            nh,
            target.channels(),
            confidence.width(),
            confidence.height()
        )));
    }
    // I_init at the bases' low size: confidence-weighted area means.
    let (img, conf) = reduce_weighted(target, confidence, l);
    let srgb = bases.encoding == ColourEncoding::Srgb;
    let cf = opts.confidence_full.max(1e-3);
    let data_w: Vec<f32> = conf.data().iter().map(|&c| crate::smoothstep(c / cf)).collect();

    // Per texel, the regions' rows and normalised weights.
    let mut entries: Vec<Entries> = vec![Vec::new(); l * l];
    for (k, r) in bases.regions.iter().enumerate() {
        let bp = r.part(Part::AlbedoLo);
        for (j, &t) in bp.texels.iter().enumerate() {
            entries[t as usize].push((k as u16, j as u32, bp.weight_at(j)));
        }
    }
    for e in &mut entries {
        let tot: f32 = e.iter().map(|x| x.2).sum();
        if tot > 0.0 {
            e.iter_mut().for_each(|x| x.2 /= tot);
        }
    }
    let offsets: Vec<usize> = bases
        .regions
        .iter()
        .scan(0usize, |o, r| {
            let v = *o;
            *o += r.components();
            Some(v)
        })
        .collect();
    let kt = bases.components();
    // σ-scaled f32 rows of every region's low part (small: 512² texels at most).
    let rows: Vec<Vec<f32>> = bases
        .regions
        .par_iter()
        .map(|r| {
            let bp = r.part(Part::AlbedoLo);
            let k = r.components();
            bp.basis
                .iter()
                .enumerate()
                .map(|(i, &b)| hifihead_core::dot::f32_from_bf16(b) * r.sigma[i % k.max(1)])
                .collect()
        })
        .collect();
    // The prediction at x = 0 (mean) and the sparse Jacobian row of texel t, channel c.
    let row_of = |t: usize, c: usize, out: &mut Vec<(usize, f64)>| -> f64 {
        out.clear();
        let mut m = 0.0f64;
        for &(k, j, w) in &entries[t] {
            let (k, j) = (k as usize, j as usize);
            let r = &bases.regions[k];
            let kk = r.components();
            m += (w * r.part(Part::AlbedoLo).mean[3 * j + c]) as f64;
            let base = (3 * j + c) * kk;
            for q in 0..kk {
                out.push((offsets[k] + q, (w * rows[k][base + q]) as f64));
            }
        }
        m
    };
    let target_at = |t: usize, c: usize| -> f64 {
        let v = img.data()[3 * t + c];
        (if srgb { srgb_from_linear(v) } else { v }) as f64
    };
    let held: Vec<usize> = (0..l * l).filter(|&t| !entries[t].is_empty()).collect();
    let observed = held.iter().filter(|&&t| data_w[t] > 0.0).count();

    // Normal equations, accumulated per thread over chunks of texels.
    let tv = opts.tv_weight;
    let (h, g) = held
        .par_chunks(2048)
        .map(|chunk| {
            let mut h = vec![0.0f64; kt * kt];
            let mut g = vec![0.0f64; kt];
            let (mut ra, mut rb) = (Vec::new(), Vec::new());
            let mut diff: Vec<(usize, f64)> = Vec::new();
            let (mut dense, mut touched) = (vec![0.0f64; kt], Vec::new());
            for &t in chunk {
                let (x, y) = (t % l, t / l);
                // The TV term's pairs: only where the regions differ; inside one region
                // the term is 10⁴ times weaker than the data and would cost half the
                // solve (module docs).
                let mut pairs = [0usize; 2];
                let mut np = 0;
                if tv > 0.0 {
                    for nb in [(x + 1 < l).then(|| t + 1), (y + 1 < l).then(|| t + l)].into_iter().flatten() {
                        if !entries[nb].is_empty() && !same_regions(&entries[t], &entries[nb]) {
                            pairs[np] = nb;
                            np += 1;
                        }
                    }
                }
                let wd = data_w[t] as f64;
                for c in 0..3 {
                    if let ([(k, j, w)], true) = (entries[t].as_slice(), wd > 0.0) {
                        // One region (most texels): its row is contiguous, and so is its
                        // block of H (the upper triangle: H is mirrored after the sum).
                        let (k, j) = (*k as usize, *j as usize);
                        let r = &bases.regions[k];
                        let kk = r.components();
                        let (o, w) = (offsets[k], *w as f64);
                        let a = &rows[k][(3 * j + c) * kk..(3 * j + c + 1) * kk];
                        let res = target_at(t, c) - w * r.part(Part::AlbedoLo).mean[3 * j + c] as f64;
                        let s = wd * w * w;
                        for (i, &ai) in a.iter().enumerate() {
                            let ai = ai as f64;
                            g[o + i] += wd * w * ai * res;
                            let sa = s * ai;
                            let hr = &mut h[(o + i) * kt + o + i..(o + i) * kt + o + kk];
                            for (hv, &bj) in hr.iter_mut().zip(&a[i..]) {
                                *hv += sa * bj as f64;
                            }
                        }
                    } else if wd > 0.0 {
                        let m = row_of(t, c, &mut ra);
                        add_upper(&mut h, &mut g, kt, &ra, wd, target_at(t, c) - m, &mut dense, &mut touched);
                    }
                    if np == 0 {
                        continue;
                    }
                    let m = row_of(t, c, &mut ra);
                    for &nb in &pairs[..np] {
                        let mb = row_of(nb, c, &mut rb);
                        diff.clear();
                        diff.extend(ra.iter().copied());
                        diff.extend(rb.iter().map(|&(i, b)| (i, -b)));
                        add_upper(&mut h, &mut g, kt, &diff, tv, -(m - mb), &mut dense, &mut touched);
                    }
                }
            }
            (h, g)
        })
        .reduce(
            || (vec![0.0f64; kt * kt], vec![0.0f64; kt]),
            |(mut h1, mut g1), (h2, g2)| {
                h1.iter_mut().zip(&h2).for_each(|(a, b)| *a += b);
                g1.iter_mut().zip(&g2).for_each(|(a, b)| *a += b);
                (h1, g1)
            },
        );
    let mut h = h;
    // Summed on and above the diagonal only.
    for i in 0..kt {
        for j in 0..i {
            h[i * kt + j] = h[j * kt + i];
        }
    }
    for i in 0..kt {
        h[i * kt + i] += opts.prior_weight.max(1e-9);
    }
    let x = solve_spd(&h, &g, kt)
        .ok_or_else(|| TextureError::Input("regional fit: the normal equations are not positive definite".into()))?;

    // Report: weighted RMS at the mean and at the fit.
    // Per chunk of texels in parallel, summed in chunk order.
    let sums: Vec<[f64; 3]> = held
        .par_chunks(4096)
        .map(|chunk| {
            let mut acc = [0.0f64; 3];
            let mut ra = Vec::new();
            for &t in chunk {
                let wd = data_w[t] as f64;
                if wd <= 0.0 {
                    continue;
                }
                for c in 0..3 {
                    let m = row_of(t, c, &mut ra);
                    let p = m + ra.iter().map(|&(i, a)| a * x[i]).sum::<f64>();
                    let y = target_at(t, c);
                    acc[0] += wd * (y - m).powi(2);
                    acc[1] += wd * (y - p).powi(2);
                    acc[2] += wd;
                }
            }
            acc
        })
        .collect();
    let [e0, e1, wsum] = sums.iter().fold([0.0f64; 3], |a, b| [a[0] + b[0], a[1] + b[1], a[2] + b[2]]);
    let coefficients: Vec<Vec<f32>> = bases
        .regions
        .iter()
        .zip(&offsets)
        .map(|(r, &o)| x[o..o + r.components()].iter().map(|&v| v as f32).collect())
        .collect();
    let report = RegionalFitReport {
        regions: bases.regions.len(),
        components: kt,
        size: l,
        texels: held.len(),
        observed_texels: observed,
        rms_mean: (e0 / wsum.max(1e-12)).sqrt(),
        rms_fit: (e1 / wsum.max(1e-12)).sqrt(),
        coefficient_rms: (x.iter().map(|v| v * v).sum::<f64>() / kt.max(1) as f64).sqrt(),
        options: *opts,
        fit_ms: crate::ms(t0),
    };
    Ok(RegionalFit { coefficients, report })
}

/// `H += s · a aᵀ` on and above the diagonal and `g += s · a · res`, for the sparse
/// row `a` (column, value; a column may repeat: its values add up first, in `dense`,
/// `kt` zeros on entry and on return).
#[allow(clippy::too_many_arguments)]
fn add_upper(
    h: &mut [f64],
    g: &mut [f64],
    kt: usize,
    a: &[(usize, f64)],
    s: f64,
    res: f64,
    dense: &mut [f64],
    touched: &mut Vec<usize>,
) {
    touched.clear();
    for &(i, v) in a {
        if dense[i] == 0.0 {
            touched.push(i);
        }
        dense[i] += v;
    }
    // Columns whose values cancelled to 0 would be pushed twice: keep them unique.
    touched.sort_unstable();
    touched.dedup();
    for (p, &i) in touched.iter().enumerate() {
        let vi = s * dense[i];
        g[i] += vi * res;
        for &j in &touched[p..] {
            let (lo, hi) = if i <= j { (i, j) } else { (j, i) };
            h[lo * kt + hi] += vi * dense[j];
        }
    }
    for &i in touched.iter() {
        dense[i] = 0.0;
    }
}

/// Whether two texels are held by the same single region.
fn same_regions(a: &Entries, b: &Entries) -> bool {
    a.len() == 1 && b.len() == 1 && a[0].0 == b[0].0
}

/// `target` and `confidence` reduced to `l × l`: area means of `c · I` over area means
/// of `c` when the side is a multiple of `l`, else a bilinear resize of both.
fn reduce_weighted(target: &Image<f32>, confidence: &Image<f32>, l: usize) -> (Image<f32>, Image<f32>) {
    let n = target.width();
    if n == l {
        return (target.clone(), confidence.clone());
    }
    if !n.is_multiple_of(l) {
        return (pyramid::resize(target, l, l), pyramid::resize(confidence, l, l));
    }
    let f = n / l;
    let mut weighted = target.clone();
    weighted.data_mut().par_chunks_mut(3).zip(confidence.data().par_iter()).for_each(|(px, &c)| {
        px.iter_mut().for_each(|v| *v *= c.max(0.0));
    });
    let num = weighted.downsample_area(f);
    let den = confidence.map(|c| c.max(0.0)).downsample_area(f);
    let mut img = num;
    for (px, &d) in img.data_mut().chunks_mut(3).zip(den.data()) {
        px.iter_mut().for_each(|v| *v = if d > 0.0 { *v / d } else { 0.0 });
    }
    (img, den)
}

/// Solves `H x = g` for a symmetric positive definite `H` (`k × k`, row-major) by
/// Cholesky; `None` when a pivot is not positive.
fn solve_spd(h: &[f64], g: &[f64], k: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0f64; k * k];
    for i in 0..k {
        for j in 0..=i {
            let s = h[i * k + j] - (0..j).map(|q| l[i * k + q] * l[j * k + q]).sum::<f64>();
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[i * k + i] = s.sqrt();
            } else {
                l[i * k + j] = s / l[j * k + j];
            }
        }
    }
    let mut y = vec![0.0f64; k];
    for i in 0..k {
        y[i] = (g[i] - (0..i).map(|q| l[i * k + q] * y[q]).sum::<f64>()) / l[i * k + i];
    }
    let mut x = vec![0.0f64; k];
    for i in (0..k).rev() {
        x[i] = (y[i] - (i + 1..k).map(|q| l[q * k + i] * x[q]).sum::<f64>()) / l[i * k + i];
    }
    Some(x)
}

/// The maps of `part` at the fitted coefficients: values (albedo decoded to linear;
/// normals renormalised to unit length, `(0, 0, 1)` where no region holds the texel)
/// and the coverage `min(Σ w, 1)` of the regions, at the part's stored size.
pub fn render_part(bases: &RegionalBases, part: Part, coefficients: &[Vec<f32>]) -> (Image<f32>, Image<f32>) {
    let refs: Vec<&[f32]> = coefficients.iter().map(|c| c.as_slice()).collect();
    let (mut img, w) = bases.render(part, &refs);
    let srgb = bases.encoding == ColourEncoding::Srgb;
    img.data_mut().par_chunks_mut(3).zip(w.data().par_iter()).for_each(|(px, &wt)| match part {
        Part::NormalHi => {
            let len = (px[0] * px[0] + px[1] * px[1] + px[2] * px[2]).sqrt();
            if wt > 0.0 && len > 1e-6 {
                px.iter_mut().for_each(|v| *v /= len);
            } else {
                px.copy_from_slice(&[0.0, 0.0, 1.0]);
            }
        }
        _ => px.iter_mut().for_each(|v| {
            let c = v.clamp(0.0, 1.0);
            *v = if srgb { linear_from_srgb(c) } else { c };
        }),
    });
    (img, w.map(|v| v.min(1.0)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hifihead_morph::rpb::{build_regional, supports_from_labels, RpbBuildOptions};
    use hifihead_morph::UvLabelMap;

    /// Two regions (left/right halves) whose samples are `base + a·ramp` with a
    /// per-region amplitude; the normal part tilts with `a`.
    fn bases(l: usize) -> RegionalBases {
        let labels = UvLabelMap {
            size: l as u32,
            labels: (0..l * l).map(|i| if i % l < l / 2 { 0 } else { 1 }).collect(),
            names: vec!["left".into(), "right".into()],
        };
        let sup = supports_from_labels(&labels, 2 * l as u32, 1, None).unwrap();
        let mut rng = hifihead_core::SplitMix64::new(9);
        let draws: Vec<[f32; 2]> =
            (0..8).map(|_| [0, 1].map(|_| (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32 - 0.5)).collect();
        let mk = |s: usize, normal: bool, d: [f32; 2]| {
            let mut img = Image::new(s, s, 3, 0.0f32);
            for y in 0..s {
                for x in 0..s {
                    let a = if x < s / 2 { d[0] } else { d[1] };
                    let v = (y as f32 + 0.5) / s as f32;
                    let px = if normal { [0.3 * a, 0.0, 1.0] } else { [0.5 + 0.3 * a * v, 0.4 + 0.2 * a, 0.3] };
                    img.pixel_mut(x, y).copy_from_slice(&px);
                }
            }
            img
        };
        build_regional(
            &sup,
            draws.len(),
            |i| Ok([mk(l, false, draws[i]), mk(2 * l, false, draws[i]), mk(2 * l, true, draws[i])]),
            &RpbBuildOptions { max_components: 3, ..Default::default() },
            |_| {},
        )
        .unwrap()
    }

    #[test]
    fn recovers_known_coefficients_from_a_partly_seen_map() {
        let l = 16;
        let rb = bases(l);
        // A target drawn from the same family: a = 0.4 left, −0.3 right, seen only in
        // the top half of the map (confidence 1), unseen (0) below.
        let truth = [0.4f32, -0.3];
        let n = 2 * l; // I_init at twice the bases' low size
        let mut target = Image::new(n, n, 3, 0.0f32);
        let mut conf = Image::new(n, n, 1, 0.0f32);
        for y in 0..n / 2 {
            for x in 0..n {
                let a = if x < n / 2 { truth[0] } else { truth[1] };
                // The low map's texel centre of this texel's 2×2 block.
                let v = ((y / 2) as f32 + 0.5) / l as f32;
                target.pixel_mut(x, y).copy_from_slice(&[0.5 + 0.3 * a * v, 0.4 + 0.2 * a, 0.3]);
                conf.set(x, y, 0, 1.0);
            }
        }
        let fit = fit_regional(&rb, &target, &conf, &RegionalFitOptions::default()).unwrap();
        assert_eq!(fit.report.observed_texels, l * l / 2);
        assert!(fit.report.rms_fit < 0.2 * fit.report.rms_mean, "{:?}", fit.report);
        // The unseen bottom half and the high parts follow from the same coefficients.
        let (alb, cov) = render_part(&rb, Part::AlbedoHi, &fit.coefficients);
        let (nrm, _) = render_part(&rb, Part::NormalHi, &fit.coefficients);
        let s = 2 * l;
        for (x, a) in [(3usize, truth[0]), (s - 4, truth[1])] {
            let y = s - 3; // bottom, unseen
            let v = (y as f32 + 0.5) / s as f32;
            let want = 0.5 + 0.3 * a * v;
            assert!((alb.get(x, y, 0) - want).abs() < 0.01, "x {x}: {} vs {want}", alb.get(x, y, 0));
            assert!((alb.get(x, y, 1) - (0.4 + 0.2 * a)).abs() < 0.01);
            let len = (1.0 + (0.3 * a).powi(2)).sqrt();
            assert!((nrm.get(x, y, 0) - 0.3 * a / len).abs() < 0.01, "normal x {}", nrm.get(x, y, 0));
            assert!(cov.get(x, y, 0) > 0.99);
        }
    }

    #[test]
    fn a_strong_prior_pulls_to_the_mean_and_tv_ties_the_regions() {
        let l = 16;
        let rb = bases(l);
        let n = l;
        let mut target = Image::new(n, n, 3, 0.0f32);
        let conf = Image::new(n, n, 1, 1.0f32);
        for y in 0..n {
            for x in 0..n {
                let a = if x < n / 2 { 0.5 } else { -0.5 };
                let v = (y as f32 + 0.5) / n as f32;
                target.pixel_mut(x, y).copy_from_slice(&[0.5 + 0.3 * a * v, 0.4 + 0.2 * a, 0.3]);
            }
        }
        let free =
            fit_regional(&rb, &target, &conf, &RegionalFitOptions { tv_weight: 0.0, ..Default::default() }).unwrap();
        let stiff = fit_regional(
            &rb,
            &target,
            &conf,
            &RegionalFitOptions { prior_weight: 1e6, tv_weight: 0.0, ..Default::default() },
        )
        .unwrap();
        assert!(stiff.report.coefficient_rms < 0.01 * free.report.coefficient_rms.max(1e-3));
        // A heavy TV term shrinks the green step between the halves (0.2 in the target).
        let tied =
            fit_regional(&rb, &target, &conf, &RegionalFitOptions { tv_weight: 1e3, ..Default::default() }).unwrap();
        let step = |f: &RegionalFit| {
            let (img, _) = render_part(&rb, Part::AlbedoLo, &f.coefficients);
            (img.get(n / 2 - 1, n / 2, 1) - img.get(n / 2, n / 2, 1)).abs()
        };
        assert!(step(&free) > 0.1, "{}", step(&free));
        assert!(step(&tied) < 0.5 * step(&free), "{} vs {}", step(&tied), step(&free));
    }

    #[test]
    fn cholesky_solves_a_small_system() {
        // H = [[4, 2], [2, 3]], g = [2, 1] → x = [0.5, 0].
        let x = solve_spd(&[4.0, 2.0, 2.0, 3.0], &[2.0, 1.0], 2).unwrap();
        assert!((x[0] - 0.5).abs() < 1e-12 && x[1].abs() < 1e-12);
        assert!(solve_spd(&[1.0, 2.0, 2.0, 1.0], &[1.0, 1.0], 2).is_none());
    }
}
