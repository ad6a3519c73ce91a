//! The descriptor network's backward pass against finite differences (f64), on a small
//! net using every layer kind and on the full 150×150 architecture with random weights.
#![allow(clippy::unwrap_used)]

use hifihead_face::descriptor::resnet::RandomParams;
use hifihead_face::descriptor::{random_network, Layer, Network, Tensor, CHIP_SIZE, DESCRIPTOR_LEN};
use hifihead_face::nn::{Conv, Window};

fn rnd_vec(r: &mut RandomParams, n: usize, s: f64) -> Vec<f64> {
    (0..n).map(|_| s * r.uniform()).collect()
}

fn conv(r: &mut RandomParams, cout: usize, cin: usize, k: usize, s: usize, p: usize) -> Layer<f64> {
    Layer::Conv(Conv {
        cout,
        cin,
        win: Window { kh: k, kw: k, sy: s, sx: s, py: p, px: p },
        filters: rnd_vec(r, cout * cin * k * k, 0.5),
        bias: rnd_vec(r, cout, 0.1),
    })
}

/// A small net with every layer kind, including an add_prev of different sizes
/// (channels and rows) as in the real network.
fn small_net() -> Network<f64> {
    let mut r = RandomParams::new(7);
    let layers = vec![
        conv(&mut r, 4, 3, 3, 2, 0),
        Layer::Affine { gamma: rnd_vec(&mut r, 4, 1.0), beta: rnd_vec(&mut r, 4, 0.1) },
        Layer::Relu,
        Layer::MaxPool(Window { kh: 3, kw: 3, sy: 1, sx: 1, py: 1, px: 1 }),
        Layer::Tag(1),
        conv(&mut r, 6, 4, 3, 2, 0),
        Layer::Relu,
        conv(&mut r, 6, 6, 3, 1, 1),
        Layer::Tag(2),
        Layer::Skip(1),
        Layer::AvgPool(Window { kh: 2, kw: 2, sy: 2, sx: 2, py: 0, px: 0 }),
        Layer::AddPrev(2),
        Layer::Relu,
        Layer::Tag(1),
        conv(&mut r, 6, 6, 3, 1, 1),
        Layer::AddPrev(1),
        Layer::AvgPool(Window { kh: 0, kw: 0, sy: 1, sx: 1, py: 0, px: 0 }),
        Layer::FcNoBias { n_out: 5, w: rnd_vec(&mut r, 6 * 5, 1.0) },
    ];
    Network::new(layers)
}

/// L(x) = Σ wᵢ f(x)ᵢ; returns L and the input gradient from the backward pass.
fn loss_and_grad(net: &Network<f64>, x: &Tensor<f64>, w: &[f64]) -> (f64, Tensor<f64>) {
    let tr = net.forward(x.clone()).unwrap();
    let out = tr.output();
    let l = out.data.iter().zip(w).map(|(a, b)| a * b).sum();
    let dy = Tensor { c: out.c, h: out.h, w: out.w, data: w.to_vec() };
    (l, net.backward(&tr, &dy))
}

fn loss(net: &Network<f64>, x: &Tensor<f64>, w: &[f64]) -> f64 {
    let tr = net.forward(x.clone()).unwrap();
    tr.output().data.iter().zip(w).map(|(a, b)| a * b).sum()
}

#[test]
fn small_net_gradient_matches_central_differences() {
    let net = small_net();
    let mut r = RandomParams::new(11);
    let x = Tensor { c: 3, h: 19, w: 17, data: rnd_vec(&mut r, 3 * 19 * 17, 1.0) };
    let tr = net.forward(x.clone()).unwrap();
    // conv s2: 9×8; maxpool 3/1/1: 9×8; conv s2 → 4×3, avgpool 2/2 → 4×4 (add pads to 4×4).
    assert_eq!(tr.output().dims(), (5, 1, 1));
    let w = rnd_vec(&mut r, 5, 1.0);
    let (_, g) = loss_and_grad(&net, &x, &w);
    // Every coordinate: L is piecewise linear in x (ReLU, max), so central differences
    // with h = 1e-6 are exact up to rounding (≈1e-10) unless a kink lies within h;
    // random inputs make that improbable, and a miss would show as a large error.
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for i in 0..x.len() {
        let mut xp = x.clone();
        xp.data[i] += h;
        let mut xm = x.clone();
        xm.data[i] -= h;
        let fd = (loss(&net, &xp, &w) - loss(&net, &xm, &w)) / (2.0 * h);
        worst = worst.max((fd - g.data[i]).abs());
    }
    assert!(worst < 1e-7, "worst |fd - analytic| = {worst}");
}

