//! The parse entry point of every fuzz target, by name: the fuzz targets
//! (`fuzz_targets/*.rs`, nightly + libFuzzer) and the stable replay of the committed
//! corpora (`crates/cli/tests/fuzz_corpus.rs`, part of `cargo test --workspace`) both
//! call [`run`], so the corpus guards exactly what was fuzzed. Any input must give Ok or
//! a typed error: a panic, an abort or a huge allocation is a bug (docs/DESIGN.md §10).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Every target, in the order of `fuzz/Cargo.toml`.
pub const TARGETS: &[&str] = &[
    "capture_r3d",
    "capture_npy",
    "capture_lzfse_depth",
    "capture_manifest",
    "capture_layouts",
    "capture_gt",
    "capture_intrinsics",
    "core_image",
    "morph_mat5",
    "morph_model_file",
    "morph_makehuman",
    "export_obj",
    "export_ply",
    "export_gltf",
    "face_dlib_dnn",
    "face_shape_predictor",
    "rig_arkit_csv",
];

/// The scratch root of this process ([`scratch`]); the replay test removes it.
pub fn scratch_root() -> PathBuf {
    std::env::temp_dir().join(format!("hifihead-fuzz-{}", std::process::id()))
}

/// A scratch folder of this process for the readers that take paths.
fn scratch(name: &str) -> PathBuf {
    let d = scratch_root().join(name);
    let _ = std::fs::create_dir_all(&d);
    d
}

/// Writes `bytes` to `dir/name` and returns the path (None when the write fails).
fn file(dir: &Path, name: &str, bytes: &[u8]) -> Option<PathBuf> {
    let p = dir.join(name);
    std::fs::write(&p, bytes).ok().map(|_| p)
}

/// Runs the parse entry point of `target` on `data`. Panics on an unknown target name.
pub fn run(target: &str, data: &[u8]) {
    match target {
        "capture_r3d" => capture_r3d(data),
        "capture_npy" => {
            let _ = hifihead_capture::npy::parse_npy(data, Path::new("fuzz.npy"));
        }
        "capture_lzfse_depth" => {
            // The first two bytes choose the size.
            if let [a, b, rest @ ..] = data {
                let (w, h) = (1 + *a as usize, 1 + *b as usize);
                let _ = hifihead_capture::r3d::decode_depth(rest, w, h, Path::new("fuzz.depth"));
            }
        }
        "capture_manifest" => {
            let _ = hifihead_capture::folder::parse_manifest(data, Path::new("capture.json"));
        }
        "capture_layouts" => capture_layouts(data),
        "capture_gt" => capture_gt(data),
        "capture_intrinsics" => {
            let _ = hifihead_capture::parse_intrinsics(&String::from_utf8_lossy(data));
        }
        "core_image" => core_image(data),
        "morph_mat5" => {
            let limits = hifihead_morph::mat5::Limits { max_inflated_bytes: 64 << 20, ..Default::default() };
            let _ = hifihead_morph::mat5::MatFile::parse(data, Path::new("fuzz.mat"), limits);
        }
        "morph_model_file" => {
            let opts = hifihead_morph::LoadOptions { verify_checksums: true };
            let _ = hifihead_morph::MorphableModel::from_bytes(data.to_vec(), Path::new("fuzz.hhm"), opts);
        }
        "morph_makehuman" => {
            let p = Path::new("fuzz.target");
            let s = String::from_utf8_lossy(data);
            let _ = hifihead_builder::makehuman::parse_target(&s, 1000, p);
            let _ = hifihead_builder::makehuman::parse_mirror(&s, 100, p);
            let _ = hifihead_builder::makehuman::parse_base_obj(&s, p);
            let _ = hifihead_builder::makehuman::parse_label_yaml(&s, p);
        }
        "export_obj" => {
            let _ = hifihead_export::obj::parse_obj(data, Path::new("fuzz.obj"));
            let _ = hifihead_export::obj::parse_mtl(data, Path::new("fuzz.mtl"));
        }
        "export_ply" => {
            let _ = hifihead_export::ply::parse_ply(data, Path::new("fuzz.ply"));
        }
        "export_gltf" => {
            let _ = hifihead_export::glb::parse_gltf(data, Path::new("fuzz.gltf"));
        }
        "face_dlib_dnn" => {
            let _ = hifihead_face::dlib::dnn::parse_net(data);
        }
        "face_shape_predictor" => {
            let _ = hifihead_face::dlib::shape_predictor::parse_shape_predictor(data);
        }
        "rig_arkit_csv" => {
            let opts = hifihead_rig::arkit::ReadOptions::default();
            let _ = hifihead_rig::arkit::parse_csv(data, Path::new("fuzz.csv"), &opts);
        }
        other => panic!("unknown fuzz target {other:?}"),
    }
}

