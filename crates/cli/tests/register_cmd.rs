//! `hifihead model register` (issue 16) on real and remeshed heads, measured by
//! `hifihead eval` against a synthetic capture of each scan, and its refusals
//! (exit 1: too few points, no face; exit 2: unreadable input). Runs the built binary.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{code, installed_home, json};

fn hifihead(args: &[&str], home: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hifihead")).args(args).env("HIFIHEAD_HOME", home).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn shared(rel: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel);
    if p.exists() {
        Some(p)
    } else {
        hifihead_assets::skip_or_fail(format_args!("{} not present", p.display()));
        None
    }
}

/// The `v` lines of an OBJ, in file order.
fn obj_vertices(path: &Path) -> Vec<[f64; 3]> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("v "))
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().skip(1).take(3).map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

/// A different topology of the same surface: vertex clustering on a grid of `cell`
/// (mesh units), a cluster's vertices replaced by their mean, degenerate triangles
/// dropped.
fn remesh(mesh: &hifihead_core::TriMesh, cell: f32) -> hifihead_core::TriMesh {
    use std::collections::HashMap;
    let mut id: HashMap<[i64; 3], u32> = HashMap::new();
    let mut sum: Vec<[f64; 4]> = Vec::new();
    let map: Vec<u32> = mesh
        .positions
        .iter()
        .map(|p| {
            let key = p.map(|x| (x / cell).floor() as i64);
            let k = *id.entry(key).or_insert_with(|| {
                sum.push([0.0; 4]);
                (sum.len() - 1) as u32
            });
            let s = &mut sum[k as usize];
            for a in 0..3 {
                s[a] += p[a] as f64;
            }
            s[3] += 1.0;
            k
        })
        .collect();
    let positions = sum.iter().map(|s| [(s[0] / s[3]) as f32, (s[1] / s[3]) as f32, (s[2] / s[3]) as f32]).collect();
    let triangles = mesh
        .triangles
        .iter()
        .map(|t| t.map(|i| map[i as usize]))
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect();
    hifihead_core::TriMesh { positions, triangles, ..Default::default() }
}

