//! Evaluation integrity (issue 15, point 5): a capture is not a result, the result's
//! landmarks start the alignment, the area-weighted mean, and the reverse direction
//! that shows spurious geometry. Small meshes built here; no generator.
#![allow(clippy::unwrap_used)]

use hifihead_core::TriMesh;
use hifihead_eval::{evaluate, evaluate_geometry, io, EvalError, EvalOptions, EvalRequest, GroundTruth, Prediction};
use nalgebra::{Rotation3, Vector3};

/// A UV sphere of radius `r` around `c` with `n` rings and `2n` segments; `nose`
/// adds a Gaussian bump of that height (m) on the +Z pole.
fn sphere(n: usize, r: f64, c: [f64; 3], nose: f64) -> TriMesh {
    let mut pos = vec![];
    for j in 0..=n {
        let th = std::f64::consts::PI * j as f64 / n as f64;
        for i in 0..2 * n {
            let ph = std::f64::consts::PI * i as f64 / n as f64;
            let d = [th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()];
            let bump = if d[2] > 0.0 { nose * (-(d[0] * d[0] + d[1] * d[1]) / 0.3f64.powi(2)).exp() } else { 0.0 };
            let rr = r + bump;
            pos.push([(c[0] + rr * d[0]) as f32, (c[1] + rr * d[1]) as f32, (c[2] + rr * d[2]) as f32]);
        }
    }
    let mut tris = vec![];
    let m = 2 * n as u32;
    for j in 0..n as u32 {
        for i in 0..m {
            let a = j * m + i;
            let b = j * m + (i + 1) % m;
            tris.push([a, b, a + m]);
            tris.push([b, b + m, a + m]);
        }
    }
    TriMesh::new(pos, tris)
}

/// `a` with `b` appended (one mesh, two parts).
fn join(a: &TriMesh, b: &TriMesh) -> TriMesh {
    let off = a.positions.len() as u32;
    let mut pos = a.positions.clone();
    pos.extend_from_slice(&b.positions);
    let mut tris = a.triangles.clone();
    tris.extend(b.triangles.iter().map(|t| [t[0] + off, t[1] + off, t[2] + off]));
    TriMesh::new(pos, tris)
}

/// A head-like sphere (9 cm, a 2.5 cm nose), its face region (z > 2 cm) and 68
/// "landmarks" (face vertices spread over the region).
fn head() -> (TriMesh, Vec<u32>, Vec<[f64; 3]>) {
    let m = sphere(32, 0.09, [0.0; 3], 0.025);
    let face: Vec<u32> = (0..m.positions.len() as u32).filter(|&i| m.positions[i as usize][2] > 0.02).collect();
    let lm = (0..68)
        .map(|k| {
            let p = m.positions[face[k * face.len() / 68] as usize];
            [p[0] as f64, p[1] as f64, p[2] as f64]
        })
        .collect();
    (m, face, lm)
}

fn moved(m: &TriMesh, rot: &Rotation3<f64>, t: Vector3<f64>) -> TriMesh {
    let mut out = m.clone();
    for p in &mut out.positions {
        let q = rot * Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) + t;
        *p = [q[0] as f32, q[1] as f32, q[2] as f32];
    }
    out.normals.clear();
    out
}

/// 68 fixed, non-degenerate points: identical on both sides, they pin the alignment
/// to the identity.
fn fixed_landmarks() -> Vec<[f64; 3]> {
    (0..68).map(|k| [(k as f64 * 0.7).cos() * 0.05, k as f64 * 0.001, (k as f64 * 0.7).sin() * 0.05]).collect()
}

