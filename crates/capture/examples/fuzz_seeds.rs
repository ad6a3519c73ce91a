//! Writes small valid seed inputs for the fuzz targets (`fuzz/`, docs/DESIGN.md §10)
//! under `OUT/<target>/`: one per format this crate and the crates below it write, made
//! by our own writers. The committed corpora (`fuzz/corpus/`) started from these plus
//! the `tests/bad/` files; `fuzz/README.md` says how.
//!
//! `cargo run -p hifihead-capture --example fuzz_seeds -- OUT`
#![allow(clippy::unwrap_used)]

use std::path::Path;

use hifihead_capture::gt::{FrameTruth, GroundTruthWriter};
use hifihead_core::{Camera, Image, Pose, TriMesh};

fn put(out: &Path, target: &str, name: &str, bytes: &[u8]) {
    let d = out.join(target);
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join(name), bytes).unwrap();
}

/// `pick` byte + the file: the input of the targets whose first byte picks a reader.
fn picked(pick: u8, bytes: &[u8]) -> Vec<u8> {
    let mut v = vec![pick];
    v.extend_from_slice(bytes);
    v
}

fn frames(n: usize, w: usize, h: usize) -> Vec<(Image<u8>, Image<f32>)> {
    (0..n)
        .map(|i| {
            let mut c = Image::<u8>::new(w, h, 3, 0);
            for (k, v) in c.data_mut().iter_mut().enumerate() {
                *v = ((k * 7 + i * 31) % 256) as u8;
            }
            let mut d = Image::<f32>::new(w / 2, h / 2, 1, 0.4);
            d.data_mut()[0] = f32::NAN;
            (c, d)
        })
        .collect()
}