#[test]
fn full_architecture_shapes_and_directional_derivative() {
    let net = random_network::<f64>(3);
    let mut r = RandomParams::new(5);
    let n = 3 * CHIP_SIZE * CHIP_SIZE;
    // A chip in dlib units (0..255), through the input normalisation.
    let rgb: Vec<f64> = (0..n).map(|_| 127.5 + 127.5 * r.uniform()).collect();
    let x = net.input_tensor(&rgb, CHIP_SIZE, CHIP_SIZE);
    let tr = net.forward(x.clone()).unwrap();
    assert_eq!(tr.output().len(), DESCRIPTOR_LEN);
    assert!(tr.output().data.iter().all(|v| v.is_finite()));
    let w = rnd_vec(&mut r, DESCRIPTOR_LEN, 1.0);
    let (_, g) = loss_and_grad(&net, &x, &w);
    // Directional derivative along a random v: (L(x+hv) − L(x−hv))/2h vs ⟨∇L, v⟩.
    // L is piecewise linear; with ~5·10⁵ ReLU/max cells a step h = 1e-5 already crosses
    // kinks (seen: 0.2 % off), so h = 1e-8: f64 rounding then costs ≈ 1e-16/1e-8 = 1e-8
    // relative, and 1e-6 relative tolerance leaves room for it.
    let v = rnd_vec(&mut r, x.len(), 1.0);
    let h = 1e-8;
    let shift = |s: f64| Tensor { data: x.data.iter().zip(&v).map(|(a, b)| a + s * b).collect(), ..x.clone() };
    let fd = (loss(&net, &shift(h), &w) - loss(&net, &shift(-h), &w)) / (2.0 * h);
    let an: f64 = g.data.iter().zip(&v).map(|(a, b)| a * b).sum();
    assert!((fd - an).abs() <= 1e-6 * an.abs().max(1e-3), "fd {fd} vs analytic {an}");
    // The pixel-space gradient is the tensor gradient / 256, de-interleaved.
    let gp = net.input_gradient(&g);
    assert!((gp[3 * 10 + 1] - g.data[CHIP_SIZE * CHIP_SIZE + 10] / 256.0).abs() < 1e-15);
}

#[test]
fn f32_matches_f64() {
    let net64 = random_network::<f64>(9);
    let net32: Network<f32> = net64.cast();
    let mut r = RandomParams::new(1);
    let n = 3 * CHIP_SIZE * CHIP_SIZE;
    let rgb: Vec<f64> = (0..n).map(|_| 127.5 + 127.5 * r.uniform()).collect();
    let rgb32: Vec<f32> = rgb.iter().map(|&v| v as f32).collect();
    let o64 = net64.forward(net64.input_tensor(&rgb, CHIP_SIZE, CHIP_SIZE)).unwrap().output().data.clone();
    let o32 = net32.forward(net32.input_tensor(&rgb32, CHIP_SIZE, CHIP_SIZE)).unwrap().output().data.clone();
    let a: Vec<f32> = o64.iter().map(|&v| v as f32).collect();
    let cos = hifihead_face::descriptor::cosine(&a, &o32);
    assert!(cos > 0.999999, "cosine f32 vs f64 {cos}");
    // The f32 backward (the production path) against the f64 one.
    let w = rnd_vec(&mut r, DESCRIPTOR_LEN, 1.0);
    let tr64 = net64.forward(net64.input_tensor(&rgb, CHIP_SIZE, CHIP_SIZE)).unwrap();
    let g64 = net64.backward(&tr64, &Tensor { c: DESCRIPTOR_LEN, h: 1, w: 1, data: w.clone() });
    let tr32 = net32.forward(net32.input_tensor(&rgb32, CHIP_SIZE, CHIP_SIZE)).unwrap();
    let w32: Vec<f32> = w.iter().map(|&v| v as f32).collect();
    let g32 = net32.backward(&tr32, &Tensor { c: DESCRIPTOR_LEN, h: 1, w: 1, data: w32 });
    let g64f: Vec<f32> = g64.data.iter().map(|&v| v as f32).collect();
    let cos = hifihead_face::descriptor::cosine(&g64f, &g32.data);
    assert!(cos > 0.99999, "gradient cosine f32 vs f64 {cos}");
}

