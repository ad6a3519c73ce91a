//! PCA (thin SVD through the Gram matrix, with `faer`) and the paper's stochastic
//! iterative 3DMM construction, Algorithm 1 (§5.3).
//!
//! Algorithm 1 needs hundreds of PCAs of a growing model set and fits of 1000
//! test models each time. It is run where it is cheap: every model is projected
//! once onto a fixed orthonormal working basis `Q` (`D × K`, from a thin SVD of the
//! source identities, their mirrors and a sample of augmented models, `K` capturing
//! 99.999 % of that sample's energy). The model set `S` is then kept as running
//! sums of its projections (`Σy`, `Σyyᵀ`), so each PCA is one `K × K` symmetric
//! eigendecomposition; fitting errors are exact in the full space because the
//! part of a model outside `Q` (`‖x − μ₀‖² − ‖y‖²`) is added back.

use faer::{Mat, Side};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A PCA result: `components` columns are orthonormal (`D × k`), `variances` the
/// per-component variances (sample variance, `N − 1` denominator).
#[derive(Clone, Debug)]
pub struct Pca {
    pub mean: Vec<f64>,
    pub components: Mat<f64>,
    pub variances: Vec<f64>,
}

/// Number of leading components whose cumulative share of `variances` reaches `fraction`.
pub fn components_for(variances: &[f64], fraction: f64) -> usize {
    let total: f64 = variances.iter().filter(|v| **v > 0.0).sum();
    if total <= 0.0 {
        return 0;
    }
    let mut acc = 0.0;
    for (i, v) in variances.iter().enumerate() {
        acc += v.max(0.0);
        if acc >= fraction * total {
            return i + 1;
        }
    }
    variances.len()
}

/// Symmetric eigendecomposition, sorted by decreasing eigenvalue.
pub fn sym_eig_desc(m: &Mat<f64>) -> (Vec<f64>, Mat<f64>) {
    let e = m.selfadjoint_eigendecomposition(Side::Lower);
    let s = e.s().column_vector();
    let n = m.nrows();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| s.read(b).partial_cmp(&s.read(a)).unwrap_or(std::cmp::Ordering::Equal));
    let vals = order.iter().map(|&i| s.read(i)).collect();
    let u = e.u();
    let vecs = Mat::from_fn(n, n, |r, c| u.read(r, order[c]));
    (vals, vecs)
}

/// PCA of the columns of `data` (`D × N`, one sample per column), keeping at most
/// `max_components` (and only components with positive variance).
pub fn pca_columns(data: &Mat<f64>, max_components: usize) -> Pca {
    let (d, n) = (data.nrows(), data.ncols());
    let mean: Vec<f64> = (0..d).map(|r| (0..n).map(|c| data.read(r, c)).sum::<f64>() / n.max(1) as f64).collect();
    let x = Mat::from_fn(d, n, |r, c| data.read(r, c) - mean[r]);
    let (components, variances) = thin_svd_gram(&x, max_components);
    let variances = variances.iter().map(|s2| s2 / (n.saturating_sub(1)).max(1) as f64).collect();
    Pca { mean, components, variances }
}

/// Thin SVD of a (centred) `D × N` matrix through its Gram matrix: left singular
/// vectors (`D × k`) and squared singular values.
pub fn thin_svd_gram(x: &Mat<f64>, max_components: usize) -> (Mat<f64>, Vec<f64>) {
    let g = x.transpose() * x;
    let (vals, vecs) = sym_eig_desc(&g);
    let top = vals.first().copied().unwrap_or(0.0);
    let k = vals.iter().take(max_components).take_while(|&&v| v > top * 1e-12 && v > 0.0).count();
    let v = vecs.subcols(0, k).to_owned();
    let mut u = x * &v;
    for c in 0..k {
        let inv = 1.0 / vals[c].sqrt();
        for r in 0..u.nrows() {
            u.write(r, c, u.read(r, c) * inv);
        }
    }
    (u, vals[..k].to_vec())
}

/// Parameters of Algorithm 1.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Algorithm1Params {
    /// Test-set size per outer iteration (paper: 1000).
    pub n: usize,
    /// Worst-fitted models added per inner iteration (paper: 25, plus their mirrors).
    pub m: usize,
    /// Cumulative explained variance kept (paper: 99.9 %).
    pub variance: f64,
    /// Convergence threshold (per-vertex RMS, metres); `None` = calibrated on the
    /// first outer iteration so that it converges in 4 inner iterations.
    pub thresh: Option<f64>,
    /// Safety cap on inner iterations.
    pub max_inner: usize,
    /// Working-basis size cap.
    pub max_working: usize,
    /// Augmented models sampled for the working basis.
    pub working_samples: usize,
    /// Outer iterations cap (`None` = until the whole dataset is sampled).
    pub max_outer: Option<usize>,
    pub seed: u64,
}

impl Default for Algorithm1Params {
    fn default() -> Self {
        Algorithm1Params {
            n: 1000,
            m: 25,
            variance: 0.999,
            thresh: None,
            max_inner: 10,
            max_working: 500,
            working_samples: 1200,
            max_outer: None,
            seed: 0,
        }
    }
}

