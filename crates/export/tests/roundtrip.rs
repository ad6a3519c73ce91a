//! Write → read round trips for OBJ, PLY (ascii, binary LE/BE), GLB and glTF.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::HashMap;

use common::{close, cube, scene};
use hifihead_core::TriMesh;
use hifihead_export::ply::PlyFormat;
use hifihead_export::{glb, obj, ply, read_mesh, write_mesh};

/// Per-corner (position, uv) lists: equal meshes up to vertex duplication at seams.
fn corners(m: &TriMesh) -> Vec<([f32; 3], Option<[f32; 2]>)> {
    let mut out = Vec::new();
    for (i, t) in m.triangles.iter().enumerate() {
        for k in 0..3 {
            let uv = m.has_uvs().then(|| m.uvs[m.uv_triangles[i][k] as usize]);
            out.push((m.positions[t[k] as usize], uv));
        }
    }
    out
}

fn assert_same_surface(a: &TriMesh, b: &TriMesh, tol: f32) {
    assert_eq!(a.triangles.len(), b.triangles.len());
    let (ca, cb) = (corners(a), corners(b));
    for ((pa, ua), (pb, ub)) in ca.iter().zip(&cb) {
        for k in 0..3 {
            assert!(close(pa[k], pb[k], tol), "{pa:?} vs {pb:?}");
        }
        assert_eq!(ua.is_some(), ub.is_some());
        if let (Some(ua), Some(ub)) = (ua, ub) {
            assert!(close(ua[0], ub[0], tol) && close(ua[1], ub[1], tol), "{ua:?} vs {ub:?}");
        }
    }
}

#[test]
fn obj_round_trip_with_uvs_normals_and_mtl() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cube.obj");
    let m = cube();
    let mat = obj::ObjMaterial {
        name: "skin".into(),
        diffuse: [0.8, 0.6, 0.5],
        diffuse_map: Some("albedo.png".into()),
        normal_map: Some("normal.png".into()),
    };
    obj::write_obj(&path, &m, Some(&mat)).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("mtllib cube.mtl"));
    // v is flipped: our (0, 0.5) is OBJ's (0, 0.5); our (0, 0) top-left is OBJ's v = 1.
    assert!(text.contains("vt 0 1\n"));
    let back = obj::read_obj(&path).unwrap();
    assert_eq!(back.mesh.positions, m.positions);
    assert_eq!(back.mesh.triangles, m.triangles);
    assert_eq!(back.mesh.uv_triangles, m.uv_triangles);
    for (a, b) in back.mesh.uvs.iter().zip(&m.uvs) {
        assert!(close(a[0], b[0], 1e-6) && close(a[1], b[1], 1e-6));
    }
    for (a, b) in back.mesh.normals.iter().zip(&m.normals) {
        for k in 0..3 {
            assert!(close(a[k], b[k], 1e-6));
        }
    }
    assert_eq!(back.materials.len(), 1);
    assert_eq!(back.materials[0].name, "skin");
    assert_eq!(back.materials[0].diffuse, [0.8, 0.6, 0.5]);
    assert_eq!(back.materials[0].diffuse_map.as_deref(), Some(dir.path().join("albedo.png").as_path()));
    assert_eq!(back.materials[0].normal_map.as_deref(), Some(dir.path().join("normal.png").as_path()));
}

#[test]
fn obj_reader_handles_polygons_negative_indices_and_partial_attributes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.obj");
    std::fs::write(
        &path,
        "# quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0 0.5 0.2\nvt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n\
         g part\nusemtl none\nf -4/1/1 -3/2/1 -2/3/1 -1/3/1\nf 1 2 3\n",
    )
    .unwrap();
    let f = obj::read_obj(&path).unwrap();
    assert_eq!(f.mesh.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
    assert_eq!(f.mesh.uvs.len(), 4, "a fallback UV for the face without vt");
    assert_eq!(f.mesh.uv_triangles[2], [3, 3, 3]);
    assert_eq!(f.mesh.uvs[0], [0.0, 1.0], "v flipped");
    assert_eq!(f.mesh.normals[3], [0.0, 0.0, 1.0]);
    assert!(f.materials.is_empty());
}

#[test]
fn ply_round_trips_all_encodings() {
    let dir = tempfile::tempdir().unwrap();
    let wedge = cube();
    // Per-vertex UVs: the seam-split cube.
    let (per_vertex, _) = wedge.split_uv_seams();
    for (name, m) in [("wedge", &wedge), ("vertex", &per_vertex)] {
        for fmt in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian] {
            let path = dir.path().join(format!("{name}-{fmt:?}.ply"));
            std::fs::write(&path, ply::ply_bytes(m, fmt)).unwrap();
            let back = ply::read_ply(&path).unwrap();
            assert_eq!(back.positions, m.positions, "{name} {fmt:?}");
            assert_eq!(back.triangles, m.triangles);
            assert_eq!(back.normals, m.normals);
            assert_same_surface(m, &back, 1e-6);
        }
    }
    // Without normals/UVs.
    let bare = TriMesh::new(wedge.positions.clone(), wedge.triangles.clone());
    let path = dir.path().join("bare.ply");
    ply::write_ply(&path, &bare, PlyFormat::Ascii).unwrap();
    assert_eq!(ply::read_ply(&path).unwrap(), bare);
}

