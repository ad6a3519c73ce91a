//! The optimisation's per-iteration basis products on the default model (issue 10's
//! speed target): shape `μ + U diag(σ) α` and the per-vertex albedo at the vertices
//! the views can see, and their pull-backs `diag(σ) Uᵀ g`, each timed over 200 runs.
//! `cargo bench -p hifihead-fit --bench basis`. Needs the default model
//! (`hifihead setup`); says so and stops without it.
#![allow(clippy::unwrap_used)]

use std::hint::black_box;
use std::time::Instant;

use hifihead_assets::AssetStore;
use hifihead_fit::optimize::{front_part, shape_pull_back, shape_subset, VertexAlbedo};
use hifihead_morph::MorphableModel;

fn time(name: &str, runs: usize, mut f: impl FnMut()) {
    f();
    let t = Instant::now();
    for _ in 0..runs {
        f();
    }
    println!("{name:<28} {:>8.3} ms", t.elapsed().as_secs_f64() * 1e3 / runs as f64);
}

fn main() {
    let store = AssetStore::open(None).unwrap();
    let path = hifihead_builder::default_model_path(&store);
    if !path.is_file() {
        eprintln!("basis bench: no default model at {} (run `hifihead setup`)", path.display());
        return;
    }
    let model = MorphableModel::load(&path).unwrap();
    counts(&model);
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
    time("shape_subset", 200, || shape_subset(&model, &alpha, &front, black_box(&mut shape)));
    time("albedo eval_at", 200, || {
        black_box(valb.eval_at(&beta, &front));
    });
    time("shape_pull_back", 200, || {
        black_box(shape_pull_back(&model, k, &gx, &front));
    });
    time("albedo pull_back", 200, || {
        black_box(valb.pull_back(&ga, &slope));
    });
}
#[allow(dead_code)]
fn counts(model: &MorphableModel) {
    let n = model.vertex_count();
    for name in ["face", "intermediate", "overlap", "back_head", "eyes", "nose", "mouth"] {
        if let Some(m) = model.regions.get(name) {
            println!("{name}: {}", m.weights.iter().filter(|&&w| w > 0.5).count());
        }
    }
    let _ = n;
}