/// End to end in f64: image → bilinear chip (dlib's 5-point alignment) → network →
/// ‖f − t‖, against a central difference along a random image direction.
#[test]
fn image_gradient_through_chip_matches_central_difference() {
    use hifihead_face::descriptor::face_chip_map;
    let net = random_network::<f64>(21);
    let (w, h) = (160usize, 150usize);
    let mut r = RandomParams::new(8);
    let image: Vec<f64> = (0..w * h * 3).map(|_| 127.5 + 127.5 * r.uniform()).collect();
    // Eye corners (subject's left eye outer/inner, right eye outer/inner) and nose base.
    let lm = [[112.0, 62.0], [92.0, 63.0], [44.0, 60.0], [64.0, 62.0], [79.0, 98.0]];
    let map = face_chip_map(&lm, w, h).unwrap();
    let target = rnd_vec(&mut r, DESCRIPTOR_LEN, 0.3);
    let dist = |img: &[f64]| {
        let chip = map.forward_slice(img, 3);
        let tr = net.forward(net.input_tensor(&chip, CHIP_SIZE, CHIP_SIZE)).unwrap();
        let d: Vec<f64> = tr.output().data.iter().zip(&target).map(|(a, b)| a - b).collect();
        (d.iter().map(|v| v * v).sum::<f64>().sqrt(), d, tr)
    };
    let (l0, diff, tr) = dist(&image);
    let dy = Tensor { c: DESCRIPTOR_LEN, h: 1, w: 1, data: diff.iter().map(|v| v / l0).collect() };
    let g_chip = net.input_gradient(&net.backward(&tr, &dy));
    let mut g_img = vec![0.0; image.len()];
    map.backward_slice(&g_chip, 3, &mut g_img);
    // Only pixels under the chip get a gradient.
    assert!(g_img.iter().any(|&v| v != 0.0));
    assert_eq!(g_img[0], 0.0);
    // Direction: random plus the gradient's own direction (same length), so that
    // ⟨∇L, v⟩ is not a near-cancelling sum of ±terms.
    let mut v = rnd_vec(&mut r, image.len(), 1.0);
    let (nv, ng) = (v.iter().map(|x| x * x).sum::<f64>().sqrt(), g_img.iter().map(|x| x * x).sum::<f64>().sqrt());
    v.iter_mut().zip(&g_img).for_each(|(a, b)| *a += b * nv / ng);
    // Kink crossings again (see above): h = 1e-7 on pixel values of ~100; the distance is
    // smooth away from 0. Relative tolerance 1e-5.
    let step = 1e-7;
    let shifted = |s: f64| image.iter().zip(&v).map(|(a, b)| a + s * b).collect::<Vec<_>>();
    let fd = (dist(&shifted(step)).0 - dist(&shifted(-step)).0) / (2.0 * step);
    let an: f64 = g_img.iter().zip(&v).map(|(a, b)| a * b).sum();
    assert!((fd - an).abs() <= 1e-5 * an.abs().max(1e-6), "fd {fd} vs analytic {an}");
}

/// The linear-image entry point: same distance as encoding by hand, gradient = the
/// sRGB-unit gradient times the encoding's slope (chain rule), and the slope itself
/// against central differences.
#[test]
fn linear_image_path_chains_the_srgb_encoding() {
    use hifihead_core::Image;
    use hifihead_face::descriptor::{dlib_unit_from_linear, FaceDescriptor};
    for &v in &[0.001f32, 0.002, 0.01, 0.2, 0.5, 0.9] {
        let h = 1e-4 * v.max(0.01);
        let fd = (dlib_unit_from_linear(v + h).0 - dlib_unit_from_linear(v - h).0) / (2.0 * h);
        let s = dlib_unit_from_linear(v).1;
        // f32 central difference: relative 1e-2 covers rounding of ~255·1e-7/h.
        assert!((fd - s).abs() <= 1e-2 * s, "slope at {v}: fd {fd} vs {s}");
    }
    let fd = FaceDescriptor::random(4);
    let (w, h) = (120usize, 110usize);
    let mut r = RandomParams::new(2);
    let lin: Vec<f32> = (0..w * h * 3).map(|_| (0.5 + 0.45 * r.uniform()) as f32).collect();
    let lin = Image::from_vec(w, h, 3, lin).unwrap();
    let enc = lin.map(|v| dlib_unit_from_linear(v).0);
    let lm = [[82.0, 42.0], [62.0, 43.0], [24.0, 40.0], [44.0, 42.0], [53.0, 72.0]];
    let target = vec![0.05f32; DESCRIPTOR_LEN];
    let (d1, g1) = fd.linear_image_distance_gradient(&lin, &lm, &target).unwrap();
    let (d2, g2) = fd.image_distance_gradient(&enc, &lm, &target).unwrap();
    assert_eq!(d1, d2);
    for i in (0..w * h * 3).step_by(97) {
        let want = g2.data()[i] * dlib_unit_from_linear(lin.data()[i]).1;
        assert!((g1.data()[i] - want).abs() <= 1e-6 * want.abs().max(1e-12));
    }
}