#[test]
fn ply_reader_skips_unknown_elements_and_triangulates() {
    let text = "ply\r\nformat ascii 1.0\r\ncomment x\r\nelement vertex 4\r\nproperty double x\r\nproperty double y\r\n\
                property double z\r\nproperty uchar red\r\nproperty float s\r\nproperty float t\r\n\
                element face 1\r\nproperty list uint8 int32 vertex_index\r\nelement edge 1\r\n\
                property int vertex1\r\nproperty int vertex2\r\nend_header\r\n\
                0 0 0 255 0 0\n1 0 0 0 1 0\n1 1 0 0 1 1\n0 1 0 9 0 1\n4 0 1 2 3\n0 1\n";
    let m = ply::parse_ply(text.as_bytes(), std::path::Path::new("x.ply")).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(m.uvs[2], [1.0, 0.0]);
}

#[test]
fn glb_round_trip_keeps_nodes_textures_and_morph_targets() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.glb");
    let s = scene();
    glb::write_glb(&path, &s).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..4], b"glTF");
    // Deterministic output.
    assert_eq!(glb::glb_bytes(&s, &path).unwrap(), bytes);
    let back = glb::read_gltf(&path).unwrap();
    assert_eq!(back.nodes.len(), 2);
    let head = back.node("head").unwrap();
    let orig = &s.nodes[0];
    assert_same_surface(&orig.mesh, &head.mesh, 1e-6);
    // Seams split: 24 vertices (4 per face) instead of 8.
    assert_eq!(head.mesh.positions.len(), 24);
    assert_eq!(head.morph_targets.len(), 2);
    assert_eq!(head.morph_targets[0].name, "jawOpen");
    assert_eq!(head.morph_targets[1].name, "eyeBlinkLeft");
    // Deltas follow the seam split: map every new vertex back by position.
    let by_pos: HashMap<[u32; 3], usize> =
        orig.mesh.positions.iter().enumerate().map(|(i, p)| (p.map(f32::to_bits), i)).collect();
    for (v, p) in head.mesh.positions.iter().enumerate() {
        let src = by_pos[&p.map(f32::to_bits)];
        assert_eq!(head.morph_targets[0].position_deltas[v], orig.morph_targets[0].position_deltas[src]);
        assert_eq!(head.morph_targets[1].position_deltas[v], orig.morph_targets[1].position_deltas[src]);
        assert_eq!(head.morph_targets[0].normal_deltas[v], [0.0; 3]);
    }
    // Textures: base colour through sRGB 8-bit (≤ half a code of error in sRGB),
    // normal map exact to 1/255.
    let a = orig.material.base_color_texture.as_ref().unwrap();
    let b = head.material.base_color_texture.as_ref().unwrap();
    assert_eq!((b.width(), b.height(), b.channels()), (4, 4, 3));
    for (x, y) in a.data().iter().zip(b.data()) {
        let (sx, sy) = (hifihead_core::colour::srgb_from_linear(*x), hifihead_core::colour::srgb_from_linear(*y));
        assert!((sx - sy).abs() <= 0.5 / 255.0 + 1e-6, "{x} {y}");
    }
    let nb = head.material.normal_texture.as_ref().unwrap();
    assert!(close(nb.get(1, 1, 0), 128.0 / 255.0, 1e-6) && close(nb.get(1, 1, 2), 1.0, 1e-6));
    assert_eq!(head.material.name, "skin");
    let eye = back.node("eye_left").unwrap();
    assert_eq!(eye.material.base_color_factor, [0.9, 0.9, 0.9, 1.0]);
    assert!(eye.morph_targets.is_empty());

    // The embedded .gltf variant reads back the same.
    let gpath = dir.path().join("scene.gltf");
    glb::write_gltf_embedded(&gpath, &s).unwrap();
    let g = glb::read_gltf(&gpath).unwrap();
    assert_eq!(g.nodes.len(), 2);
    assert_eq!(g.nodes[0].mesh, head.mesh);
    assert_eq!(g.nodes[0].morph_targets, head.morph_targets);
}