#[test]
fn a_capture_folder_is_not_a_result() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    let (m, face, lm) = head();
    let w = hifihead_capture::gt::GroundTruthWriter::create(&cap).unwrap();
    w.write_mesh(&m).unwrap();
    w.write_face_mask(&face).unwrap();
    w.write_landmarks3d(Some(&lm)).unwrap();
    // A folder with gt/mesh.obj is a capture even before capture.json is written.
    for with_json in [false, true] {
        if with_json {
            std::fs::write(cap.join("capture.json"), b"{}").unwrap();
        }
        let e = evaluate(&EvalRequest::new(&cap, &cap)).unwrap_err();
        assert!(matches!(&e, EvalError::CaptureAsResult { path } if path == &cap), "{e:?}");
        assert!(e.is_bad_input());
        let msg = e.to_string();
        assert!(msg.contains(&cap.display().to_string()) && msg.contains("a result is"), "{msg}");
    }
    // A folder without a result mesh.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let e = evaluate(&EvalRequest::new(&empty, &cap)).unwrap_err();
    assert!(matches!(&e, EvalError::NoResult { .. }) && e.is_bad_input(), "{e:?}");
    assert!(e.to_string().contains("avatar.obj") && e.to_string().contains("a result is"), "{e}");
    // Nothing was scored, nothing written.
    assert!(!cap.join("eval_heatmap.png").exists());
}

#[test]
fn the_results_landmarks_start_the_alignment() {
    let (m, face, lm) = head();
    // Turned away (180° yaw, 25° pitch) and shifted 20 cm: the nose tips do not say
    // which way the face looks, and ICP from there settles on the back of the head.
    let rot = Rotation3::from_euler_angles(0.44, std::f64::consts::PI, 0.0);
    let t = Vector3::new(0.05, -0.03, 0.2);
    let pm = moved(&m, &rot, t);
    let plm: Vec<[f64; 3]> = lm
        .iter()
        .map(|p| {
            let q = rot * Vector3::from(*p) + t;
            [q[0], q[1], q[2]]
        })
        .collect();
    let gt = GroundTruth { mesh: m.clone(), face: face.clone(), landmarks: Some(lm.clone()), albedo: None };
    let opts = EvalOptions::default();
    let without =
        evaluate_geometry(&gt, &Prediction { mesh: pm.clone(), landmarks: None, albedo: None }, &opts).unwrap();
    assert_eq!(without.report.alignment, "icp");
    assert!(
        (without.gt_to_pred.rotation - rot.into_inner()).norm() > 0.5 && without.report.mean_mm > 1.0,
        "ICP from the nose tips should not recover this: {:?}",
        without.report
    );
    let with =
        evaluate_geometry(&gt, &Prediction { mesh: pm.clone(), landmarks: Some(plm.clone()), albedo: None }, &opts)
            .unwrap();
    assert_eq!(with.report.alignment, "landmarks+icp");
    assert!(with.report.mean_mm < 0.05, "{:?}", with.report);
    assert!((with.gt_to_pred.rotation - rot.into_inner()).norm() < 1e-3);

    // The same through the files: landmarks3d.json beside the result's avatar.obj.
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    let w = hifihead_capture::gt::GroundTruthWriter::create(&cap).unwrap();
    w.write_mesh(&m).unwrap();
    w.write_face_mask(&face).unwrap();
    w.write_landmarks3d(Some(&lm)).unwrap();
    let res = dir.path().join("result");
    std::fs::create_dir(&res).unwrap();
    hifihead_export::write_mesh(res.join("avatar.obj"), &pm).unwrap();
    std::fs::write(res.join(io::RESULT_LANDMARKS_FILE), serde_json::to_vec(&plm).unwrap()).unwrap();
    let pred = io::load_prediction(&res).unwrap();
    assert_eq!(pred.landmarks.as_ref().map(Vec::len), Some(68));
    let e = evaluate(&EvalRequest::new(&res, &cap)).unwrap();
    assert_eq!(e.json["geometry"]["alignment"], "landmarks+icp");
    assert!(e.json["geometry"]["mean_mm"].as_f64().unwrap() < 0.05, "{}", e.json);
    // A malformed landmarks file is bad input naming the file.
    std::fs::write(res.join(io::RESULT_LANDMARKS_FILE), b"[[0, 0, 0]]").unwrap();
    let err = evaluate(&EvalRequest::new(&res, &cap)).unwrap_err();
    assert!(matches!(err, EvalError::ResultLandmarks { .. }) && err.is_bad_input(), "{err:?}");
    assert!(err.to_string().contains("landmarks3d.json"), "{err}");
}