/// Statistics of a run, recorded in the model metadata.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Algorithm1Stats {
    pub dataset: usize,
    pub working_dims: usize,
    pub working_energy: f64,
    pub thresh_m: f64,
    pub outer_iterations: usize,
    /// Inner iterations of each outer iteration.
    pub inner_iterations: Vec<usize>,
    pub final_set_size: usize,
    pub components: usize,
    /// Median error ξ (metres) at the last inner iteration of each outer one.
    pub xi_m: Vec<f64>,
}

/// The result: mean and orthonormal basis in the full space, σ per component.
#[derive(Clone, Debug)]
pub struct Algorithm1Result {
    pub mean: Vec<f64>,
    pub basis: Mat<f64>,
    pub sigma: Vec<f64>,
    pub stats: Algorithm1Stats,
}

/// A generator of the dataset: model `r` (flat, `D` long) and the index of its mirror.
pub trait Dataset: Sync {
    fn len(&self) -> usize;
    fn dim(&self) -> usize;
    fn model(&self, r: usize) -> Vec<f64>;
    fn mirror_of(&self, r: usize) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

struct Projected {
    y: Mat<f64>,
    perp2: Vec<f64>,
}

fn project(q: &Mat<f64>, mu0: &[f64], models: &[Vec<f64>]) -> Projected {
    let d = mu0.len();
    let b = models.len();
    let x = Mat::from_fn(d, b, |r, c| models[c][r] - mu0[r]);
    let y = q.transpose() * &x;
    let perp2 = (0..b)
        .map(|c| {
            let n2: f64 = (0..d).map(|r| x.read(r, c).powi(2)).sum();
            let p2: f64 = (0..y.nrows()).map(|k| y.read(k, c).powi(2)).sum();
            (n2 - p2).max(0.0)
        })
        .collect();
    Projected { y, perp2 }
}

/// Runs Algorithm 1. `initial` are the initial models (the source identities),
/// `progress` is called with (outer, outer_total).
pub fn algorithm1(
    data: &dyn Dataset,
    initial: &[Vec<f64>],
    params: &Algorithm1Params,
    progress: &mut dyn FnMut(usize, usize),
) -> Algorithm1Result {
    let d = data.dim();
    let nv = (d / 3).max(1) as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed ^ 0xA1_6011);
    // Working basis.
    let mu0: Vec<f64> =
        (0..d).map(|r| initial.iter().map(|x| x[r]).sum::<f64>() / initial.len().max(1) as f64).collect();
    let mut sample_idx: Vec<usize> = (0..data.len()).collect();
    sample_idx.shuffle(&mut rng);
    sample_idx.truncate(params.working_samples);
    let mut sample: Vec<Vec<f64>> = initial.to_vec();
    sample.extend(sample_idx.par_iter().map(|&r| data.model(r)).collect::<Vec<_>>());
    let xs = Mat::from_fn(d, sample.len(), |r, c| sample[c][r] - mu0[r]);
    let (q_all, s2) = thin_svd_gram(&xs, params.max_working.max(1));
    let total: f64 = {
        let mut t = 0.0;
        for c in 0..xs.ncols() {
            for r in 0..d {
                t += xs.read(r, c).powi(2);
            }
        }
        t
    };
    let kw = components_for(&s2, 0.99999).min(q_all.ncols()).max(1);
    let q = q_all.subcols(0, kw).to_owned();
    let energy = s2[..kw].iter().sum::<f64>() / total.max(1e-300);
    drop(xs);
    drop(sample);
    tracing::info!("Algorithm 1: working basis {kw} dims ({:.5} of the sample energy)", energy);

