//! Importers on synthetic fixtures in exactly the HiFi3D / BFM 2009 layouts (written
//! by our MAT writer), and on the real HiFi3D topology when `shared/data` has it.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use hifihead_morph::import::{bfm, hifi3d, Units};
use hifihead_morph::mat5::{write, MatArray, NumData};
use hifihead_morph::{MorphError, MorphableModel};

/// Column-major data of a row-major `rows × cols` matrix.
fn col_major(rows: usize, cols: usize, row_major: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; rows * cols];
    for i in 0..rows {
        for j in 0..cols {
            out[j * rows + i] = row_major[i * cols + j];
        }
    }
    out
}

fn f64m(name: &str, rows: usize, cols: usize, row_major: &[f64]) -> MatArray {
    MatArray::f64_matrix(name, rows, cols, col_major(rows, cols, row_major))
}

fn i32m(name: &str, rows: usize, cols: usize, row_major: &[i64]) -> MatArray {
    let cm = col_major(rows, cols, &row_major.iter().map(|&x| x as f64).collect::<Vec<_>>());
    MatArray::numeric(name, vec![rows, cols], NumData::I32(cm.iter().map(|&x| x as i32).collect()))
}

/// The toy model's σ-scaled basis as K rows of 3N (HiFi3D layout), in `unit` per metre.
fn scaled_rows(m: &MorphableModel, per_metre: f64) -> Vec<f64> {
    let (k, r) = (m.shape.components(), m.shape.rows());
    let mut out = vec![0.0; k * r];
    for c in 0..k {
        for i in 0..r {
            out[c * r + i] = m.shape.basis[i * k + c] as f64 * m.shape.sigma[c] as f64 * per_metre;
        }
    }
    out
}

/// HiFi3D-layout shape arrays for a model (cm, 0-based, K × 3N σ-scaled rows).
fn hifi3d_arrays(m: &MorphableModel, keypoints: &[i64]) -> Vec<MatArray> {
    let n = m.vertex_count();
    let mu: Vec<f64> = m.mean.iter().flatten().map(|&x| x as f64 * 100.0).collect();
    let t: Vec<i64> = m.topology.triangles.iter().flatten().map(|&i| i as i64).collect();
    let tv: Vec<i64> = m.topology.uv_triangles.iter().flatten().map(|&i| i as i64).collect();
    let vt: Vec<f64> = m.topology.uvs.iter().flat_map(|uv| [uv[0] as f64, 1.0 - uv[1] as f64]).collect();
    let k = m.shape.components();
    let mut kp = keypoints.to_vec();
    kp.resize(86, 0);
    vec![
        f64m("mu_shape", 1, 3 * n, &mu),
        f64m("basis_shape", k, 3 * n, &scaled_rows(m, 100.0)),
        i32m("tri", m.triangle_count(), 3, &t),
        i32m("tri_vt", m.triangle_count(), 3, &tv),
        f64m("vt_list", m.topology.uvs.len(), 2, &vt),
        i32m("keypoints", 1, 86, &kp),
        f64m("mask_face", 1, n, &m.regions.get("face").unwrap().weights.iter().map(|&w| w as f64).collect::<Vec<_>>()),
    ]
}

fn same_topology(a: &hifihead_morph::Topology, b: &hifihead_morph::Topology) -> bool {
    a.triangles == b.triangles
        && a.uv_triangles == b.uv_triangles
        && a.uvs.len() == b.uvs.len()
        && a.uvs.iter().zip(&b.uvs).all(|(p, q)| (p[0] - q[0]).abs() < 1e-6 && (p[1] - q[1]).abs() < 1e-6)
}

fn close(a: &[[f32; 3]], b: &[[f32; 3]], tol: f32) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(p, q)| (0..3).all(|k| (p[k] - q[k]).abs() <= tol))
}

