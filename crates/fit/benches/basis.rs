//! The optimisation's per-iteration basis products on the default model (issue 10's
//! speed target): shape `μ + U diag(σ) α` and the per-vertex albedo at the vertices
//! the views can see, and their pull-backs `diag(σ) Uᵀ g`, each timed over 200 runs:
//! the f32 products on the model's own bases (the baseline, as the optimisation ran
//! them before) beside the bfloat16 copies it uses now (`hifihead_fit::basis`), then
//! the same pairs again with the caches flushed before each run (as inside the loop,
//! where the renderer and the descriptor run between the products).
//! `cargo bench -p hifihead-fit --bench basis`. Needs the default model
//! (`hifihead setup`); says so and stops without it.
#![allow(clippy::unwrap_used)]

use std::hint::black_box;
use std::time::Instant;

use hifihead_assets::AssetStore;
use hifihead_core::dot::dot_f32;
use hifihead_fit::basis::CompactBasis;
use hifihead_fit::optimize::{front_part, VertexAlbedo};
use hifihead_morph::MorphableModel;
use rayon::prelude::*;

fn time(_name: &str, runs: usize, flush: bool, mut f: impl FnMut()) -> f64 {
    let mut junk = if flush { vec![1u8; 64 << 20] } else { Vec::new() };
    f();
    let mut total = 0.0;
    for r in 0..runs {
        if flush {
            // Touch 64 MiB so the bases are evicted, as between the loop's products.
            junk.iter_mut().step_by(64).for_each(|b| *b = b.wrapping_add(r as u8));
            black_box(&junk);
        }
        let t = Instant::now();
        f();
        total += t.elapsed().as_secs_f64();
    }
    total * 1e3 / runs as f64
}

/// Baseline: `μ + U diag(σ) α` at `which` from the model's f32 basis.
fn shape_subset(model: &MorphableModel, alpha: &[f64], which: &[u32], out: &mut [[f32; 3]]) {
    let kk = model.shape_components();
    let k = alpha.len().min(kk);
    let w: Vec<f32> = (0..k).map(|q| (alpha[q] * model.shape.sigma[q] as f64) as f32).collect();
    let vals: Vec<[f32; 3]> = which
        .par_iter()
        .map(|&v| {
            let mut p = model.mean[v as usize];
            let rows = model.shape.vertex_rows(v as usize);
            for a in 0..3 {
                p[a] += dot_f32(&rows[a * kk..a * kk + k], &w);
            }
            p
        })
        .collect();
    for (&v, p) in which.iter().zip(vals) {
        out[v as usize] = p;
    }
}

/// Baseline: `diag(σ) Uᵀ g` over `which` from the model's f32 basis, f64 sums.
fn shape_pull_back(model: &MorphableModel, k: usize, g: &[[f64; 3]], which: &[u32]) -> Vec<f64> {
    let kk = model.shape_components();
    let k = k.min(kk);
    let mut out = which
        .par_chunks(which.len().div_ceil(64).max(1))
        .map(|chunk| {
            let mut acc = vec![0.0f64; k];
            for &v in chunk {
                if g[v as usize] == [0.0; 3] {
                    continue;
                }
                let rows = model.shape.vertex_rows(v as usize);
                for a in 0..3 {
                    for q in 0..k {
                        acc[q] += rows[a * kk + q] as f64 * g[v as usize][a];
                    }
                }
            }
            acc
        })
        .reduce(|| vec![0.0; k], |a, b| a.iter().zip(&b).map(|(x, y)| x + y).collect());
    out.iter_mut().enumerate().for_each(|(q, o)| *o *= model.shape.sigma[q] as f64);
    out
}