#[test]
fn the_reverse_direction_catches_spurious_geometry() {
    let (m, face, _) = head();
    let lm = fixed_landmarks();
    let gt = GroundTruth { mesh: m.clone(), face, landmarks: Some(lm.clone()), albedo: None };
    let opts = EvalOptions::default();
    let plain =
        evaluate_geometry(&gt, &Prediction { mesh: m.clone(), landmarks: Some(lm.clone()), albedo: None }, &opts)
            .unwrap();
    // A 1 cm blob 3 cm in front of the nose tip (at z = 11.5 cm).
    let blob = sphere(10, 0.01, [0.0, 0.0, 0.145], 0.0);
    let with_blob = join(&m, &blob);
    let r = evaluate_geometry(&gt, &Prediction { mesh: with_blob, landmarks: Some(lm), albedo: None }, &opts).unwrap();
    eprintln!("plain {:?}\nblob {:?}", plain.report, r.report);
    // Forward: unchanged.
    assert!(plain.report.mean_mm < 0.01, "{:?}", plain.report);
    assert!((r.report.mean_mm - plain.report.mean_mm).abs() < 1e-6, "{:?}", r.report);
    // Reverse: every blob vertex counts, 2–4 cm from the face (a few result vertices
    // on the face region's rim, equally close to a face and a non-face triangle, may
    // fall either way).
    assert!(plain.report.reverse.mean_mm < 0.01, "{:?}", plain.report.reverse);
    let (n0, n1, nb) = (plain.report.reverse.count, r.report.reverse.count, blob.positions.len());
    assert!(n1 >= n0 + nb - 5 && n1 <= n0 + nb + 10, "{n0} + {nb} vs {n1}");
    assert!(r.report.reverse.mean_mm > 1.0, "{:?}", r.report.reverse);
    let doc = io::report_json(&r, None, None, None);
    assert!(doc["geometry"]["reverse"]["mean_mm"].as_f64().unwrap() > 1.0, "{doc}");
    assert_eq!(doc["geometry"]["reverse"]["points"], r.report.reverse.count);
}

#[test]
fn the_reverse_direction_ignores_what_a_cropped_ground_truth_lacks() {
    // The ground truth is the face cap only (an open mesh, like a cropped scan); the
    // result is the whole head. The back of the head and the rest beyond the crop's
    // edge project onto that edge and are left out.
    let (m, face, _) = head();
    let inside: Vec<bool> = m.positions.iter().map(|p| p[2] > 0.02).collect();
    let cap_tris: Vec<[u32; 3]> =
        m.triangles.iter().copied().filter(|t| t.iter().all(|&i| inside[i as usize])).collect();
    let cropped = TriMesh::new(m.positions.clone(), cap_tris);
    let lm = fixed_landmarks();
    let gt = GroundTruth { mesh: cropped, face: face.clone(), landmarks: Some(lm.clone()), albedo: None };
    let r = evaluate_geometry(
        &gt,
        &Prediction { mesh: m.clone(), landmarks: Some(lm), albedo: None },
        &EvalOptions::default(),
    )
    .unwrap();
    assert!(r.report.mean_mm < 0.01, "{:?}", r.report);
    assert!(r.report.reverse.mean_mm < 0.01, "{:?}", r.report.reverse);
    assert!(r.report.reverse.count > face.len() / 2 && r.report.reverse.count <= face.len(), "{:?}", r.report.reverse);
}