#[test]
fn hifi3d_synthetic_fixture_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let toy = MorphableModel::toy();
    let kp: Vec<i64> = toy.landmarks.points.iter().map(|p| p.vertices[0] as i64).collect();
    let shape = dir.path().join("AI-NExT-Shape.mat");
    write(&shape, &hifi3d_arrays(&toy, &kp), true).unwrap();

    // Albedo: 40 texels of a 512² map listed out of order, 2 components, 0–255.
    let p = 40usize;
    let texels: Vec<(usize, usize)> = (0..p).map(|j| ((j * 37) % 97 + 3, (j * 11) % 13 + 100)).collect();
    let mu: Vec<f64> = (0..3 * p).map(|i| 100.0 + (i % 50) as f64).collect();
    let mut basis = vec![0.0; 3 * p * 2]; // 3P × K, unit columns
    for r in 0..3 * p {
        basis[r * 2] = if r % 3 == 0 { 1.0 / (p as f64).sqrt() } else { 0.0 };
        basis[r * 2 + 1] = if r % 3 == 1 { 1.0 / (p as f64).sqrt() } else { 0.0 };
    }
    let idx: Vec<i64> = texels.iter().flat_map(|&(y, x)| [y as i64, x as i64]).collect();
    let albedo = dir.path().join("AI-NExT-Albedo-Global.mat");
    write(
        &albedo,
        &[
            f64m("mu", 1, 3 * p, &mu),
            f64m("basis", 3 * p, 2, &basis),
            f64m("sigma", 1, 2, &[25.5, 12.75]),
            i32m("indices", p, 2, &idx),
        ],
        false,
    )
    .unwrap();

    let m = hifi3d::import(&shape, Some(&albedo), &hifi3d::Hifi3dOptions::default()).unwrap();
    assert_eq!(m.metadata["import"]["units"], "centimetres");
    assert!(close(&m.mean, &toy.mean, 1e-6));
    assert!(same_topology(&m.topology, &toy.topology));
    for c in [[1.0f32, 0.0, 0.0, 0.0, 0.0], [0.3, -2.0, 1.0, 0.5, -1.0]] {
        assert!(close(&m.shape(&c), &toy.shape(&c), 1e-6));
    }
    assert!(m.shape.sigma.iter().zip(&toy.shape.sigma).all(|(a, b)| (a - b).abs() < 1e-7));
    for (l, (a, b)) in m.landmarks.points.iter().zip(&toy.landmarks.points).enumerate() {
        assert_eq!(a.vertices[0], b.vertices[0], "landmark {l}");
    }
    assert!(m.regions.get("face").unwrap().weights == toy.regions.get("face").unwrap().weights);
    match &m.source {
        hifihead_morph::ModelSource::Imported { format, files } => {
            assert_eq!(format, "hifi3d");
            assert_eq!(files.len(), 2);
        }
        s => panic!("{s:?}"),
    }
    // Albedo: sorted texels, sRGB / 255, σ = sigma × ‖column‖ / 255.
    let a = m.albedo.as_ref().unwrap();
    assert_eq!(a.size, 512);
    assert_eq!(a.texel_count(), p);
    assert!((a.basis.sigma[0] - 0.1).abs() < 1e-6 && (a.basis.sigma[1] - 0.05).abs() < 1e-6);
    let img = a.image(&[1.0, 0.0]);
    let (y, x) = texels[5];
    let t = 3 * (y * 512 + x);
    let col = 1.0 / (p as f64).sqrt() as f32;
    assert!((img[t] - (mu[15] as f32 / 255.0 + 0.1 * col)).abs() < 1e-5, "{} vs {}", img[t], mu[15] / 255.0);
    assert!((img[t + 1] - mu[16] as f32 / 255.0).abs() < 1e-6);
    // The imported model saves and loads.
    let out = dir.path().join("imported.hhm");
    m.save(&out).unwrap();
    assert_eq!(MorphableModel::load(&out).unwrap(), m);
}