/// Synthetic capture of `mesh`, registration of its ground-truth mesh, `eval` of
/// the registered mesh against the capture: (face mean mm, registration seconds).
fn register_and_eval(home: &str, dir: &Path, name: &str, mesh: &Path) -> (f64, f64) {
    let cap = dir.join(format!("cap_{name}"));
    let o = hifihead(&["synth", "--subject", s(mesh), "--frames", "2", "-o", s(&cap)], home);
    assert_eq!(code(&o), 0, "{name}: synth: {}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join(format!("reg_{name}.obj"));
    let o = hifihead(&["model", "register", s(&cap.join("gt/mesh.obj")), "-o", s(&out), "--json"], home);
    assert_eq!(code(&o), 0, "{name}: register: {}", String::from_utf8_lossy(&o.stderr));
    let r = json(&o);
    let secs = r["timings_s"]["total"].as_f64().unwrap();
    assert_eq!(obj_vertices(&out).len(), 16915, "{name}: the model's vertex order");
    assert!(r["regions"]["face"]["mean_mm"].as_f64().unwrap() < 0.5, "{name}: {}", r["regions"]);
    let o = hifihead(&["eval", s(&out), "--gt", s(&cap), "--json"], home);
    assert_eq!(code(&o), 0, "{name}: eval: {}", String::from_utf8_lossy(&o.stderr));
    let face = json(&o)["geometry"]["mean_mm"].as_f64().unwrap();
    eprintln!(
        "{name}: eval face mean {face:.3} mm, registration {secs:.1} s, NICP iterations {}",
        r["nicp_iterations"]
    );
    (face, secs)
}

/// Lee Perry Smith (arbitrary units, GLB), the three ICT heads (metres, with
/// shoulders) and the HiFi3D mean head remeshed (cm, another topology): each
/// registered mesh is within 0.5 mm (eval's face mean) of the scan.
#[test]
fn registers_scans_of_any_topology_within_half_a_millimetre() {
    let Some(home) = installed_home() else { return };
    let (Some(lps), Some(ict), Some(hifi)) =
        (shared("lee-perry-smith/LeePerrySmith.glb"), shared("ict-heads"), shared("hifi3d-topology/HIFI3D.obj"))
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let hifi_mesh = hifihead_export::read_mesh(&hifi).unwrap();
    // 3 mm cells (the file is in cm).
    let remeshed = remesh(&hifi_mesh, 0.3);
    assert!(remeshed.positions.len() < hifi_mesh.positions.len() * 9 / 10, "{}", remeshed.positions.len());
    let hifi_out = dir.path().join("hifi3d_remeshed.obj");
    hifihead_export::write_mesh(&hifi_out, &remeshed).unwrap();
    let mut scans = vec![("lps".to_string(), lps), ("hifi3d_remeshed".to_string(), hifi_out)];
    for k in 0..3 {
        scans.push((format!("ict_1_{k}"), ict.join(format!("ict_1_{k}.obj"))));
    }
    for (name, mesh) in &scans {
        let (face, secs) = register_and_eval(&home, dir.path(), name, mesh);
        assert!(face <= 0.5, "{name}: eval face mean {face:.3} mm");
        // The goal is 20 s in release on this machine; a loose bound for a loaded CI.
        assert!(secs < 60.0, "{name}: {secs:.1} s");
    }
}

/// A model sample, remeshed (vertex clustering at 1.5 mm) so that nothing of its
/// topology is left, is registered back: each registered vertex lands within 2 mm
/// (mean over the face region) of the sample's own vertex — the true correspondence.
#[test]
fn re_registers_a_remeshed_model_sample_within_two_millimetres() {
    let Some(home) = installed_home() else { return };
    let dir = tempfile::tempdir().unwrap();
    let sample = dir.path().join("sample.obj");
    let o = hifihead(&["model", "sample", "--seed", "7", "-o", s(&sample)], &home);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let truth = obj_vertices(&sample);
    let mesh = hifihead_export::read_mesh(&sample).unwrap();
    let remeshed = remesh(&mesh, 0.0015);
    let scan = dir.path().join("remeshed.obj");
    hifihead_export::write_mesh(&scan, &remeshed).unwrap();
    let out = dir.path().join("reg.obj");
    // The model's head ends 4 cm below the jaw, too short a neck for the up/down
    // rule: its axes (the head frame) are given.
    let o = hifihead(&["model", "register", s(&scan), "-o", s(&out), "--up", "+y", "--forward", "+z", "--json"], &home);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let got = obj_vertices(&out);
    assert_eq!(got.len(), truth.len());
    let store = hifihead_assets::AssetStore::open(Some(PathBuf::from(&home))).unwrap();
    let model = hifihead_morph::MorphableModel::load(&hifihead_builder::default_model_path(&store)).unwrap();
    let face = model.regions.get("face").unwrap();
    let d: Vec<f64> = (0..got.len())
        .filter(|&i| face.weights[i] > 0.5)
        .map(|i| ((0..3).map(|a| (got[i][a] - truth[i][a]).powi(2)).sum::<f64>()).sqrt() * 1e3)
        .collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let eyes = model.regions.get("eyes").unwrap();
    let mouth = model.regions.get("mouth").unwrap();
    let outside: Vec<f64> = (0..got.len())
        .filter(|&i| face.weights[i] > 0.5 && eyes.weights[i] <= 0.5 && mouth.weights[i] <= 0.5)
        .map(|i| ((0..3).map(|a| (got[i][a] - truth[i][a]).powi(2)).sum::<f64>()).sqrt() * 1e3)
        .collect();
    eprintln!(
        "correspondence error outside the eyes and mouth regions {:.3} mm",
        outside.iter().sum::<f64>() / outside.len() as f64
    );
    eprintln!(
        "remeshed sample ({} vertices): correspondence error {mean:.3} mm (face region)",
        remeshed.positions.len()
    );
    assert!(mean <= 2.0, "correspondence error {mean:.3} mm");
}

/// Exit 1 for a scan that cannot be registered (too few points; a sphere: no head,
/// no face), exit 2 for an unreadable file or landmark file, each saying why.
#[test]
fn refuses_unusable_scans_with_the_reason() {
    let Some(home) = installed_home() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.obj");
    let bad = dir.path().join("bad.obj");
    std::fs::write(&bad, "v 0 0 zero\nf 1 2 3\n").unwrap();
    let o = hifihead(&["model", "register", s(&bad), "-o", s(&out)], &home);
    assert_eq!(code(&o), 2, "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("bad.obj"), "{}", String::from_utf8_lossy(&o.stderr));

    let tiny = dir.path().join("tiny.obj");
    std::fs::write(&tiny, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n").unwrap();
    let o = hifihead(&["model", "register", s(&tiny), "-o", s(&out)], &home);
    assert_eq!(code(&o), 1, "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("too few points"), "{}", String::from_utf8_lossy(&o.stderr));

    // A UV sphere of 0.1 m radius: enough points, no face.
    let mut text = String::new();
    let (nu, nv) = (48, 24);
    for j in 0..=nv {
        for i in 0..nu {
            let (th, ph) =
                (std::f64::consts::PI * j as f64 / nv as f64, 2.0 * std::f64::consts::PI * i as f64 / nu as f64);
            text += &format!("v {} {} {}\n", 0.1 * th.sin() * ph.cos(), 0.1 * th.cos(), 0.1 * th.sin() * ph.sin());
        }
    }
    for j in 0..nv {
        for i in 0..nu {
            let a = j * nu + i + 1;
            let b = j * nu + (i + 1) % nu + 1;
            text += &format!("f {a} {b} {}\nf {a} {} {}\n", b + nu, b + nu, a + nu);
        }
    }
    let sphere = dir.path().join("sphere.obj");
    std::fs::write(&sphere, text).unwrap();
    let o = hifihead(&["model", "register", s(&sphere), "-o", s(&out)], &home);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(code(&o), 1, "{err}");
    assert!(err.contains("scan registration") && (err.contains("no face") || err.contains("cannot orient")), "{err}");

    let lm = dir.path().join("lm.json");
    std::fs::write(&lm, "[[0, 0, 0]]").unwrap();
    let o = hifihead(&["model", "register", s(&sphere), "-o", s(&out), "--landmarks", s(&lm)], &home);
    assert_eq!(code(&o), 2, "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!out.exists());
}