/// Baseline: dL/dβ from the f32 per-vertex albedo basis, f64 sums.
fn albedo_pull_back(valb: &VertexAlbedo, g: &[[f32; 3]], slope: &[[f32; 3]]) -> Vec<f64> {
    let k = valb.k;
    (0..g.len())
        .collect::<Vec<_>>()
        .par_chunks(g.len().div_ceil(64).max(1))
        .map(|chunk| {
            let mut acc = vec![0.0f64; k];
            for &v in chunk {
                for c in 0..3 {
                    let gv = g[v][c] * slope[v][c];
                    if gv != 0.0 {
                        let row = &valb.basis[(3 * v + c) * k..(3 * v + c + 1) * k];
                        acc.iter_mut().zip(row).for_each(|(a, &r)| *a += (r * gv) as f64);
                    }
                }
            }
            acc
        })
        .reduce(|| vec![0.0; k], |a, b| a.iter().zip(&b).map(|(x, y)| x + y).collect())
}

fn main() {
    let store = AssetStore::open(None).unwrap();
    let path = hifihead_builder::default_model_path(&store);
    if !path.is_file() {
        eprintln!("basis bench: no default model at {} (run `hifihead setup`)", path.display());
        return;
    }
    let model = MorphableModel::load(&path).unwrap();
    let valb = VertexAlbedo::from_model(&model).unwrap();
    let (front, _) = front_part(&model);
    let n = model.vertex_count();
    let k = model.shape_components();
    println!(
        "{} vertices, {} in front; {} shape, {} albedo components; {} threads",
        n,
        front.len(),
        k,
        valb.k,
        rayon::current_num_threads()
    );
    let alpha: Vec<f64> = (0..k).map(|q| ((q as f64) * 0.37).sin()).collect();
    let beta: Vec<f64> = (0..valb.k).map(|q| ((q as f64) * 0.21).cos() * 0.5).collect();
    let mut shape = model.mean.to_vec();
    // A gradient on the face region, as the views produce.
    let face = model.regions.get("face").map(|m| m.weights.clone()).unwrap_or_else(|| vec![1.0; n]);
    let gx: Vec<[f64; 3]> =
        (0..n).map(|v| if face[v] > 0.5 { [1e-3 * (v as f64).sin(), 2e-3, -1e-3] } else { [0.0; 3] }).collect();
    let ga: Vec<[f32; 3]> = gx.iter().map(|g| g.map(|x| x as f32)).collect();
    let (_, slope) = valb.eval_at(&beta, &front);
    let cs = CompactBasis::shape(&model, k, &front);
    let ca = valb.compact(&front);
    println!("| product | flushed | f32 (ms) | bf16 (ms) | ratio |\n|---|---|---|---|---|");
    for flush in [false, true] {
        let row = |name: &str, a: f64, b: f64| println!("| {name} | {flush} | {a:.3} | {b:.3} | {:.2} |", a / b);
        let a = time("shape", 100, flush, || shape_subset(&model, &alpha, &front, black_box(&mut shape)));
        let b = time("shape", 100, flush, || {
            black_box(cs.eval(&model.mean, &alpha));
        });
        row("shape", a, b);
        let a = time("albedo", 100, flush, || {
            black_box(valb.eval_at(&beta, &front));
        });
        let b = time("albedo", 100, flush, || {
            black_box(valb.eval_compact(&ca, &beta));
        });
        row("albedo (with sRGB decode)", a, b);
        let a = time("shape pull-back", 100, flush, || {
            black_box(shape_pull_back(&model, k, &gx, &front));
        });
        let b = time("shape pull-back", 100, flush, || {
            black_box(cs.pull_back(|v| gx[v].map(|x| x as f32)));
        });
        row("shape pull-back", a, b);
        let a = time("albedo pull-back", 100, flush, || {
            black_box(albedo_pull_back(&valb, &ga, &slope));
        });
        let b = time("albedo pull-back", 100, flush, || {
            black_box(ca.pull_back(|v| [0, 1, 2].map(|c| ga[v][c] * slope[v][c])));
        });
        row("albedo pull-back", a, b);
    }
}
