//! The optimisation's copy of a linear basis: the rows of the vertices it evaluates, σ
//! folded in, stored as bfloat16.
//!
//! Every iteration reads the shape basis twice (`μ + U diag(σ) α` before rendering,
//! `diag(σ) Uᵀ g` after) and the albedo basis twice: 14 k front vertices × 3 × (175 +
//! 63) components, 40 MB in f32. That does not stay in cache beside the renderer and
//! the descriptor, so the products run at memory speed (measured in the loop: 2–3 × the
//! time of the same products on a warm cache). Half the bytes is half the time.
//!
//! bfloat16 keeps f32's exponent and 8 bits of mantissa: each stored number is within
//! 2⁻⁸ (0.4 %) of its f32 value (0.2 % rms), and its conversion back is a shift
//! (portable, no CPU feature needed). The errors of the 175 terms are independent, so
//! a 1 cm displacement is off by about 20–40 µm (the fit's error is 600–900 µm), and
//! an albedo by about a step of 8-bit sRGB. The optimisation only steers with these numbers: the result's
//! shape and albedo are evaluated from the model's f32 bases.

use rayon::prelude::*;

pub use hifihead_core::dot::{bf16_from_f32, dot_bf16, f32_from_bf16};

/// Three rows (x, y, z or r, g, b) of `k` bfloat16 numbers per vertex, for the
/// vertices `vertices` only, each row already multiplied by σ.
#[derive(Clone, Debug)]
pub struct CompactBasis {
    /// The vertices held, in the order of `rows`.
    pub vertices: Vec<u32>,
    /// Components per row.
    pub k: usize,
    /// `vertices.len() × 3 × k`.
    rows: Vec<u16>,
}

/// Vertices per parallel task of [`CompactBasis::pull_back`].
const CHUNK: usize = 256;

impl CompactBasis {
    /// From `value(v, axis, q)`: component `q` of vertex `v`'s row `axis`, σ-scaled.
    pub fn new(vertices: &[u32], k: usize, value: impl Fn(usize, usize, usize) -> f32 + Sync) -> Self {
        let mut rows = vec![0u16; vertices.len() * 3 * k];
        if k > 0 {
            rows.par_chunks_mut(3 * k).zip(vertices.par_iter()).for_each(|(out, &v)| {
                for a in 0..3 {
                    for q in 0..k {
                        out[a * k + q] = bf16_from_f32(value(v as usize, a, q));
                    }
                }
            });
        }
        CompactBasis { vertices: vertices.to_vec(), k, rows }
    }

    /// The shape basis of `model` (first `k` components, times σ) at `vertices`.
    pub fn shape(model: &hifihead_morph::MorphableModel, k: usize, vertices: &[u32]) -> Self {
        let kk = model.shape_components();
        let sigma = &model.shape.sigma;
        Self::new(vertices, k.min(kk), |v, a, q| model.shape.vertex_rows(v)[a * kk + q] * sigma[q])
    }

    /// `out[v][a] = base[v][a] + Σ_q U_vaq c_q` for the held vertices, in their order.
    pub fn eval(&self, base: &[[f32; 3]], coeff: &[f64]) -> Vec<[f32; 3]> {
        let k = self.k.min(coeff.len());
        let c: Vec<f32> = coeff[..k].iter().map(|&x| x as f32).collect();
        self.rows
            .par_chunks(3 * self.k.max(1))
            .zip(self.vertices.par_iter())
            .map(|(r, &v)| {
                let mut p = base[v as usize];
                for a in 0..3 {
                    p[a] += dot_bf16(&r[a * self.k..a * self.k + k], &c);
                }
                p
            })
            .collect()
    }

