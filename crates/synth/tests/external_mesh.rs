//! External meshes keep who they are (issue 15, point 3): metric size kept, units
//! changed only by a power of ten, orientation detected or given, degenerate meshes
//! refused with a typed error, open scans rendered.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use hifihead_core::TriMesh;
use hifihead_synth::{read_subject, synthesize, Axis, MeshFrameOptions, Subject, SynthError, SynthOptions, Unit};

fn data(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel);
    if p.is_file() {
        Some(p)
    } else {
        hifihead_assets::skip_or_fail(format_args!("{} absent", p.display()));
        None
    }
}

fn extents(p: &[[f32; 3]]) -> [f64; 3] {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for q in p {
        for a in 0..3 {
            lo[a] = lo[a].min(q[a] as f64);
            hi[a] = hi[a].max(q[a] as f64);
        }
    }
    [0, 1, 2].map(|a| hi[a] - lo[a])
}

fn max_dist(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(p, q)| (0..3).map(|k| ((p[k] - q[k]) as f64).powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max)
}

/// `p ↦ R p · scale` for a rotation given by rows.
fn transformed(mesh: &TriMesh, rows: [[f32; 3]; 3], scale: f32) -> TriMesh {
    let mut m = mesh.clone();
    for p in m.positions.iter_mut() {
        let o = *p;
        *p = rows.map(|r| scale * (r[0] * o[0] + r[1] * o[1] + r[2] * o[2]));
    }
    m.normals.clear();
    m
}

#[test]
fn ict_heads_keep_size_and_orientation_and_come_back_rotated_in_mm() {
    for i in 0..3 {
        let Some(path) = data(&format!("ict-heads/ict_1_{i}.obj")) else { return };
        let (mesh, _) = read_subject(&path).unwrap();
        let s = Subject::from_mesh(mesh.clone(), None, 1).unwrap();
        // Metres, Y up, +Z forward: size kept to 1e-6 and no rotation.
        let (e0, e1) = (extents(&mesh.positions), extents(&s.mesh.positions));
        for a in 0..3 {
            assert!((e0[a] - e1[a]).abs() < 1e-6, "ict_1_{i}: extent {a} {} → {}", e0[a], e1[a]);
        }
        assert!(s.notes.iter().any(|n| n.contains("orientation: up +y, forward +z")), "{:?}", s.notes);
        assert!(s.notes.iter().any(|n| n.starts_with("unit: m (detected")), "{:?}", s.notes);
        assert!(!s.notes.iter().any(|n| n.starts_with("rotated")), "{:?}", s.notes);
        // Only a translation: nose tip to (0, 0, 0.09).
        let d = [0, 1, 2].map(|k| s.mesh.positions[0][k] - mesh.positions[0][k]);
        let moved: Vec<[f32; 3]> = mesh.positions.iter().map(|p| [p[0] + d[0], p[1] + d[1], p[2] + d[2]]).collect();
        assert!(max_dist(&moved, &s.mesh.positions) < 1e-6);
        // Z-up (x, y, z) ↦ (x, −z, y) and facing −X (x, y, z) ↦ (−z, y, x), in millimetres.
        let zup = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]];
        let minus_x = [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]];
        for (name, rows) in [("z-up", zup), ("facing -x", minus_x)] {
            let r = Subject::from_mesh(transformed(&mesh, rows, 1000.0), None, 1).unwrap();
            assert!(r.notes.iter().any(|n| n.starts_with("unit: mm (detected")), "{name}: {:?}", r.notes);
            let d = max_dist(&r.mesh.positions, &s.mesh.positions);
            assert!(d < 1e-3, "ict_1_{i} {name}: {d} m from the original after normalisation; {:?}", r.notes);
        }
    }
}

#[test]
fn flags_override_unit_and_axes() {
    let Some(path) = data("ict-heads/ict_1_0.obj") else { return };
    let (mesh, _) = read_subject(&path).unwrap();
    let base = Subject::from_mesh(mesh.clone(), None, 1).unwrap();
    let zup = transformed(&mesh, [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]], 1.0);
    let opts = MeshFrameOptions {
        unit: Some(Unit::M),
        up: Some("+z".parse::<Axis>().unwrap()),
        forward: Some("-y".parse::<Axis>().unwrap()),
    };
    let s = Subject::from_mesh_with(zup, None, 1, &opts).unwrap();
    assert!(max_dist(&s.mesh.positions, &base.mesh.positions) < 1e-6);
    assert!(s.notes.iter().any(|n| n.contains("given by --up/--forward")), "{:?}", s.notes);
    assert!(s.notes.iter().any(|n| n.contains("given by --unit")), "{:?}", s.notes);
    // --unit cm: a hundredth of the size.
    let cm = Subject::from_mesh_with(
        mesh.clone(),
        None,
        1,
        &MeshFrameOptions { unit: Some(Unit::Cm), ..Default::default() },
    )
    .unwrap();
    let (a, b) = (extents(&base.mesh.positions), extents(&cm.mesh.positions));
    assert!((b[1] - 0.01 * a[1]).abs() < 1e-6, "{a:?} {b:?}");
    // Parallel axes are refused, and so are bad flag values.
    let bad = MeshFrameOptions { up: Some(Axis::new(1, false)), forward: Some(Axis::new(1, true)), unit: None };
    assert!(matches!(Subject::from_mesh_with(mesh, None, 1, &bad), Err(SynthError::Orientation(_))));
    assert!("w".parse::<Axis>().is_err() && "km".parse::<Unit>().is_err());
}

