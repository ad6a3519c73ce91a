//! The paper's data augmentation (§5.3), generated from recipes so that the
//! > 100,000 augmented models are never all in memory.
//!
//! A recipe index `r` in `0..count()` names one model: pair `r / 2` draws (with
//! `ChaCha8Rng` seeded from `(seed, r / 2)`) a base identity (`(r / 2) mod N`, so
//! every identity gets the same number of variants), donors for the nose, mouth
//! and eye regions, a pitch perturbation U(±1°) about each of the nose and mouth
//! region pivots (eyes without), a rigid perturbation (yaw/pitch/roll U(±1°) about
//! the head-frame origin, translation U(±1 %) of the head's extent along each axis,
//! scale U(±1 %)); odd `r` is the mirror image (through `hm08.mirror`) of `r − 1`.
//!
//! Region replacement blends the donor's region, rotated about its pivot (the
//! mask-weighted centroid) and moved onto the receiver's pivot, with smooth mask
//! weights: `x ← x + w ⊙ (R(d − c_d) + c_x − x)`, in the order nose, mouth, eyes.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Smooth per-vertex weights of the three replacement regions (coarse head).
#[derive(Clone, Debug, Default)]
pub struct ReplacementMasks {
    pub nose: Vec<f64>,
    pub mouth: Vec<f64>,
    pub eyes: Vec<f64>,
}

/// One augmented model's recipe.
#[derive(Clone, Debug, PartialEq)]
pub struct Recipe {
    pub base: usize,
    pub nose: usize,
    pub nose_pitch_deg: f64,
    pub mouth: usize,
    pub mouth_pitch_deg: f64,
    pub eyes: usize,
    /// Yaw (Y), pitch (X), roll (Z) in degrees.
    pub rotation_deg: [f64; 3],
    /// Fractions of the head extent along x, y, z.
    pub translation_frac: [f64; 3],
    pub scale: f64,
    pub mirror: bool,
}

/// Generates augmented models of a source population.
#[derive(Clone, Debug)]
pub struct Augmenter<'a> {
    /// Source identities, flat `3n` (metres, head frame).
    pub identities: &'a [Vec<f64>],
    pub masks: &'a ReplacementMasks,
    /// Head-local mirror vertex of each vertex.
    pub mirror: &'a [u32],
    /// Variants per identity (a multiple of 2: mirrors included).
    pub variants: usize,
    pub seed: u64,
    /// Head extent (metres) along x, y, z, for the translation perturbation.
    pub extent: [f64; 3],
}

fn rot_x(deg: f64) -> [[f64; 3]; 3] {
    let (s, c) = deg.to_radians().sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}
fn rot_y(deg: f64) -> [[f64; 3]; 3] {
    let (s, c) = deg.to_radians().sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}
fn rot_z(deg: f64) -> [[f64; 3]; 3] {
    let (s, c) = deg.to_radians().sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}
fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}
fn apply(r: &[[f64; 3]; 3], p: [f64; 3]) -> [f64; 3] {
    [
        r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2],
        r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2],
        r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2],
    ]
}

fn pivot(x: &[f64], w: &[f64]) -> [f64; 3] {
    let mut c = [0.0; 3];
    let mut s = 0.0;
    for (i, &wi) in w.iter().enumerate() {
        if wi > 0.0 {
            for a in 0..3 {
                c[a] += wi * x[3 * i + a];
            }
            s += wi;
        }
    }
    if s > 0.0 {
        for v in &mut c {
            *v /= s;
        }
    }
    c
}

/// `x ← x + w ⊙ (R(d − c_d) + c_x − x)`.
fn replace_region(x: &mut [f64], donor: &[f64], w: &[f64], pitch_deg: f64) {
    let cx = pivot(x, w);
    let cd = pivot(donor, w);
    let r = rot_x(pitch_deg);
    for (i, &wi) in w.iter().enumerate() {
        if wi <= 0.0 {
            continue;
        }
        let d = [donor[3 * i] - cd[0], donor[3 * i + 1] - cd[1], donor[3 * i + 2] - cd[2]];
        let q = apply(&r, d);
        for a in 0..3 {
            let target = q[a] + cx[a];
            x[3 * i + a] += wi * (target - x[3 * i + a]);
        }
    }
}