    // Model set S as running sums in working coordinates.
    let mut count = 0usize;
    let mut sum = vec![0.0; kw];
    let mut sum2 = Mat::<f64>::zeros(kw, kw);
    let add = |y: &[f64], count: &mut usize, sum: &mut [f64], sum2: &mut Mat<f64>| {
        *count += 1;
        for i in 0..kw {
            sum[i] += y[i];
        }
        for j in 0..kw {
            for i in j..kw {
                let v = sum2.read(i, j) + y[i] * y[j];
                sum2.write(i, j, v);
            }
        }
    };
    let init = project(&q, &mu0, initial);
    for c in 0..initial.len() {
        let y: Vec<f64> = (0..kw).map(|k| init.y.read(k, c)).collect();
        add(&y, &mut count, &mut sum, &mut sum2);
    }
    let pca = |count: usize, sum: &[f64], sum2: &Mat<f64>| -> (Vec<f64>, Mat<f64>, Vec<f64>) {
        let nf = count as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / nf).collect();
        let c = Mat::from_fn(kw, kw, |i, j| {
            let (a, b) = if i >= j { (i, j) } else { (j, i) };
            (sum2.read(a, b) - nf * mean[a] * mean[b]) / (nf - 1.0).max(1.0)
        });
        let (vals, vecs) = sym_eig_desc(&c);
        let k = components_for(&vals, params.variance).max(1);
        (mean, vecs.subcols(0, k).to_owned(), vals[..k].to_vec())
    };
    let fit_errors = |proj: &Projected, mean: &[f64], basis: &Mat<f64>| -> Vec<f64> {
        let b = proj.y.ncols();
        let yc = Mat::from_fn(kw, b, |i, c| proj.y.read(i, c) - mean[i]);
        let coef = basis.transpose() * &yc;
        (0..b)
            .map(|c| {
                let n2: f64 = (0..kw).map(|i| yc.read(i, c).powi(2)).sum();
                let p2: f64 = (0..coef.nrows()).map(|i| coef.read(i, c).powi(2)).sum();
                (((n2 - p2).max(0.0) + proj.perp2[c]) / nv).sqrt()
            })
            .collect()
    };

    let mut order: Vec<usize> = (0..data.len()).collect();
    order.shuffle(&mut rng);
    let outer_total = order.len().div_ceil(params.n.max(1));
    let outer_total = params.max_outer.map_or(outer_total, |m| m.min(outer_total));
    let mut stats =
        Algorithm1Stats { dataset: data.len(), working_dims: kw, working_energy: energy, ..Default::default() };
    let mut thresh = params.thresh;
    for (outer, chunk) in order.chunks(params.n.max(1)).take(outer_total).enumerate() {
        progress(outer, outer_total);
        let models: Vec<Vec<f64>> = chunk.par_iter().map(|&r| data.model(r)).collect();
        let proj = project(&q, &mu0, &models);
        drop(models);
        let mut xi;
        let mut k = 0;
        let mut calib = Vec::new();
        loop {
            let (mean, basis, _) = pca(count, &sum, &sum2);
            let errs = fit_errors(&proj, &mean, &basis);
            let mut idx: Vec<usize> = (0..errs.len()).collect();
            idx.sort_by(|&a, &b| errs[b].partial_cmp(&errs[a]).unwrap_or(std::cmp::Ordering::Equal));
            idx.truncate(params.m);
            let mut worst: Vec<f64> = idx.iter().map(|&i| errs[i]).collect();
            worst.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
            let med = if worst.is_empty() { 0.0 } else { worst[worst.len() / 2] };
            // Add the m worst and their mirrors.
            let mirrors: Vec<Vec<f64>> = idx.par_iter().map(|&i| data.model(data.mirror_of(chunk[i]))).collect();
            let mproj = project(&q, &mu0, &mirrors);
            for (j, &i) in idx.iter().enumerate() {
                let y: Vec<f64> = (0..kw).map(|t| proj.y.read(t, i)).collect();
                add(&y, &mut count, &mut sum, &mut sum2);
                let ym: Vec<f64> = (0..kw).map(|t| mproj.y.read(t, j)).collect();
                add(&ym, &mut count, &mut sum, &mut sum2);
            }
            xi = med;
            k += 1;
            calib.push(med);
            let th = match thresh {
                Some(t) => t,
                None if k >= 4 => {
                    // Calibrate: the first outer iteration converges at its 4th inner one.
                    let t = med * 1.0001;
                    thresh = Some(t);
                    t
                }
                None => f64::NEG_INFINITY,
            };
            if xi <= th || k >= params.max_inner {
                break;
            }
        }
        stats.inner_iterations.push(k);
        stats.xi_m.push(xi);
        if outer % 10 == 0 {
            tracing::info!(
                "Algorithm 1: outer {}/{}: {} inner, xi = {:.3} mm, |S| = {}",
                outer + 1,
                outer_total,
                k,
                xi * 1e3,
                count
            );
        }
    }
    stats.outer_iterations = stats.inner_iterations.len();
    stats.thresh_m = thresh.unwrap_or(0.0);
    stats.final_set_size = count;
    let (mean_y, basis_y, vals) = pca(count, &sum, &sum2);
    let mut mean = mu0.clone();
    let my = Mat::from_fn(kw, 1, |i, _| mean_y[i]);
    let qm = &q * &my;
    for r in 0..d {
        mean[r] += qm.read(r, 0);
    }
    let basis = &q * &basis_y;
    stats.components = basis.ncols();
    Algorithm1Result { mean, basis, sigma: vals.iter().map(|v| v.max(0.0).sqrt()).collect(), stats }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn pca_recovers_a_plane() {
        // Samples on a 2-D subspace of R^5.
        let data = Mat::from_fn(5, 50, |r, c| {
            let a = (c as f64 * 0.37).sin();
            let b = (c as f64 * 1.91).cos();
            match r {
                0 => a,
                1 => b,
                2 => a + b,
                _ => 0.0,
            }
        });
        let p = pca_columns(&data, 5);
        assert_eq!(components_for(&p.variances, 0.999999), 2);
        let u = &p.components;
        let g = u.transpose() * u;
        for i in 0..g.nrows() {
            assert!((g.read(i, i) - 1.0).abs() < 1e-9);
        }
    }
}
