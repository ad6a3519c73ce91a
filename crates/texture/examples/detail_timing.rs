//! Wall and CPU time of the detail layer on a 2048² map pair: the procedural layer
//! (baseline) and the two refinement networks on every tile (fresh, **untrained**
//! weights: the time does not depend on them). On a shared machine the wall time
//! depends on the neighbours; the process's CPU time divided by the cores it may use
//! is the wall time it would take alone. The criterion bench (`benches/detail.rs`) is
//! the statistic; this is the check that reads the CPU clock too.
//!
//! `cargo run --release -p hifihead-texture --example detail_timing [-- RUNS [W0 [W2]]]`

use std::time::Instant;

use hifihead_core::Image;
use hifihead_texture::detail::{self, DetailOptions};
use hifihead_texture::detail_net::net::{Generator, GeneratorConfig};
use hifihead_texture::detail_net::{DetailNetworks, RefineOptions, TrainOptions};

/// User + system CPU seconds of this process (Linux `/proc/self/stat`, 100 Hz ticks).
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn main() {
    let runs: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(3);
    let side = 2048;
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1) as f64;
    let mut albedo = Image::new(side, side, 3, 0.0f32);
    for (k, v) in albedo.data_mut().iter_mut().enumerate() {
        *v = 0.2 + 0.4 * (((k * 7919) % 1000) as f32 / 1000.0);
    }
    let normal = detail::flat_normal_map(side);
    let mut widths = TrainOptions::default().widths;
    // Other widths to compare: W0 (full resolution), W2 (quarter resolution).
    for (arg, slot) in [(2, 0), (3, 2)] {
        if let Some(w) = std::env::args().nth(arg).and_then(|a| a.parse().ok()) {
            widths[slot] = w;
        }
    }
    let nets = DetailNetworks {
        albedo: Generator::new(GeneratorConfig { in_channels: 3, residual_from: 0, widths }, 1),
        normal: Generator::new(GeneratorConfig { in_channels: 6, residual_from: 3, widths }, 2),
        steps: 0,
        dataset: "untrained (timing)".into(),
        path: None,
    };
    let skin = Image::new(side, side, 1, 1.0f32);
    let opts = DetailOptions::default();
    println!("{cores} cores; widths {widths:?}; {runs} runs each");
    for _ in 0..runs {
        let (t, c) = (Instant::now(), cpu_s());
        let mut a = albedo.clone();
        let h = detail::height_field(side, &skin, true, &opts);
        detail::modulate_albedo(&mut a, &h, opts.albedo_strength);
        let _n = detail::normal_map(&h, opts.normal_strength);
        let (pw, pc) = (t.elapsed().as_secs_f64(), cpu_s() - c);
        let (t, c) = (Instant::now(), cpu_s());
        let r = nets.refine(&albedo, &normal, None, &RefineOptions::default()).map(|r| r.tiles_run);
        let (nw, nc) = (t.elapsed().as_secs_f64(), cpu_s() - c);
        println!(
            "procedural: wall {pw:.2} s, CPU {pc:.2} s (alone ≈ {:.2} s) | networks ({:?} tiles): wall {nw:.2} s, CPU {nc:.2} s (alone ≈ {:.2} s)",
            pc / cores,
            r.ok(),
            nc / cores
        );
    }
}
