//! A toy morphable model on the procedural head of `hifihead-render` (tests, demos):
//! three smooth shape components (σ ≈ 6 mm peak along the normals), a face mask (the
//! front of the head) and a `jawOpen` blendshape, no landmarks, no albedo.

use hifihead_morph::{Expression, ModelSource, MorphableModel, RegionMasks, ShapeBasis, VertexMask};

/// A toy morphable model on the procedural head: 3 smooth components (σ 3 mm), a
/// face mask (front half) and a fake `jawOpen` / blink pair.
pub fn toy_model() -> MorphableModel {
    let mesh = hifihead_render::shapes::head_like(30, 40);
    let n = mesh.positions.len();
    let mut m = MorphableModel::new(
        "toy",
        ModelSource::Imported { format: "test".into(), files: vec![] },
        mesh.positions.clone(),
        mesh.triangles.clone(),
    );
    m.topology.uvs = mesh.uvs.clone();
    m.topology.uv_triangles = mesh.uv_triangles.clone();
    let comps: Vec<Vec<f32>> = (0..3)
        .map(|k| {
            let mut c = vec![0f32; 3 * n];
            for (i, p) in mesh.positions.iter().enumerate() {
                let w = (p[1] * (25.0 + 9.0 * k as f32)).sin() * (p[0] * (31.0 - 7.0 * k as f32)).cos() * 0.006;
                for a in 0..3 {
                    c[3 * i + a] = w * mesh.normals[i][a];
                }
            }
            c
        })
        .collect();
    let refs: Vec<&[f32]> = comps.iter().map(|c| c.as_slice()).collect();
    m.shape = ShapeBasis::from_scaled_components(3 * n, &refs).unwrap_or_default();
    let face: Vec<f32> = mesh.positions.iter().map(|p| if p[2] > 0.02 { 1.0 } else { 0.0 }).collect();
    m.regions = RegionMasks { vertex: vec![VertexMask { name: "face".into(), weights: face }], uv: None };
    let jaw: Vec<[f32; 3]> =
        mesh.positions.iter().map(|p| if p[1] < -0.03 && p[2] > 0.0 { [0.0, -0.01, 0.0] } else { [0.0; 3] }).collect();
    m.expressions = vec![Expression::from_dense("jawOpen", &jaw, 1e-9)];
    m
}
