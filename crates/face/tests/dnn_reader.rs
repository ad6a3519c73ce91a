#![allow(clippy::unwrap_used)]
mod common;

use hifihead_face::dlib::dnn::{read_net, InputLayer, Layer, LossLayer};

#[test]
fn reads_mmod_detector() {
    let Some(p) = common::dlib_model("mmod_human_face_detector") else {
        return;
    };
    let net = read_net(&p).unwrap();
    eprintln!("{}", net.summary());
    let LossLayer::Mmod(o) = &net.loss else { panic!("not mmod") };
    assert_eq!(o.detector_windows.len(), 1);
    assert_eq!(o.detector_windows[0].width, 80);
    assert!(matches!(net.input, InputLayer::RgbImagePyramid { .. }));
    let convs = net.layers.iter().filter(|l| matches!(l, Layer::Conv(_))).count();
    assert_eq!(convs, 7);
    assert_eq!(net.layers.len(), 19);
}

#[test]
fn reads_face_recognition_resnet() {
    let Some(p) = common::dlib_model("dlib_face_recognition_resnet_model_v1") else {
        return;
    };
    let net = read_net(&p).unwrap();
    eprintln!("{}", net.summary());
    assert!(matches!(net.loss, LossLayer::Metric { .. }));
    assert!(matches!(net.input, InputLayer::RgbImageSized { nr: 150, nc: 150, .. }));
    let convs = net.layers.iter().filter(|l| matches!(l, Layer::Conv(_))).count();
    assert_eq!(convs, 29);
    let Some(Layer::Fc(fc)) = net.layers.last() else { panic!("last layer is not fc") };
    assert_eq!(fc.num_outputs, 128);
    assert!(fc.bias.is_none());
}
