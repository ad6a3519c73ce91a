//! Face-descriptor kernels: forward and forward+backward (input gradient) of dlib's
//! ResNet on a 150×150 chip, one thread and two. Uses the released weights when
//! installed (timing does not depend on the values; random weights otherwise).
//!
//! dlib's own time for the same chip comes from `tools/dlib_descriptor_reference.py
//! --time` (same machine, same run of the comparison); see ARCHITECTURE.md "Decisions".
//!
//! `cargo bench -p hifihead-face --bench descriptor -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion};
use hifihead_core::Image;
use hifihead_face::descriptor::{FaceDescriptor, Threads, CHIP_SIZE, DESCRIPTOR_LEN};

/// The released network through the asset locator (installed when possible); without
/// it the same architecture with random weights, which times the same (the kernels do
/// not depend on the values), so the bench still measures what it says.
fn model() -> FaceDescriptor {
    let path =
        hifihead_assets::AssetStore::open(None).and_then(|s| s.dlib_model(hifihead_assets::DlibModel::FaceRecognition));
    match path {
        Ok(p) => FaceDescriptor::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
        Err(e) => {
            eprintln!("descriptor bench: released model unavailable ({e}), using random weights");
            FaceDescriptor::random(1)
        }
    }
}

fn chip() -> Image<f32> {
    let mut img = Image::new(CHIP_SIZE, CHIP_SIZE, 3, 0.0f32);
    for y in 0..CHIP_SIZE {
        for x in 0..CHIP_SIZE {
            for c in 0..3 {
                img.set(x, y, c, ((x * 7 + y * 13 + c * 50) % 256) as f32);
            }
        }
    }
    img
}

fn bench(c: &mut Criterion) {
    let chip = chip();
    let target = vec![0.01f32; DESCRIPTOR_LEN];
    for (name, threads) in [("1t", Threads::One), ("2t", Threads::Rayon(2))] {
        let mut m = model();
        m.set_threads(threads);
        c.bench_function(&format!("descriptor_forward_{name}"), |b| b.iter(|| m.compute(&chip).ok()));
        c.bench_function(&format!("descriptor_forward_backward_{name}"), |b| {
            b.iter(|| m.distance_gradient(&chip, &target).ok())
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