#[test]
fn hifi3d_layout_variants() {
    let dir = tempfile::tempdir().unwrap();
    let toy = MorphableModel::toy();
    let n = toy.vertex_count();
    let k = toy.shape.components();
    let mut arrays = hifi3d_arrays(&toy, &[0; 68]);
    // 3N × K basis, 1-based triangles with the opposite winding, metres given explicitly.
    let rows = scaled_rows(&toy, 1.0);
    let transposed: Vec<f64> = (0..3 * n * k).map(|i| rows[(i % k) * 3 * n + i / k]).collect();
    arrays[0] = f64m("mu_shape", 3 * n, 1, &toy.mean.iter().flatten().map(|&x| x as f64).collect::<Vec<_>>());
    arrays[1] = f64m("basis_shape", 3 * n, k, &transposed);
    let t: Vec<i64> =
        toy.topology.triangles.iter().flat_map(|t| [t[0] as i64 + 1, t[2] as i64 + 1, t[1] as i64 + 1]).collect();
    arrays[2] = i32m("tri", toy.triangle_count(), 3, &t);
    let tv: Vec<i64> =
        toy.topology.uv_triangles.iter().flat_map(|t| [t[0] as i64 + 1, t[2] as i64 + 1, t[1] as i64 + 1]).collect();
    arrays[3] = i32m("tri_vt", toy.triangle_count(), 3, &tv);
    let mut kp = vec![1i64; 86];
    kp[0] = n as i64; // 1-based last vertex
    arrays[5] = i32m("keypoints", 1, 86, &kp);
    let shape = dir.path().join("variant.mat");
    write(&shape, &arrays, false).unwrap();
    let opts = hifi3d::Hifi3dOptions { units: Units::Metres, ..Default::default() };
    let m = hifi3d::import(&shape, None, &opts).unwrap();
    assert!(same_topology(&m.topology, &toy.topology), "winding restored, 1-based indices converted");
    assert!(close(&m.shape(&[1.0, 1.0, 1.0, 1.0, 1.0]), &toy.shape(&[1.0, 1.0, 1.0, 1.0, 1.0]), 1e-6));
    assert_eq!(m.landmarks.points[0].vertices[0] as usize, n - 1);
    assert_eq!(m.metadata["import"]["topology"]["winding_flipped"], true);
}

#[test]
fn hifi3d_errors_name_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let toy = MorphableModel::toy();
    let p = dir.path().join("bad.mat");
    let base = hifi3d_arrays(&toy, &[0; 68]);
    let cases: Vec<(&str, Vec<MatArray>)> = vec![
        ("mu_shape", base.iter().filter(|a| a.name != "mu_shape").cloned().collect()),
        ("basis_shape", {
            let mut a = base.clone();
            a[1] = f64m("basis_shape", 2, 7, &[0.0; 14]);
            a
        }),
        ("tri", {
            let mut a = base.clone();
            a[2] = i32m("tri", 1, 3, &[0, 1, 100_000]);
            a
        }),
        ("keypoints", {
            let mut a = base.clone();
            a[5] = i32m("keypoints", 1, 3, &[0, 1, 2]);
            a
        }),
    ];
    for (what, arrays) in cases {
        write(&p, &arrays, false).unwrap();
        match hifi3d::import(&p, None, &Default::default()) {
            Err(MorphError::Import { reason, .. }) => assert!(reason.contains(what), "{what}: {reason}"),
            other => panic!("{what}: expected an import error, got {other:?}"),
        }
    }
    std::fs::write(&p, b"not a mat file").unwrap();
    assert!(matches!(hifi3d::import(&p, None, &Default::default()), Err(MorphError::Mat(_))));
}