#[test]
fn lee_perry_smith_is_plausible() {
    let Some(path) = data("lee-perry-smith/LeePerrySmith.glb") else { return };
    let (mesh, tex) = read_subject(&path).unwrap();
    let s = Subject::from_mesh(mesh.clone(), tex, 1).unwrap();
    // Arbitrary units (~8.6 wide): no power of ten fits, the 0.15 m head width rule.
    assert!(s.notes.iter().any(|n| n.starts_with("unit: arbitrary")), "{:?}", s.notes);
    let e = extents(&s.mesh.positions);
    assert!(e[1] > 0.12 && e[1] < 0.5 && e[0] > 0.12 && e[0] < 0.4, "extents {e:?} m");
    // Detected as glTF's frame: the same as saying so.
    let given = MeshFrameOptions { up: Some(Axis::new(1, false)), forward: Some(Axis::new(2, false)), unit: None };
    let g = Subject::from_mesh_with(mesh, None, 1, &given).unwrap();
    assert!(max_dist(&s.mesh.positions, &g.mesh.positions) < 1e-6, "{:?}", s.notes);
    // Face forward: the most +z point is the nose tip, near the mid-plane, at the
    // top part; the mesh reaches further below the nose (chin, neck) than above.
    let tip = s.mesh.positions.iter().copied().max_by(|a, b| a[2].total_cmp(&b[2])).unwrap();
    assert!(tip[0].abs() < 0.01 && tip[1].abs() < 0.01 && (tip[2] - 0.09).abs() < 1e-4, "tip {tip:?}");
    let lo = s.mesh.positions.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min);
    let hi = s.mesh.positions.iter().map(|p| p[1]).fold(f32::NEG_INFINITY, f32::max);
    assert!(-lo > hi && hi > 0.03, "y from {lo} to {hi}");
}

fn sphere(n_lat: usize, n_lon: usize, r: [f32; 3]) -> TriMesh {
    let mut pos = vec![];
    for j in 0..=n_lat {
        let th = std::f32::consts::PI * j as f32 / n_lat as f32;
        for i in 0..n_lon {
            let ph = std::f32::consts::TAU * i as f32 / n_lon as f32;
            pos.push([r[0] * th.sin() * ph.cos(), r[1] * th.cos(), r[2] * th.sin() * ph.sin()]);
        }
    }
    let m = n_lon as u32;
    let mut tris = vec![];
    for j in 0..n_lat as u32 {
        for i in 0..m {
            let (a, b) = (j * m + i, j * m + (i + 1) % m);
            tris.push([a, a + m, b]);
            tris.push([b, a + m, b + m]);
        }
    }
    TriMesh::new(pos, tris)
}

#[test]
fn degenerate_meshes_are_refused_with_the_flags_in_the_message() {
    for (name, mesh) in [
        ("sphere", sphere(24, 48, [0.1, 0.1, 0.1])),
        ("flat disc", sphere(24, 48, [0.1, 0.0, 0.1])),
        ("ellipsoid", sphere(24, 48, [0.08, 0.12, 0.1])),
    ] {
        let e = Subject::from_mesh(mesh, None, 1).unwrap_err();
        assert!(matches!(e, SynthError::Orientation(_)), "{name}: {e}");
        assert!(e.is_bad_input());
        let msg = e.to_string();
        assert!(msg.contains("--up") && msg.contains("--forward"), "{name}: {msg}");
    }
}

#[test]
fn an_open_scan_without_the_back_of_the_head_renders() {
    let Some(path) = data("ict-heads/ict_1_1.obj") else { return };
    let (mut mesh, _) = read_subject(&path).unwrap();
    // Keep the front only: a face scan, open at the back.
    let keep: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .zip(mesh.uv_triangles.iter().map(Some).chain(std::iter::repeat(None)))
        .filter(|(t, _)| t.iter().map(|&i| mesh.positions[i as usize][2]).sum::<f32>() / 3.0 > -0.02)
        .map(|(t, _)| *t)
        .collect();
    assert!(keep.len() < mesh.triangles.len() * 3 / 4);
    mesh.triangles = keep;
    mesh.uvs.clear();
    mesh.uv_triangles.clear();
    mesh.normals.clear();
    let opts =
        MeshFrameOptions { up: Some(Axis::new(1, false)), forward: Some(Axis::new(2, false)), unit: Some(Unit::M) };
    let s = Subject::from_mesh_with(mesh, None, 1, &opts).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("cap");
    synthesize(&s, &SynthOptions { frames: 3, width: 96, height: 72, ..Default::default() }, &dir).unwrap();
    let cap = hifihead_capture::open_capture(&dir, &Default::default()).unwrap();
    let f = cap.load_frame(0).unwrap();
    let (w, h) = (f.depth.width(), f.depth.height());
    let valid = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .filter(|&(x, y)| {
            let z = f.depth.get(x, y, 0);
            z > 0.3 && z < 0.65
        })
        .count();
    assert!(valid > w * h / 20, "{valid} face pixels of {}", w * h);
}
