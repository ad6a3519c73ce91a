//! The released descriptor model: it loads, its layer list matches the architecture
//! written out in `descriptor::resnet`, and it runs.
#![allow(clippy::unwrap_used)]

use hifihead_assets::{dlib_model_or_skip, DlibModel};
use hifihead_core::Image;
use hifihead_face::descriptor::{random_network, FaceDescriptor, Layer, CHIP_SIZE, DESCRIPTOR_LEN};

#[test]
fn released_model_loads_and_matches_the_written_architecture() {
    let Some(path) = dlib_model_or_skip(DlibModel::FaceRecognition) else { return };
    let fd = FaceDescriptor::load(&path).unwrap();
    let net = fd.network();
    let reference = random_network::<f32>(0);
    assert_eq!(net.layers.len(), reference.layers.len());
    for (i, (a, b)) in net.layers.iter().zip(&reference.layers).enumerate() {
        let same = match (a, b) {
            (Layer::Conv(x), Layer::Conv(y)) => x.cout == y.cout && x.cin == y.cin && x.win == y.win,
            (Layer::Affine { gamma: x, .. }, Layer::Affine { gamma: y, .. }) => x.len() == y.len(),
            (Layer::FcNoBias { n_out: x, w: wx }, Layer::FcNoBias { n_out: y, w: wy }) => {
                x == y && wx.len() == wy.len()
            }
            (x, y) => x == y,
        };
        assert!(same, "layer {i}: file {a:?} vs written {b:?}", a = short(a), b = short(b));
    }
    assert_eq!(net.num_params(), reference.num_params());
    // A mid-grey chip gives a finite descriptor of a plausible length (dlib's are ≈ 0.3–0.5).
    let chip = Image::new(CHIP_SIZE, CHIP_SIZE, 3, 128.0f32);
    let d = fd.compute(&chip).unwrap();
    assert_eq!(d.len(), DESCRIPTOR_LEN);
    let n = d.iter().map(|v| v * v).sum::<f32>().sqrt();
    assert!(n.is_finite() && n > 0.05 && n < 5.0, "norm {n}");
}

fn short(l: &Layer<f32>) -> String {
    match l {
        Layer::Conv(c) => format!("conv {}→{} {:?}", c.cin, c.cout, c.win),
        Layer::Affine { gamma, .. } => format!("affine {}", gamma.len()),
        Layer::FcNoBias { n_out, w } => format!("fc {}→{n_out}", w.len() / n_out.max(&1)),
        other => format!("{other:?}"),
    }
}

#[test]
fn inconsistent_networks_are_errors_not_panics() {
    use hifihead_face::dlib::dnn::{self, LossLayer};
    let Some(path) = dlib_model_or_skip(DlibModel::FaceRecognition) else { return };
    let good = dnn::read_net(&path).unwrap();
    // First conv, first affine, last conv, the fc (each clone is 22 MB: keep it short).
    let convs: Vec<usize> = (0..good.layers.len()).filter(|&i| matches!(good.layers[i], dnn::Layer::Conv(_))).collect();
    let aff = (0..good.layers.len()).find(|&i| matches!(good.layers[i], dnn::Layer::Affine(_))).unwrap();
    let fc = (0..good.layers.len()).find(|&i| matches!(good.layers[i], dnn::Layer::Fc(_))).unwrap();
    let mut n = 0;
    for i in [convs[0], aff, convs[convs.len() - 1], fc] {
        let mut bad = good.clone();
        match &mut bad.layers[i] {
            dnn::Layer::Conv(c) => {
                c.weights.pop();
            }
            dnn::Layer::Affine(a) => {
                a.gamma.pop();
            }
            dnn::Layer::Fc(f) => {
                f.weights.truncate(10);
            }
            _ => continue,
        }
        assert!(FaceDescriptor::from_dnn(&bad).is_err(), "layer {i}");
        n += 1;
    }
    assert_eq!(n, 4);
    let mut wrong_loss = good.clone();
    wrong_loss.loss = LossLayer::Mmod(match dnn::read_net(path.with_file_name("mmod_human_face_detector.dat")) {
        Ok(d) => match d.loss {
            LossLayer::Mmod(m) => m,
            _ => return,
        },
        Err(_) => return,
    });
    assert!(FaceDescriptor::from_dnn(&wrong_loss).is_err());
}