#[test]
fn bfm_synthetic_fixture() {
    let dir = tempfile::tempdir().unwrap();
    let toy = MorphableModel::toy();
    let n = toy.vertex_count();
    let k = toy.shape.components();
    let mu: Vec<f64> = toy.mean.iter().flatten().map(|&x| x as f64 * 1000.0).collect();
    let pc: Vec<f64> = toy.shape.basis.iter().map(|&x| x as f64).collect(); // 3N × K unit columns
    let ev: Vec<f64> = toy.shape.sigma.iter().map(|&s| s as f64 * 1000.0).collect();
    // BFM's tl is 1-based; write it with the opposite winding to exercise the fix.
    let tl: Vec<f64> =
        toy.topology.triangles.iter().flat_map(|t| [t[0] as f64 + 1.0, t[2] as f64 + 1.0, t[1] as f64 + 1.0]).collect();
    let path = dir.path().join("01_MorphableModel.mat");
    write(
        &path,
        &[
            f64m("shapeMU", 3 * n, 1, &mu),
            f64m("shapePC", 3 * n, k, &pc),
            f64m("shapeEV", k, 1, &ev),
            f64m("tl", toy.triangle_count(), 3, &tl),
            f64m("texMU", 3 * n, 1, &vec![128.0; 3 * n]),
        ],
        false,
    )
    .unwrap();
    let m = bfm::import(&path, None).unwrap();
    assert!(close(&m.mean, &toy.mean, 1e-6));
    assert_eq!(m.topology.triangles, toy.topology.triangles);
    assert!(m.topology.uvs.is_empty());
    let c = [0.5f32, -1.0, 2.0, 0.0, 1.0];
    assert!(close(&m.shape(&c), &toy.shape(&c), 1e-6));
    assert_eq!(m.metadata["import"]["tl_base"], "one");
    assert_eq!(m.metadata["import"]["winding_flipped"], true);
    assert_eq!(m.metadata["import"]["not_imported"].as_array().unwrap().len(), 1);
    assert_eq!(m.landmarks.provenance, hifihead_morph::LandmarkProvenance::None);
    // A missing variable is named.
    write(&path, &[f64m("shapeMU", 3 * n, 1, &mu)], false).unwrap();
    match bfm::import(&path, None) {
        Err(MorphError::Import { reason, .. }) => assert!(reason.contains("shapePC"), "{reason}"),
        other => panic!("{other:?}"),
    }
}

// ---------------------------------------------------------------------------
// The real HiFi3D topology
// ---------------------------------------------------------------------------

fn topology_dir() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/hifi3d-topology");
    if d.join("HIFI3D.obj").exists() {
        Some(d)
    } else {
        hifihead_assets::skip_or_fail(format_args!("{} absent", d.display()));
        None
    }
}

/// Test helper: the positions, UVs and quads (v, vt index pairs) of an OBJ file.
fn read_obj(path: &Path) -> (Vec<[f64; 3]>, Vec<[f64; 2]>, Vec<Vec<(usize, usize)>>) {
    let (mut v, mut vt, mut f) = (Vec::new(), Vec::new(), Vec::new());
    for line in std::fs::read_to_string(path).unwrap().lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let x: Vec<f64> = it.take(3).map(|s| s.parse().unwrap()).collect();
                v.push([x[0], x[1], x[2]]);
            }
            Some("vt") => {
                let x: Vec<f64> = it.take(2).map(|s| s.parse().unwrap()).collect();
                vt.push([x[0], x[1]]);
            }
            Some("f") => f.push(
                it.map(|c| {
                    let mut p = c.split('/');
                    (p.next().unwrap().parse::<usize>().unwrap() - 1, p.next().unwrap().parse::<usize>().unwrap() - 1)
                })
                .collect(),
            ),
            _ => {}
        }
    }
    (v, vt, f)
}