impl Augmenter<'_> {
    /// Number of augmented models (recipes).
    pub fn count(&self) -> usize {
        self.identities.len() * self.variants
    }

    /// The recipe of model `r`.
    pub fn recipe(&self, r: usize) -> Recipe {
        let pair = r / 2;
        let n = self.identities.len();
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ (pair as u64).wrapping_mul(0xA076_1D64_78BD_642F) ^ 0xA06);
        let mut u = |lim: f64| rng.gen_range(-lim..=lim);
        let nose_pitch_deg = u(1.0);
        let mouth_pitch_deg = u(1.0);
        let rotation_deg = [u(1.0), u(1.0), u(1.0)];
        let translation_frac = [u(0.01), u(0.01), u(0.01)];
        let scale = 1.0 + u(0.01);
        let nose = rng.gen_range(0..n);
        let mouth = rng.gen_range(0..n);
        let eyes = rng.gen_range(0..n);
        Recipe {
            base: pair % n,
            nose,
            nose_pitch_deg,
            mouth,
            mouth_pitch_deg,
            eyes,
            rotation_deg,
            translation_frac,
            scale,
            mirror: r % 2 == 1,
        }
    }

    /// The model of recipe `r`, flat `3n`.
    pub fn generate(&self, r: usize) -> Vec<f64> {
        let rc = self.recipe(r);
        let mut x = self.identities[rc.base].clone();
        replace_region(&mut x, &self.identities[rc.nose], &self.masks.nose, rc.nose_pitch_deg);
        replace_region(&mut x, &self.identities[rc.mouth], &self.masks.mouth, rc.mouth_pitch_deg);
        replace_region(&mut x, &self.identities[rc.eyes], &self.masks.eyes, 0.0);
        let rot = mul(&rot_y(rc.rotation_deg[0]), &mul(&rot_x(rc.rotation_deg[1]), &rot_z(rc.rotation_deg[2])));
        let t = [
            rc.translation_frac[0] * self.extent[0],
            rc.translation_frac[1] * self.extent[1],
            rc.translation_frac[2] * self.extent[2],
        ];
        for p in x.chunks_exact_mut(3) {
            let q = apply(&rot, [p[0], p[1], p[2]]);
            for a in 0..3 {
                p[a] = q[a] * rc.scale + t[a];
            }
        }
        if rc.mirror {
            mirror_flat(&x, self.mirror)
        } else {
            x
        }
    }
}

/// The mirror image of a flat shape: vertex i takes vertex `mirror[i]` with x negated.
pub fn mirror_flat(x: &[f64], mirror: &[u32]) -> Vec<f64> {
    let mut y = vec![0.0; x.len()];
    for (i, &m) in mirror.iter().enumerate() {
        let m = m as usize;
        y[3 * i] = -x[3 * m];
        y[3 * i + 1] = x[3 * m + 1];
        y[3 * i + 2] = x[3 * m + 2];
    }
    y
}

/// Smooths a 0/1 core mask into soft borders `rings` edge-rings wide: a vertex `d`
/// rings (breadth-first graph distance) outside the core gets `smoothstep(1 − d/(rings+1))`,
/// the core stays 1. A wide, monotone ramp keeps region replacement from creasing
/// the surface where donor and receiver differ (a few rings of neighbour averaging
/// left visible folds on the cheeks at 1σ).
pub fn soften_mask(core: &[bool], neighbours: &[Vec<u32>], rings: usize) -> Vec<f64> {
    let n = core.len();
    let mut dist = vec![usize::MAX; n];
    let mut frontier: Vec<usize> = (0..n).filter(|&i| core[i]).collect();
    for &i in &frontier {
        dist[i] = 0;
    }
    for d in 1..=rings {
        let mut next = Vec::new();
        for &i in &frontier {
            for &j in neighbours.get(i).map(|v| v.as_slice()).unwrap_or(&[]) {
                let j = j as usize;
                if j < n && dist[j] == usize::MAX {
                    dist[j] = d;
                    next.push(j);
                }
            }
        }
        frontier = next;
    }
    dist.iter()
        .map(|&d| {
            if d == usize::MAX {
                0.0
            } else {
                let v = 1.0 - d as f64 / (rings + 1) as f64;
                v * v * (3.0 - 2.0 * v)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn soft_mask_ramps_monotonically_over_the_given_rings() {
        // A path 0-1-2-...-7 with the core at vertex 0.
        let nb: Vec<Vec<u32>> =
            (0..8u32).map(|i| [i.checked_sub(1), (i < 7).then_some(i + 1)].into_iter().flatten().collect()).collect();
        let mut core = vec![false; 8];
        core[0] = true;
        let w = soften_mask(&core, &nb, 3);
        assert_eq!(w[0], 1.0);
        assert!(w[1] > w[2] && w[2] > w[3] && w[3] > 0.0, "{w:?}");
        assert!(w[4..].iter().all(|&v| v == 0.0), "{w:?}");
        // smoothstep(1 - 2/4) = 0.5 exactly.
        assert!((w[2] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn recipes_are_deterministic_and_mirror_pairs() {
        let ids: Vec<Vec<f64>> = (0..4).map(|i| vec![0.01 * i as f64, 0.0, 0.1, -0.01 * i as f64, 0.0, 0.1]).collect();
        let masks = ReplacementMasks { nose: vec![1.0, 1.0], mouth: vec![0.0, 0.0], eyes: vec![0.0, 0.0] };
        let mirror = [1u32, 0];
        let a = Augmenter { identities: &ids, masks: &masks, mirror: &mirror, variants: 4, seed: 3, extent: [0.2; 3] };
        assert_eq!(a.count(), 16);
        assert_eq!(a.generate(5), a.generate(5));
        let r4 = a.generate(4);
        let r5 = a.generate(5);
        assert_eq!(mirror_flat(&r4, &mirror), r5);
        let rc = a.recipe(7);
        assert!(rc.nose_pitch_deg.abs() <= 1.0 && (rc.scale - 1.0).abs() <= 0.01);
    }
}