/// A regular icosahedron of radius `r`: every vertex has the same share of the area.
fn icosahedron(r: f64) -> TriMesh {
    let g = (1.0 + 5f64.sqrt()) / 2.0;
    let v = [
        [-1.0, g, 0.0],
        [1.0, g, 0.0],
        [-1.0, -g, 0.0],
        [1.0, -g, 0.0],
        [0.0, -1.0, g],
        [0.0, 1.0, g],
        [0.0, -1.0, -g],
        [0.0, 1.0, -g],
        [g, 0.0, -1.0],
        [g, 0.0, 1.0],
        [-g, 0.0, -1.0],
        [-g, 0.0, 1.0],
    ];
    let s = r / (1.0 + g * g).sqrt();
    let pos = v.iter().map(|p: &[f64; 3]| [(p[0] * s) as f32, (p[1] * s) as f32, (p[2] * s) as f32]).collect();
    let tris = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    TriMesh::new(pos, tris)
}

#[test]
fn the_area_weighted_mean() {
    let lm = fixed_landmarks();
    let opts = EvalOptions { no_icp: true, ..EvalOptions::default() };
    // Uniform: a small far triangle gives every vertex a different error; the weights
    // are all equal, so the two means agree.
    let ico = icosahedron(0.05);
    let far = TriMesh::new(vec![[0.3, 0.1, 0.2], [0.301, 0.1, 0.2], [0.3, 0.101, 0.2]], vec![[0, 1, 2]]);
    let gt = GroundTruth { mesh: ico, face: (0..12).collect(), landmarks: Some(lm.clone()), albedo: None };
    let r =
        evaluate_geometry(&gt, &Prediction { mesh: far, landmarks: Some(lm.clone()), albedo: None }, &opts).unwrap();
    assert!(r.report.std_mm > 10.0, "{:?}", r.report);
    assert!((r.report.area_weighted_mean_mm - r.report.mean_mm).abs() < 1e-6, "{:?}", r.report);

    // Non-uniform: a 10 × 2 cm strip meshed 1 mm apart on its left half and 1 cm on its
    // right, above the tilted plane z = −0.1 − 0.5 x: the error is linear in x, so its
    // surface mean is its value at the centre (x = 5 cm); the per-vertex mean leans
    // to the densely meshed left.
    let xs: Vec<f64> = (0..50).map(|i| i as f64 * 0.001).chain((0..=5).map(|i| 0.05 + i as f64 * 0.01)).collect();
    let ys = [0.0, 0.01, 0.02];
    let mut pos = vec![];
    for &y in &ys {
        for &x in &xs {
            pos.push([x as f32, y as f32, 0.0]);
        }
    }
    let nx = xs.len() as u32;
    let mut tris = vec![];
    for j in 0..ys.len() as u32 - 1 {
        for i in 0..nx - 1 {
            let a = j * nx + i;
            tris.push([a, a + 1, a + nx + 1]);
            tris.push([a, a + nx + 1, a + nx]);
        }
    }
    let strip = TriMesh::new(pos, tris);
    let z = |x: f64| (-0.1 - 0.5 * x) as f32;
    let plane = TriMesh::new(vec![[-1.0, -1.0, z(-1.0)], [2.0, -1.0, z(2.0)], [-1.0, 2.0, z(-1.0)]], vec![[0, 1, 2]]);
    let n = strip.positions.len() as u32;
    let gt = GroundTruth { mesh: strip, face: (0..n).collect(), landmarks: Some(lm.clone()), albedo: None };
    let r = evaluate_geometry(&gt, &Prediction { mesh: plane, landmarks: Some(lm), albedo: None }, &opts).unwrap();
    let expected = 1000.0 * (0.1 + 0.5 * 0.05) / 1.25f64.sqrt();
    assert!((r.report.area_weighted_mean_mm - expected).abs() < 1e-2, "{:?} vs {expected}", r.report);
    assert!(r.report.mean_mm < expected - 5.0, "{:?}", r.report);
    let doc = io::report_json(&r, None, None, None);
    assert!((doc["geometry"]["area_weighted_mean_mm"].as_f64().unwrap() - expected).abs() < 1e-2, "{doc}");
}
