//! Writes a small GLB exercising every feature of the writer (several named nodes,
//! seams, normals, tangents, UVs, embedded base-colour and normal PNGs, morph targets
//! with names) for the Khronos glTF-Validator run by `.ci/run`.
//!
//! `cargo run -p hifihead-export --example write_test_glb -- OUT.glb` (or `OUT.gltf`)

use hifihead_core::{Image, TriMesh};
use hifihead_export::{Material, MorphTarget, Node, Scene};

/// A UV sphere (latitude/longitude grid) with a seam at u = 0/1 and poles.
fn sphere(radius: f32, rings: usize, segments: usize) -> TriMesh {
    let mut positions = Vec::new();
    let mut pos_index = Vec::new(); // (ring, seg) -> position, seam shares positions
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        let mut row = Vec::new();
        for s in 0..segments {
            if (r == 0 || r == rings) && s > 0 {
                row.push(row[0]);
                continue;
            }
            let phi = 2.0 * std::f32::consts::PI * s as f32 / segments as f32;
            positions.push([radius * theta.sin() * phi.sin(), radius * theta.cos(), radius * theta.sin() * phi.cos()]);
            row.push(positions.len() as u32 - 1);
        }
        pos_index.push(row);
    }
    let mut uvs = Vec::new();
    for r in 0..=rings {
        for s in 0..=segments {
            uvs.push([s as f32 / segments as f32, r as f32 / rings as f32]);
        }
    }
    let uv = |r: usize, s: usize| (r * (segments + 1) + s) as u32;
    let mut triangles = Vec::new();
    let mut uv_triangles = Vec::new();
    for r in 0..rings {
        for s in 0..segments {
            let p = |rr: usize, ss: usize| pos_index[rr][ss % segments];
            let (a, b, c, d) = (p(r, s), p(r + 1, s), p(r + 1, s + 1), p(r, s + 1));
            let (ua, ub, uc, ud) = (uv(r, s), uv(r + 1, s), uv(r + 1, s + 1), uv(r, s + 1));
            if r != 0 {
                triangles.push([a, b, d]);
                uv_triangles.push([ua, ub, ud]);
            }
            if r != rings - 1 {
                triangles.push([d, b, c]);
                uv_triangles.push([ud, ub, uc]);
            }
        }
    }
    let mut m = TriMesh::new(positions, triangles);
    m.uvs = uvs;
    m.uv_triangles = uv_triangles;
    m.compute_normals();
    m
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).ok_or("usage: write_test_glb OUT.glb")?;
    let head = sphere(0.1, 16, 24);
    let n = head.positions.len();
    let mut albedo = Image::new(64, 64, 3, 0.0f32);
    let mut normal = Image::new(64, 64, 3, 0.5f32);
    for y in 0..64 {
        for x in 0..64 {
            albedo.set(x, y, 0, 0.6 + 0.3 * (x as f32 / 63.0));
            albedo.set(x, y, 1, 0.4);
            albedo.set(x, y, 2, 0.3 + 0.2 * (y as f32 / 63.0));
            normal.set(x, y, 2, 1.0);
        }
    }
    let jaw: Vec<[f32; 3]> =
        head.positions.iter().map(|p| if p[1] < 0.0 { [0.0, -0.01, 0.0] } else { [0.0; 3] }).collect();
    let puff: Vec<[f32; 3]> = head.positions.iter().map(|p| [p[0] * 0.05, 0.0, 0.0]).collect();
    let head_node = Node {
        name: "head".into(),
        mesh: head,
        material: Material {
            name: "skin".into(),
            base_color_texture: Some(albedo),
            normal_texture: Some(normal),
            roughness: 0.5,
            ..Default::default()
        },
        morph_targets: vec![
            MorphTarget { name: "jawOpen".into(), position_deltas: jaw, normal_deltas: vec![[0.0; 3]; n] },
            MorphTarget { name: "cheekPuff".into(), position_deltas: puff, normal_deltas: vec![[0.0; 3]; n] },
        ],
    };
    let mut eye_l = sphere(0.012, 8, 12);
    eye_l.scale_translate(1.0, [0.03, 0.03, 0.085]);
    let mut eye_r = sphere(0.012, 8, 12);
    eye_r.scale_translate(1.0, [-0.03, 0.03, 0.085]);
    let eye_mat = Material { name: "eye".into(), base_color_factor: [0.95, 0.95, 0.95, 1.0], ..Default::default() };
    let mut left = Node::new("eye_left", eye_l);
    left.material = eye_mat.clone();
    let mut right = Node::new("eye_right", eye_r);
    right.material = eye_mat;
    // `.glb` or `.gltf` (embedded buffer) by the extension.
    hifihead_export::write_scene(&out, &Scene { nodes: vec![head_node, left, right], ..Default::default() })?;
    eprintln!("wrote {out}");
    Ok(())
}
