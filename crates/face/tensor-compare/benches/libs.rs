//! Same run, same chip, same weights: hand-written im2col+GEMM vs candle vs burn,
//! forward and forward+backward (gradient of ‖f(chip) − t‖ on the chip), one thread
//! each where the library allows choosing (RAYON_NUM_THREADS=1 for candle's/burn's pools).

use criterion::{criterion_group, criterion_main, Criterion};
use hifihead_core::Image;
use hifihead_face::descriptor::{cosine, FaceDescriptor, Threads, CHIP_SIZE, DESCRIPTOR_LEN};
use hifihead_face_tensor_compare::{burn_net, candle_net};

fn model() -> FaceDescriptor {
    // The one asset locator ($HIFIHEAD_HOME or ~/.cache/hifihead); no setup is run here.
    let p = match hifihead_assets::AssetStore::open(None) {
        Ok(store) => store.dlib_model_path(hifihead_assets::DlibModel::FaceRecognition),
        Err(e) => {
            eprintln!("no asset home ({e}); random weights");
            return FaceDescriptor::random(1);
        }
    };
    FaceDescriptor::load(&p).unwrap_or_else(|_| {
        eprintln!("released model not found at {}; random weights", p.display());
        FaceDescriptor::random(1)
    })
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

/// HWC-interleaved gradient → NCHW, to compare with the libraries' input gradients.
fn to_nchw(g: &[f32]) -> Vec<f32> {
    let n = CHIP_SIZE * CHIP_SIZE;
    let mut o = vec![0.0; 3 * n];
    for i in 0..n {
        for c in 0..3 {
            o[c * n + i] = g[i * 3 + c];
        }
    }
    o
}

fn bench(c: &mut Criterion) {
    let mut hand = model();
    hand.set_threads(Threads::One);
    let chip = chip();
    let target = vec![0.01f32; DESCRIPTOR_LEN];
    let cn = candle_net::CandleNet::new(hand.network()).expect("candle net");
    let bn_fwd = burn_net::BurnNet::<burn_ndarray::NdArray<f32>>::new(hand.network());
    let bn = burn_net::BurnNet::<burn_net::B>::new(hand.network());

    // Agreement of the three implementations (printed once).
    let d_hand = hand.compute(&chip).expect("hand");
    let d_candle = cn.descriptor(chip.data()).expect("candle");
    let d_burn = bn_fwd.descriptor(chip.data());
    let (_, g_hand) = hand.distance_gradient(&chip, &target).expect("hand grad");
    let g_hand = to_nchw(g_hand.data());
    let (_, g_candle) = cn.distance_gradient(chip.data(), &target).expect("candle grad");
    let (_, g_burn) = bn.distance_gradient(chip.data(), &target);
    eprintln!(
        "agreement: descriptor cosine hand/candle {:.7}, hand/burn {:.7}; gradient cosine hand/candle {:.7}, hand/burn {:.7}",
        cosine(&d_hand, &d_candle),
        cosine(&d_hand, &d_burn),
        cosine(&g_hand, &g_candle),
        cosine(&g_hand, &g_burn)
    );

    let mut g = c.benchmark_group("descriptor");
    g.sample_size(10);
    g.bench_function("hand_forward", |b| b.iter(|| hand.compute(&chip).ok()));
    g.bench_function("hand_forward_backward", |b| b.iter(|| hand.distance_gradient(&chip, &target).ok()));
    g.bench_function("candle_forward", |b| b.iter(|| cn.descriptor(chip.data()).ok()));
    g.bench_function("candle_forward_backward", |b| b.iter(|| cn.distance_gradient(chip.data(), &target).ok()));
    g.bench_function("burn_forward", |b| b.iter(|| bn_fwd.descriptor(chip.data())));
    g.bench_function("burn_forward_backward", |b| b.iter(|| bn.distance_gradient(chip.data(), &target)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