#[test]
fn glb_has_unit_normals_and_tangents() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.glb");
    glb::write_glb(&path, &scene()).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let (doc, buffers, _) = gltf::import_slice(&bytes).unwrap();
    let mesh = doc.meshes().next().unwrap();
    let prim = mesh.primitives().next().unwrap();
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    let tangents: Vec<[f32; 4]> = reader.read_tangents().unwrap().collect();
    let normals: Vec<[f32; 3]> = reader.read_normals().unwrap().collect();
    for (t, n) in tangents.iter().zip(&normals) {
        let lt = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
        assert!((lt - 1.0).abs() < 1e-5 && (t[3] == 1.0 || t[3] == -1.0));
        let d = t[0] * n[0] + t[1] * n[1] + t[2] * n[2];
        assert!(d.abs() < 1e-5, "tangent ⟂ normal");
    }
    let extras = mesh.extras().as_ref().unwrap().get().to_string();
    assert!(extras.contains("targetNames"));
}

#[test]
fn generic_dispatch_on_extension() {
    let dir = tempfile::tempdir().unwrap();
    let m = cube();
    for ext in ["obj", "ply", "glb", "gltf", "OBJ"] {
        let path = dir.path().join(format!("m.{ext}"));
        write_mesh(&path, &m).unwrap();
        let back = read_mesh(&path).unwrap();
        assert_same_surface(&m, &back, 1e-6);
    }
    let err = write_mesh(dir.path().join("m.stl"), &m).unwrap_err();
    assert!(err.to_string().contains("m.stl"), "{err}");
}

#[test]
fn writers_reject_inconsistent_input() {
    let dir = tempfile::tempdir().unwrap();
    let mut m = cube();
    m.triangles[0][0] = 99;
    assert!(write_mesh(dir.path().join("bad.obj"), &m).is_err());
    assert!(write_mesh(dir.path().join("bad.glb"), &m).is_err());
    let mut s = scene();
    s.nodes[0].morph_targets[0].position_deltas.pop();
    let err = glb::write_glb(dir.path().join("bad2.glb"), &s).unwrap_err();
    assert!(err.to_string().contains("jawOpen"), "{err}");
    assert!(!dir.path().join("bad2.glb").exists());
}

#[test]
fn node_transforms_are_applied_on_read() {
    // A glTF whose node translates and mirrors (scale x = −1) a single triangle.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.glb");
    let mut tri = TriMesh::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]);
    tri.compute_normals();
    glb::write_glb(
        &path,
        &hifihead_export::Scene { nodes: vec![hifihead_export::Node::new("t", tri)], ..Default::default() },
    )
    .unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let g = gltf::Gltf::from_slice(&bytes).unwrap();
    let mut root = g.document.into_json();
    root.nodes[0].translation = Some([0.0, 0.0, 2.0]);
    root.nodes[0].scale = Some([-1.0, 1.0, 1.0]);
    let json = root.to_vec().unwrap();
    let blob = g.blob.unwrap();
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header { magic: *b"glTF", version: 2, length: 0 },
        json: json.into(),
        bin: Some(blob.into()),
    };
    let out = glb.to_vec().unwrap();
    let s = glb::parse_gltf(&out, &path).unwrap();
    let m = &s.nodes[0].mesh;
    assert_eq!(m.positions[1], [-1.0, 0.0, 2.0]);
    // Mirroring flips the winding back to counter-clockwise: the geometric normal of the
    // stored triangle matches the (transformed) vertex normal +Z.
    let mut check = m.clone();
    check.compute_normals();
    assert!(check.normals[0][2] > 0.99 && m.normals[0][2] > 0.99, "{:?} {:?}", check.normals[0], m.normals[0]);
}

/// The shared real test mesh (Blender export): reads with its UVs and normals.
#[test]
fn reads_lee_perry_smith() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/lee-perry-smith/LeePerrySmith.glb");
    if !path.exists() {
        hifihead_assets::skip_or_fail(format_args!("shared test data {} absent", path.display()));
        return;
    }
    let s = glb::read_gltf(&path).unwrap();
    assert_eq!(s.nodes.len(), 1);
    let n = &s.nodes[0];
    assert_eq!(n.name, "LeePerrySmith");
    assert_eq!(n.mesh.positions.len(), 9279);
    assert_eq!(n.mesh.triangles.len(), 53052 / 3);
    assert!(n.mesh.has_uvs());
    assert_eq!(n.mesh.normals.len(), 9279);
    n.mesh.validate().unwrap();
    let (lo, hi) = n.mesh.bounds().unwrap();
    assert!(hi[0] - lo[0] > 8.0 && hi[0] - lo[0] < 9.0, "{lo:?} {hi:?}");
    assert!(n.material.base_color_texture.is_none(), "its textures are separate JPEGs");
}