#[test]
fn hifi3d_real_topology() {
    let Some(dir) = topology_dir() else { return };
    let (v, vt, faces) = read_obj(&dir.join("HIFI3D.obj"));
    assert_eq!(v.len(), 20_481);
    let n = v.len();
    // Quads split as (a, b, c), (a, c, d): the split that REALY's triangle indices use.
    let (mut tri, mut tri_vt) = (Vec::new(), Vec::new());
    for f in &faces {
        for (a, b, c) in [(0, 1, 2), (0, 2, 3)] {
            tri.extend([f[a].0 as i64, f[b].0 as i64, f[c].0 as i64]);
            tri_vt.extend([f[a].1 as i64, f[b].1 as i64, f[c].1 as i64]);
        }
    }
    let t = tri.len() / 3;
    // The REALY keypoints are all at triangle corners: take the corner with weight 1 as
    // the `keypoints` vertex list of the synthetic AI-NExT-Shape.mat.
    let kp_path = dir.join("HIFI3D_keypoints.txt");
    let bary: Vec<[f64; 3]> = serde_json::from_str(std::fs::read_to_string(&kp_path).unwrap().trim()).unwrap();
    assert_eq!(bary.len(), 85);
    let kp: Vec<i64> = bary
        .iter()
        .map(|&[ti, b1, b2]| {
            let c = if b1 == 1.0 {
                0
            } else if b2 == 1.0 {
                1
            } else {
                2
            };
            tri[3 * ti as usize + c]
        })
        .collect();
    // A synthetic 3-component basis over the real mesh: widen, lengthen, push the nose.
    let mu: Vec<f64> = v.iter().flatten().copied().collect();
    let mut basis = vec![0.0; 3 * 3 * n];
    for (i, p) in v.iter().enumerate() {
        basis[3 * i] = 0.05 * p[0];
        basis[3 * n + 3 * i + 1] = 0.05 * p[1];
        basis[2 * 3 * n + 3 * i + 2] = 0.5 * (-(p[0] * p[0] + (p[1] - 0.5) * (p[1] - 0.5)) / 4.0).exp();
    }
    let vt_rows: Vec<f64> = vt.iter().flatten().copied().collect();
    let mut kp86 = kp.clone();
    kp86.push(0);
    let arrays = vec![
        f64m("mu_shape", 1, 3 * n, &mu),
        f64m("basis_shape", 3, 3 * n, &basis),
        i32m("tri", t, 3, &tri),
        i32m("tri_vt", t, 3, &tri_vt),
        f64m("vt_list", vt.len(), 2, &vt_rows),
        i32m("keypoints", 1, 86, &kp86),
    ];
    let tmp = tempfile::tempdir().unwrap();
    let shape = tmp.path().join("AI-NExT-Shape.mat");
    write(&shape, &arrays, true).unwrap();

    for bary_file in [None, Some(kp_path.clone())] {
        let opts = hifi3d::Hifi3dOptions { keypoints_bary: bary_file.clone(), ..Default::default() };
        let m = hifi3d::import(&shape, None, &opts).unwrap();
        assert_eq!(m.vertex_count(), 20_481);
        assert_eq!(m.triangle_count(), 40_832);
        assert_eq!(m.metadata["import"]["units"], "centimetres");
        assert_eq!(
            m.metadata["import"]["topology"]["winding_flipped"],
            serde_json::Value::Null,
            "HiFi3D winding is outward"
        );
        let l = m.landmarks_3d(&m.mean, None);
        // The nose tip (30) is the most forward landmark and on the midline.
        let front = (0..68).max_by(|&a, &b| l[a][2].total_cmp(&l[b][2])).unwrap();
        assert_eq!(front, 30, "{bary_file:?}");
        assert!(l[30][0].abs() < 0.002);
        // Subject's right eye outer corner (36) at −X, left (45) at +X; ~9 cm apart.
        assert!(l[36][0] < -0.03 && l[45][0] > 0.03);
        let eye = ((l[36][0] - l[45][0]).powi(2) + (l[36][1] - l[45][1]).powi(2)).sqrt();
        assert!((0.08..0.11).contains(&eye), "outer eye corners {eye} m apart");
        // Mirror symmetry of pairs, chin (8) lowest of the jaw, mouth below the nose.
        for (a, b) in [(0, 16), (36, 45), (39, 42), (48, 54), (31, 35), (17, 26)] {
            let d = (l[a][0] + l[b][0]).abs() + (l[a][1] - l[b][1]).abs() + (l[a][2] - l[b][2]).abs();
            assert!(d < 0.003, "pair {a}/{b} not symmetric ({d} m)");
        }
        assert!((0..17).all(|j| l[8][1] <= l[j][1]));
        assert!(l[51][1] < l[33][1] && l[57][1] < l[51][1]);
        // Normals at the nose tip face +Z (winding is counter-clockwise from outside).
        let mesh = m.to_trimesh(&m.mean);
        let nose_v = m.landmarks.points[30].vertices[0] as usize;
        assert!(mesh.normals[nose_v][2] > 0.7, "{:?}", mesh.normals[nose_v]);
        // Jaw lines: every contour point but the chin slides; turning the head to the
        // subject's left (+yaw) moves the right-side contour (0) towards the ear.
        let lines = &m.landmarks.jaw_candidates;
        assert_eq!(lines.len(), 17);
        assert!(
            (0..17).filter(|&j| j != 8).all(|j| lines[j].len() >= 3),
            "{:?}",
            lines.iter().map(|l| l.len()).collect::<Vec<_>>()
        );
        let frontal = hifihead_core::Pose::head_from_yaw_pitch_roll_deg(0.0, 0.0, 0.0, [0.0, 0.0, 0.5]);
        let turned = hifihead_core::Pose::head_from_yaw_pitch_roll_deg(40.0, 0.0, 0.0, [0.0, 0.0, 0.5]);
        let f = m.landmarks_3d(&m.mean, Some(&frontal));
        let t = m.landmarks_3d(&m.mean, Some(&turned));
        eprintln!("contour 0: {:?} → {:?}; 16: {:?} → {:?}", f[0], t[0], f[16], t[16]);
        assert!(
            (0..3).map(|a| (f[0][a] - l[0][a]).abs()).sum::<f32>() < 0.02,
            "frontal contour stays near the keypoint"
        );
        assert!(t[16][2] > f[16][2] + 0.005 && t[16][0] < f[16][0], "contour 16 should slide inwards");
        assert!(t[0][2] <= f[0][2] + 1e-6, "contour 0 must not slide forwards");
        assert!((f[8][0] - t[8][0]).abs() < 1e-6, "the chin does not slide");
        // UVs in [0, 1] after the v flip.
        assert!(m.topology.uvs.iter().flatten().all(|&x| (-1e-6..=1.0 + 1e-6).contains(&x)));
    }
}

