//! The detail layer on a 2048² map: the procedural layer (pores, wrinkles → normal map
//! and albedo modulation; the baseline) against the two refinement networks of paper
//! §6.3 run in tiles on every texel (the worst case: a layout that fills the square).
//! The networks here have fresh, **untrained** weights — their time does not depend on
//! the weights' values. Goal (issue 11): ≤ 2 s on the 2-core machine.
//!
//! Also one training step of both networks on a 256² crop.
//!
//! `cargo bench -p hifihead-texture --bench detail`

use criterion::{criterion_group, criterion_main, Criterion};
use hifihead_core::Image;
use hifihead_face::nn::{Tensor, Threads};
use hifihead_texture::detail::{self, DetailOptions};
use hifihead_texture::detail_net::dataset::Sample;
use hifihead_texture::detail_net::net::{Generator, GeneratorConfig};
use hifihead_texture::detail_net::{DetailNetworks, RefineOptions, TrainOptions, Trainer};

const SIDE: usize = 2048;

fn maps() -> (Image<f32>, Image<f32>) {
    let mut a = Image::new(SIDE, SIDE, 3, 0.0f32);
    for (k, v) in a.data_mut().iter_mut().enumerate() {
        *v = 0.2 + 0.4 * (((k * 7919) % 1000) as f32 / 1000.0);
    }
    (a, detail::flat_normal_map(SIDE))
}

fn bench(c: &mut Criterion) {
    let (albedo, normal) = maps();
    let skin = Image::new(SIDE, SIDE, 1, 1.0f32);
    let opts = DetailOptions::default();
    let mut g = c.benchmark_group("detail_2048");
    g.sample_size(10);
    g.bench_function("procedural (baseline)", |b| {
        b.iter(|| {
            let mut a = albedo.clone();
            let h = detail::height_field(SIDE, &skin, true, &opts);
            detail::modulate_albedo(&mut a, &h, opts.albedo_strength);
            detail::normal_map(&h, opts.normal_strength)
        })
    });
    let widths = TrainOptions::default().widths;
    let nets = DetailNetworks {
        albedo: Generator::new(GeneratorConfig { in_channels: 3, residual_from: 0, widths }, 1),
        normal: Generator::new(GeneratorConfig { in_channels: 6, residual_from: 3, widths }, 2),
        steps: 0,
        dataset: "untrained (bench)".into(),
        path: None,
    };
    g.bench_function("networks, every tile (untrained weights)", |b| {
        b.iter(|| nets.refine(&albedo, &normal, None, &RefineOptions::default()).map(|r| r.tiles_run))
    });
    g.finish();
    // One training step of both networks (D then G each, the paper's losses) on a 256²
    // crop: the cost of `hifihead train-detail` per step.
    let side = 256;
    let t = |seed: usize| {
        let mut x = Tensor::zeros(3, side, side);
        x.data.iter_mut().enumerate().for_each(|(k, v)| *v = (((k + seed) * 7919) % 1000) as f32 / 1000.0 - 0.5);
        x
    };
    let sample = Sample {
        fitted_albedo: t(1),
        fitted_normal: t(2),
        albedo: t(3),
        normal: t(4),
        mask: Tensor { c: 1, h: side, w: side, data: vec![1.0; side * side] },
        regions: None,
    };
    let mut trainer = Trainer::new(TrainOptions::default());
    let mut g = c.benchmark_group("train_step_256");
    g.sample_size(10);
    g.bench_function("both networks, 2 threads", |b| {
        b.iter(|| trainer.step_on(&sample, Threads::Rayon(0)).map(|s| s.step))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