/// Arbitrary bytes as a `.r3d` file, then every frame (at most 4) in full and at 1/2.
fn capture_r3d(data: &[u8]) {
    let Some(p) = file(&scratch("r3d"), "f.r3d", data) else { return };
    if let Ok(cap) = hifihead_capture::r3d::read_r3d(&p, &Default::default()) {
        for i in 0..cap.len().min(4) {
            let _ = cap.load_frame(i);
            let _ = cap.load_rgb8_reduced(i, 2);
        }
    }
}

/// The folder layouts through `open_capture` and frame loading: the first byte picks
/// the layout (`% 4`) and whether `--intrinsics` is given (`& 4`), the rest is its
/// metadata file, written beside small valid frames — 0: `capture.json` (canonical
/// folder), 1: `img_names.txt` (hifi3dface), 2: `DepthMetadata.json` (TrueDepth PNG),
/// 3: `intrinsic_0.npy` (single frame).
fn capture_layouts(data: &[u8]) {
    static DIRS: OnceLock<Option<[PathBuf; 4]>> = OnceLock::new();
    let Some(dirs) = DIRS.get_or_init(|| {
        let dirs = [0, 1, 2, 3].map(|i| scratch(&format!("layout{i}")));
        let rgb = hifihead_core::Image::<u8>::new(4, 4, 3, 128);
        let depth = hifihead_core::Image::<f32>::new(4, 4, 1, 0.5);
        for d in &dirs {
            for name in ["rgb_0.png", "image_0.png", "color_00000.png"] {
                hifihead_core::io::write_u8(d.join(name), &rgb).ok()?;
            }
            hifihead_core::io::write_depth_png(d.join("depth_0.png"), &depth, 1e-4).ok()?;
            hifihead_core::io::write_depth_png(d.join("depth_00000.png"), &depth, 1e-3).ok()?;
            hifihead_capture::npy::write_npy(&d.join("depth_0.npy"), &[4, 4], &[0.5; 16], true).ok()?;
        }
        Some(dirs)
    }) else {
        return;
    };
    let Some((&pick, rest)) = data.split_first() else { return };
    let layout = (pick % 4) as usize;
    let name = ["capture.json", "img_names.txt", "DepthMetadata.json", "intrinsic_0.npy"][layout];
    if file(&dirs[layout], name, rest).is_none() {
        return;
    }
    let options = hifihead_capture::OpenOptions {
        intrinsics: (pick & 4 != 0).then_some([4.0, 4.0, 2.0, 2.0]),
        ..Default::default()
    };
    if let Ok(cap) = hifihead_capture::open_capture(&dirs[layout], &options) {
        for i in 0..cap.len().min(2) {
            let _ = cap.load_frame(i);
            let _ = cap.load_rgb8_reduced(i, 2);
        }
    }
}

/// `gt/` and a result's `landmarks3d.json`: the first byte picks the JSON file, the rest
/// is its content, beside a valid one-triangle `gt/mesh.obj`.
fn capture_gt(data: &[u8]) {
    let dir = scratch("gtcap");
    let gt = dir.join("gt");
    if std::fs::create_dir_all(&gt).is_err() || file(&gt, "mesh.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").is_none()
    {
        return;
    }
    let names = ["face_mask.json", "landmarks3d.json", "frames.json"];
    for n in names {
        let _ = std::fs::remove_file(gt.join(n));
    }
    let Some((&pick, rest)) = data.split_first() else { return };
    let Some(p) = file(&gt, names[(pick % 3) as usize], rest) else { return };
    let _ = hifihead_capture::gt::read_ground_truth(&dir);
    let _ = hifihead_eval::io::read_result_landmarks(&p);
}

/// The image readers we wrap (`hifihead_core::io`: colour PNG/JPEG, 16-bit depth PNG,
/// float32 depth EXR, greyscale; the hifi3dface colour-coded depth PNG): the first byte
/// picks the reader (`% 6`), the rest is the file.
fn core_image(data: &[u8]) {
    let Some((&pick, rest)) = data.split_first() else { return };
    let ext = match pick % 6 {
        1 => "jpg",
        3 => "exr",
        _ => "png",
    };
    let Some(p) = file(&scratch("image"), &format!("f.{ext}"), rest) else { return };
    match pick % 6 {
        0 | 1 => {
            let _ = hifihead_core::io::read_rgb8(&p);
        }
        2 => {
            let _ = hifihead_core::io::read_depth_png(&p, 1e-3);
        }
        3 => {
            let _ = hifihead_core::io::read_depth_exr(&p);
        }
        4 => {
            let _ = hifihead_capture::hifi3d::read_hifi_depth_png(&p);
        }
        _ => {
            let _ = hifihead_core::io::read_gray8(&p);
        }
    }
}