#[test]
fn obj_scene_loads_its_textures_and_converts_to_glb() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene();
    let albedo = s.nodes[0].material.base_color_texture.clone().unwrap();
    hifihead_core::io::write_srgb(dir.path().join("albedo.png"), &albedo).unwrap();
    let mat = obj::ObjMaterial { name: "skin".into(), diffuse_map: Some("albedo.png".into()), ..Default::default() };
    let path = dir.path().join("head.obj");
    obj::write_obj(&path, &s.nodes[0].mesh, Some(&mat)).unwrap();
    let back = hifihead_export::read_scene(&path).unwrap();
    assert_eq!(back.nodes.len(), 1);
    assert_eq!(back.nodes[0].name, "head");
    let tex = back.nodes[0].material.base_color_texture.as_ref().unwrap();
    assert_eq!((tex.width(), tex.height()), (4, 4));
    // OBJ → GLB keeps the texture.
    let glb_path = dir.path().join("head.glb");
    hifihead_export::write_scene(&glb_path, &back).unwrap();
    let g = glb::read_gltf(&glb_path).unwrap();
    assert!(g.nodes[0].material.base_color_texture.is_some());
    // A missing texture file is an error naming it.
    std::fs::remove_file(dir.path().join("albedo.png")).unwrap();
    let err = hifihead_export::read_scene(&path).unwrap_err();
    assert!(err.to_string().contains("albedo.png"), "{err}");
}

#[test]
fn obj_normal_indices_without_vn_lines_are_ignored() {
    // `f v/vt/vn` with no `vn` line at all (as in the HiFi3D topology file).
    let text = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1/1 2/2/2 3/3/3 4/4/4\n";
    let f = obj::parse_obj(text, std::path::Path::new("dangling.obj")).unwrap();
    assert_eq!(f.mesh.triangles.len(), 2);
    assert_eq!(f.mesh.uvs.len(), 4);
    // With normals present, a bad index is still an error naming the file.
    let bad = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nvn 0 0 1\nf 1//1 2//1 3//9\n";
    let e = obj::parse_obj(bad, std::path::Path::new("bad.obj")).unwrap_err().to_string();
    assert!(e.contains("bad.obj"), "{e}");
}

#[test]
fn reads_the_hifi3d_topology() {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/hifi3d-topology/HIFI3D.obj");
    if !p.exists() {
        hifihead_assets::skip_or_fail(format_args!("shared test data {} absent", p.display()));
        return;
    }
    let m = read_mesh(&p).unwrap();
    assert_eq!(m.positions.len(), 20481);
    assert!(m.has_uvs());
    m.validate().unwrap();
}

#[test]
fn glb_round_trip_keeps_weight_animations_and_alpha_modes() {
    use hifihead_export::{AlphaMode, Animation, WeightsChannel};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("anim.glb");
    let mut scene = common::scene();
    scene.nodes[1].material.alpha_mode = AlphaMode::Blend;
    scene.nodes[1].material.base_color_factor[3] = 0.2;
    scene.animations.push(Animation {
        name: "talk".into(),
        channels: vec![WeightsChannel {
            node: "head".into(),
            times_s: vec![0.0, 0.5, 1.25],
            weights: vec![0.0, 0.0, 1.0, 0.25, 0.5, 1.0],
        }],
    });
    glb::write_glb(&path, &scene).unwrap();
    let back = glb::read_glb(&path).unwrap();
    assert_eq!(back.animations.len(), 1);
    let a = &back.animations[0];
    assert_eq!(a.name, "talk");
    assert_eq!(a.channels.len(), 1);
    assert_eq!(a.channels[0].node, "head");
    assert_eq!(a.channels[0].times_s, vec![0.0, 0.5, 1.25]);
    assert_eq!(a.channels[0].weights, vec![0.0, 0.0, 1.0, 0.25, 0.5, 1.0]);
    assert_eq!(back.node("eye_left").unwrap().material.alpha_mode, AlphaMode::Blend);
    assert_eq!(back.node("head").unwrap().material.alpha_mode, AlphaMode::Opaque);

    // A channel on a node without targets, a wrong weight count or decreasing times are refused.
    for bad in [
        WeightsChannel { node: "eye_left".into(), times_s: vec![0.0], weights: vec![] },
        WeightsChannel { node: "head".into(), times_s: vec![0.0, 1.0], weights: vec![0.0; 3] },
        WeightsChannel { node: "head".into(), times_s: vec![1.0, 0.5], weights: vec![0.0; 4] },
        WeightsChannel { node: "nose".into(), times_s: vec![0.0], weights: vec![0.0; 2] },
    ] {
        let mut s = common::scene();
        s.animations.push(Animation { name: "bad".into(), channels: vec![bad.clone()] });
        assert!(glb::write_glb(dir.path().join("bad.glb"), &s).is_err(), "{bad:?}");
    }
}