    /// `dL/dc_q = Σ_v Σ_a U_vaq g[v][a]` over the held vertices (rows where `g` is zero
    /// are skipped); `g` is indexed by vertex.
    pub fn pull_back(&self, g: impl Fn(usize) -> [f32; 3] + Sync) -> Vec<f64> {
        let k = self.k;
        let n = self.vertices.len();
        (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|ci| {
                let mut acc = vec![0.0f32; k];
                for i in ci * CHUNK..((ci + 1) * CHUNK).min(n) {
                    let gv = g(self.vertices[i] as usize);
                    for a in 0..3 {
                        if gv[a] == 0.0 {
                            continue;
                        }
                        let r = &self.rows[(3 * i + a) * k..(3 * i + a + 1) * k];
                        for (o, &h) in acc.iter_mut().zip(r) {
                            *o += f32_from_bf16(h) * gv[a];
                        }
                    }
                }
                acc.into_iter().map(f64::from).collect::<Vec<f64>>()
            })
            .reduce(
                || vec![0.0; k],
                |mut a, b| {
                    a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                    a
                },
            )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bf16_rounds_to_nearest_within_its_precision() {
        for x in [0.0f32, 1.0, -1.0, 2.9, 1e-6, -2.5e-3, 123456.0, f32::MIN_POSITIVE] {
            let y = f32_from_bf16(bf16_from_f32(x));
            assert!((y - x).abs() <= x.abs() * 2f32.powi(-8), "{x} -> {y}");
        }
        // Ties go to the even mantissa.
        let tie = f32::from_bits(0x3f80_8000); // 1 + 2⁻⁸: halfway between two bf16
        assert_eq!(bf16_from_f32(tie), 0x3f80);
        assert!(f32_from_bf16(bf16_from_f32(f32::NAN)).is_nan());
        assert_eq!(f32_from_bf16(bf16_from_f32(f32::INFINITY)), f32::INFINITY);
    }

    /// Rows of a small random basis: `eval` and `pull_back` agree with the same
    /// products in f64 to bfloat16's precision, and `pull_back` is `eval`'s transpose.
    #[test]
    fn products_match_f64_and_are_transposes() {
        let (n, k) = (300usize, 37usize);
        let mut rng = hifihead_core::rng::SplitMix64::new(5);
        let mut uni = move || (rng.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0;
        let full: Vec<f32> = (0..n * 3 * k).map(|_| uni() as f32 * 1e-3).collect();
        let vertices: Vec<u32> = (0..n as u32).filter(|v| v % 3 != 1).collect();
        let b = CompactBasis::new(&vertices, k, |v, a, q| full[(3 * v + a) * k + q]);
        let c: Vec<f64> = (0..k).map(|_| uni()).collect();
        let base = vec![[0.5f32; 3]; n];
        let got = b.eval(&base, &c);
        let mut worst = 0.0f64;
        for (i, &v) in vertices.iter().enumerate() {
            for a in 0..3 {
                let row = &full[(3 * v as usize + a) * k..(3 * v as usize + a + 1) * k];
                let want = 0.5 + row.iter().zip(&c).map(|(&u, &x)| u as f64 * x).sum::<f64>();
                let scale: f64 = row.iter().zip(&c).map(|(&u, &x)| (u as f64 * x).abs()).sum();
                worst = worst.max((got[i][a] as f64 - want).abs() / scale.max(1e-12));
            }
        }
        assert!(worst < 4e-3, "relative error {worst}");
        // ⟨g, U c⟩ = ⟨Uᵀ g, c⟩ with the same stored numbers.
        let g: Vec<[f32; 3]> = (0..n).map(|_| [uni() as f32, uni() as f32, 0.0]).collect();
        let gt = b.pull_back(|v| g[v]);
        let lhs: f64 = vertices
            .iter()
            .enumerate()
            .map(|(i, &v)| (0..3).map(|a| (got[i][a] as f64 - 0.5) * g[v as usize][a] as f64).sum::<f64>())
            .sum();
        let rhs: f64 = gt.iter().zip(&c).map(|(x, y)| x * y).sum();
        assert!((lhs - rhs).abs() < 1e-4 * lhs.abs().max(1.0), "{lhs} vs {rhs}");
        // Vertices not held contribute nothing.
        let only_absent = b.pull_back(|v| if v % 3 == 1 { [1.0; 3] } else { [0.0; 3] });
        assert!(only_absent.iter().all(|&x| x == 0.0));
    }
}
