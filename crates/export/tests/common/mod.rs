//! Test fixtures shared by the export tests.
#![allow(dead_code)]

use hifihead_core::{Image, TriMesh};
use hifihead_export::{Material, MorphTarget, Node, Scene};

/// A unit cube (8 positions, 12 triangles, outward CCW) with a cross-shaped UV layout
/// that has seams (14 UVs), and area-weighted normals.
pub fn cube() -> TriMesh {
    let p = vec![
        [-0.5, -0.5, -0.5],
        [0.5, -0.5, -0.5],
        [0.5, 0.5, -0.5],
        [-0.5, 0.5, -0.5],
        [-0.5, -0.5, 0.5],
        [0.5, -0.5, 0.5],
        [0.5, 0.5, 0.5],
        [-0.5, 0.5, 0.5],
    ];
    let quads: [[u32; 4]; 6] = [[4, 5, 6, 7], [1, 0, 3, 2], [5, 1, 2, 6], [0, 4, 7, 3], [7, 6, 2, 3], [0, 1, 5, 4]];
    let mut tris = Vec::new();
    let mut uvs = Vec::new();
    let mut uvt = Vec::new();
    for (f, q) in quads.iter().enumerate() {
        tris.push([q[0], q[1], q[2]]);
        tris.push([q[0], q[2], q[3]]);
        // Each face its own UV square in a 3×2 atlas: seams everywhere.
        let (ox, oy) = ((f % 3) as f32 / 3.0, (f / 3) as f32 / 2.0);
        let b = uvs.len() as u32;
        uvs.extend([[ox, oy + 0.5], [ox + 1.0 / 3.0, oy + 0.5], [ox + 1.0 / 3.0, oy], [ox, oy]]);
        uvt.push([b, b + 1, b + 2]);
        uvt.push([b, b + 2, b + 3]);
    }
    let mut m = TriMesh::new(p, tris);
    m.uvs = uvs;
    m.uv_triangles = uvt;
    m.compute_normals();
    m
}

/// A small two-node scene with textures and morph targets.
pub fn scene() -> Scene {
    let cube = cube();
    let n = cube.positions.len();
    let albedo = Image::from_vec(4, 4, 3, (0..48).map(|i| ((i * 7) % 16) as f32 / 15.0).collect()).unwrap();
    let normal = Image::new(4, 4, 3, 0.5f32);
    let mut normal = normal;
    for y in 0..4 {
        for x in 0..4 {
            normal.set(x, y, 2, 1.0);
        }
    }
    let head = Node {
        name: "head".into(),
        mesh: cube.clone(),
        material: Material {
            name: "skin".into(),
            base_color_texture: Some(albedo),
            normal_texture: Some(normal),
            ..Default::default()
        },
        morph_targets: vec![
            MorphTarget {
                name: "jawOpen".into(),
                position_deltas: (0..n).map(|i| [0.0, -0.01 * i as f32, 0.0]).collect(),
                normal_deltas: vec![[0.0; 3]; n],
            },
            MorphTarget {
                name: "eyeBlinkLeft".into(),
                position_deltas: (0..n).map(|i| [0.001 * i as f32, 0.0, 0.0]).collect(),
                normal_deltas: vec![[0.0; 3]; n],
            },
        ],
    };
    let mut eye = cube;
    eye.scale_translate(0.1, [0.2, 0.1, 0.5]);
    let mut eye_node = Node::new("eye_left", eye);
    eye_node.material.base_color_factor = [0.9, 0.9, 0.9, 1.0];
    Scene { nodes: vec![head, eye_node], ..Default::default() }
}

pub fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}
