//! The augmented and plain shape bases of a population: one code path for the
//! default model and for `model build --meshes`.

use std::time::Instant;

use faer::Mat;
use hifihead_morph::pca::{algorithm1, pca_columns, Algorithm1Params, Dataset};
use hifihead_morph::{MorphError, Result, ShapeBasis};

use crate::augment::{Augmenter, ReplacementMasks};

struct AugData<'a> {
    aug: Augmenter<'a>,
    dim: usize,
}

impl Dataset for AugData<'_> {
    fn len(&self) -> usize {
        self.aug.count()
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn model(&self, r: usize) -> Vec<f64> {
        self.aug.generate(r)
    }
    fn mirror_of(&self, r: usize) -> usize {
        r ^ 1
    }
}

/// The augmented and plain bases of a population (coarse or any vertex set),
/// with the same code path for the default model and `model build --meshes`.
#[derive(Debug)]
pub struct PopulationBases {
    pub mean: Vec<f64>,
    /// Augmented (Algorithm 1) or plain when augmentation is off.
    pub basis: Mat<f64>,
    pub sigma: Vec<f64>,
    pub plain_mean: Vec<f64>,
    pub plain_basis: Mat<f64>,
    pub plain_sigma: Vec<f64>,
    pub stats: serde_json::Value,
}

/// Builds bases from `identities` (flat, one per identity) with mirror map `mirror`
/// and optional replacement masks (augmentation when `Some`).
pub fn population_bases(
    identities: &[Vec<f64>],
    mirror: &[u32],
    masks: Option<&ReplacementMasks>,
    variants: usize,
    params: &Algorithm1Params,
) -> Result<PopulationBases> {
    let n = identities.len();
    if n < 2 {
        return Err(MorphError::Invalid(format!("need at least 2 identities, got {n}")));
    }
    let d = identities[0].len();
    if identities.iter().any(|x| x.len() != d) {
        return Err(MorphError::Invalid("identities differ in vertex count".into()));
    }
    let data = Mat::from_fn(d, n, |r, c| identities[c][r]);
    let plain = pca_columns(&data, n - 1);
    drop(data);
    let plain_sigma: Vec<f64> = plain.variances.iter().map(|v| v.max(0.0).sqrt()).collect();
    let Some(masks) = masks else {
        return Ok(PopulationBases {
            mean: plain.mean.clone(),
            basis: plain.components.clone(),
            sigma: plain_sigma.clone(),
            plain_mean: plain.mean,
            plain_basis: plain.components,
            plain_sigma,
            stats: serde_json::json!({"augmented": false}),
        });
    };
    // Extent for the translation perturbation.
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in plain.mean.chunks_exact(3) {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let extent = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    let aug = Augmenter { identities, masks, mirror, variants, seed: params.seed, extent };
    let ds = AugData { aug, dim: d };
    let t0 = Instant::now();
    let mut last = Instant::now();
    let res = algorithm1(&ds, identities, params, &mut |o, total| {
        if last.elapsed().as_secs_f64() > 5.0 || o == 0 {
            tracing::info!("Algorithm 1: outer iteration {}/{} ({:.0} s)", o + 1, total, t0.elapsed().as_secs_f64());
            last = Instant::now();
        }
    });
    let stats = serde_json::json!({
        "augmented": true,
        "dataset_models": ds.len(),
        "variants_per_identity": variants,
        "algorithm1": params,
        "run": res.stats,
    });
    Ok(PopulationBases {
        mean: res.mean,
        basis: res.basis,
        sigma: res.sigma,
        plain_mean: plain.mean,
        plain_basis: plain.components,
        plain_sigma,
        stats,
    })
}

/// Maps an orthonormal coarse basis (columns) with σ through a linear map `f`
/// (e.g. subdivision) into a [`ShapeBasis`].
pub fn map_basis(
    basis: &Mat<f64>,
    sigma: &[f64],
    rows: usize,
    f: &(dyn Fn(&[f64]) -> Vec<f64> + Sync),
) -> Result<ShapeBasis> {
    use rayon::prelude::*;
    let comps: Vec<Vec<f32>> = (0..basis.ncols())
        .into_par_iter()
        .map(|c| {
            let col: Vec<f64> = (0..basis.nrows()).map(|r| basis.read(r, c) * sigma[c]).collect();
            f(&col).iter().map(|&v| v as f32).collect()
        })
        .collect();
    let refs: Vec<&[f32]> = comps.iter().map(|c| c.as_slice()).collect();
    ShapeBasis::from_scaled_components(rows, &refs)
}

pub(crate) fn to_f32_positions(flat: &[f64]) -> Vec<[f32; 3]> {
    flat.chunks_exact(3).map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect()
}