fn main() {
    let out = std::path::PathBuf::from(std::env::args().nth(1).expect("usage: fuzz_seeds OUT"));
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let read = |p: &Path| std::fs::read(p).unwrap();

    // Record3D: an archive of two frames, and one depth blob on its own.
    let cam = Camera::new(20.0, 20.0, 7.5, 5.5, 16, 12);
    let fr = frames(2, 16, 12);
    hifihead_capture::r3d::write_r3d(&t.join("a.r3d"), &cam, &fr, 30.0).unwrap();
    put(&out, "capture_r3d", "two_frames.r3d", &read(&t.join("a.r3d")));
    let depth = hifihead_capture::r3d::encode_depth(&fr[0].1).unwrap();
    put(&out, "capture_lzfse_depth", "8x6.depth", &picked(7, &picked(5, &depth)));

    // .npy, f32 and f64.
    for (name, f32_dtype) in [("f32.npy", true), ("f64.npy", false)] {
        hifihead_capture::npy::write_npy(&t.join(name), &[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], f32_dtype).unwrap();
        put(&out, "capture_npy", name, &read(&t.join(name)));
    }

    // The canonical folder's capture.json, by its writer; the layouts target's inputs.
    let w = hifihead_capture::CaptureWriter::create(&t.join("cap"), cam, 1e-3, Some(90)).unwrap();
    let entries = fr.iter().enumerate().map(|(i, (c, d))| w.write_frame(i, c, d, i as f64 / 30.0).unwrap()).collect();
    w.finish(entries).unwrap();
    put(&out, "capture_manifest", "capture.json", &read(&t.join("cap/capture.json")));
    let manifest = r#"{"format": "hifihead-capture", "version": 1,
 "intrinsics": {"fx": 4.0, "fy": 4.0, "cx": 2.0, "cy": 2.0, "width": 4, "height": 4},
 "depth_unit_m": 0.001, "frames": [{"color": "color_00000.png", "depth": "depth_00000.png", "t_s": 0.0}]}"#;
    put(&out, "capture_layouts", "folder", &picked(0, manifest.as_bytes()));
    put(&out, "capture_layouts", "hifi3d", &picked(5, b"image_0.png,depth_0.png\n"));
    let k = [[4.0, 0.0, 2.0], [0.0, 4.0, 2.0], [0.0, 0.0, 1.0]].concat();
    hifihead_capture::npy::write_npy(&t.join("k.npy"), &[3, 3], &k, true).unwrap();
    put(&out, "capture_layouts", "single_frame", &picked(3, &read(&t.join("k.npy"))));
    let td = r#"[{"Width": 4, "Height": 4, "IntrinsicMatrix.0": "(4.0, 0.0, 2.0)",
  "IntrinsicMatrix.1": "(0.0, 4.0, 2.0)", "IntrinsicMatrixReferenceDimensions": "(4, 4)"}]"#;
    put(&out, "capture_layouts", "truedepth", &picked(2, td.as_bytes()));

    // Colour and depth images through the readers we wrap.
    let png = t.join("c.png");
    hifihead_core::io::write_u8(&png, &fr[0].0).unwrap();
    put(&out, "core_image", "rgb.png", &picked(0, &read(&png)));
    put(&out, "core_image", "rgb_hifi_depth.png", &picked(4, &read(&png)));
    let jpg = t.join("c.jpg");
    hifihead_core::io::write_u8(&jpg, &fr[0].0).unwrap();
    put(&out, "core_image", "rgb.jpg", &picked(1, &read(&jpg)));
    let dpng = t.join("d.png");
    hifihead_core::io::write_depth_png(&dpng, &fr[0].1, 1e-3).unwrap();
    put(&out, "core_image", "depth16.png", &picked(2, &read(&dpng)));
    let exr = t.join("d.exr");
    hifihead_core::io::write_depth_exr(&exr, &fr[0].1).unwrap();
    put(&out, "core_image", "depth.exr", &picked(3, &read(&exr)));
    let gray = t.join("g.png");
    hifihead_core::io::write_u8(&gray, &Image::<u8>::new(5, 3, 1, 9)).unwrap();
    put(&out, "core_image", "gray.png", &picked(5, &read(&gray)));

    // Ground truth JSON, by its writer.
    let gw = GroundTruthWriter::create(&t.join("gtcap")).unwrap();
    gw.write_face_mask(&[0, 1, 2]).unwrap();
    let lm: Vec<[f64; 3]> = (0..68).map(|i| [i as f64 * 1e-3, 0.0, 0.1]).collect();
    gw.write_landmarks3d(Some(&lm)).unwrap();
    let pose = Pose { rotation: [0.0, 0.1, 0.0], translation: [0.0, 0.0, 0.4] };
    let truth = FrameTruth {
        frame: 0,
        camera_from_head: pose,
        matrix: [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.4], [0.0, 0.0, 0.0, 1.0]],
        yaw_deg: 5.0,
        pitch_deg: 0.0,
        roll_deg: 0.0,
        distance_m: 0.4,
        landmarks: Some(vec![[1.0, 2.0]; 68]),
        blink: 0.0,
        mouth_open: 0.0,
        blur: 0.0,
    };
    gw.write_frames(&[truth]).unwrap();
    for (pick, name) in [(0u8, "face_mask.json"), (1, "landmarks3d.json"), (2, "frames.json")] {
        put(&out, "capture_gt", name, &picked(pick, &read(&gw.dir().join(name))));
    }

    // Meshes: OBJ, PLY (ASCII and binary), GLB, glTF.
    let mut mesh = TriMesh::new(
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    );
    mesh.compute_normals();
    for (target, name) in [("export_obj", "tetra.obj"), ("export_gltf", "tetra.glb"), ("export_gltf", "tetra.gltf")] {
        hifihead_export::write_mesh(t.join(name), &mesh).unwrap();
        put(&out, target, name, &read(&t.join(name)));
    }
    use hifihead_export::ply::PlyFormat;
    for (name, f) in [("ascii.ply", PlyFormat::Ascii), ("le.ply", PlyFormat::BinaryLittleEndian)] {
        hifihead_export::ply::write_ply(t.join(name), &mesh, f).unwrap();
        put(&out, "export_ply", name, &read(&t.join(name)));
    }

    // The model file: the toy model and a minimal one.
    let toy = hifihead_morph::MorphableModel::toy();
    toy.save(&t.join("toy.hhm")).unwrap();
    put(&out, "morph_model_file", "toy.hhm", &read(&t.join("toy.hhm")));
    let src = hifihead_morph::ModelSource::Imported { format: "x".into(), files: vec!["a.mat".into()] };
    let min = hifihead_morph::MorphableModel::new(
        "min",
        src,
        vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        vec![[0, 1, 2]],
    );
    min.save(&t.join("min.hhm")).unwrap();
    put(&out, "morph_model_file", "min.hhm", &read(&t.join("min.hhm")));
    println!("seeds written under {}", out.display());
}