/// Real-size HiFi3D shape file (20,481 vertices × 500 components, 246 MB of doubles):
/// prints write/import/save/load times. Run by hand: `-- --ignored --nocapture`.
#[test]
#[ignore = "slow: writes and imports a 246 MB MAT file"]
fn real_size_import_timing() {
    let (n, k) = (20_481usize, 500usize);
    let toy_tri: Vec<i64> = (0..n as i64 - 2).flat_map(|i| [i, i + 1, i + 2]).collect();
    let mu: Vec<f64> = (0..3 * n)
        .map(|i| ((i * 7919) % 1000) as f64 / 100.0 - 5.0 + if i % 3 == 0 { (i % 31) as f64 } else { 0.0 })
        .collect();
    let mut basis = vec![0.0f64; k * 3 * n];
    for (i, b) in basis.iter_mut().enumerate() {
        *b = (((i as u64).wrapping_mul(2_654_435_761) % 2001) as f64 - 1000.0) * 1e-5;
    }
    let tmp = tempfile::tempdir().unwrap();
    let shape = tmp.path().join("AI-NExT-Shape.mat");
    let t0 = std::time::Instant::now();
    write(
        &shape,
        &[
            MatArray::f64_matrix("mu_shape", 1, 3 * n, mu),
            MatArray::f64_matrix("basis_shape", k, 3 * n, basis),
            i32m("tri", toy_tri.len() / 3, 3, &toy_tri),
        ],
        false,
    )
    .unwrap();
    let t1 = std::time::Instant::now();
    let opts = hifi3d::Hifi3dOptions { units: Units::Centimetres, ..Default::default() };
    let m = hifi3d::import(&shape, None, &opts).unwrap();
    let t2 = std::time::Instant::now();
    let out = tmp.path().join("m.safetensors");
    m.save(&out).unwrap();
    let t3 = std::time::Instant::now();
    let back = MorphableModel::load(&out).unwrap();
    let t4 = std::time::Instant::now();
    let _ = MorphableModel::load_with(&out, hifihead_morph::LoadOptions { verify_checksums: false }).unwrap();
    let t5 = std::time::Instant::now();
    let c = vec![1.0f32; k];
    let _ = back.shape(&c);
    let t6 = std::time::Instant::now();
    eprintln!(
        "write {:.2} s, import {:.2} s, save {:.2} s, load {:.3} s (unverified {:.3} s), shape(500 comps) {:.3} s",
        (t1 - t0).as_secs_f64(),
        (t2 - t1).as_secs_f64(),
        (t3 - t2).as_secs_f64(),
        (t4 - t3).as_secs_f64(),
        (t5 - t4).as_secs_f64(),
        (t6 - t5).as_secs_f64()
    );
}
