//! `model build --meshes`: a model from a folder of registered meshes, with the same
//! bases code as the default model ([`crate::bases`]).

use std::collections::HashMap;
use std::path::Path;

use hifihead_morph::model::region;
use hifihead_morph::pca::Algorithm1Params;
use hifihead_morph::{ModelSource, MorphableModel, VertexMask};

use crate::augment::ReplacementMasks;
use crate::bases::{map_basis, population_bases, to_f32_positions};
use crate::{BuildError, Result};

/// Mirror map of a (roughly symmetric) mesh in the head frame: vertex `i` ↦ the
/// vertex nearest to `i` reflected through x = 0 (grid-bucketed search).
pub fn mirror_by_reflection(pos: &[[f64; 3]]) -> Vec<u32> {
    let n = pos.len();
    if n == 0 {
        return Vec::new();
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pos {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let ext = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max).max(1e-9);
    let cell = ext / 64.0;
    let key = |p: [f64; 3]| -> (i64, i64, i64) {
        (
            ((p[0] - lo[0]) / cell).floor() as i64,
            ((p[1] - lo[1]) / cell).floor() as i64,
            ((p[2] - lo[2]) / cell).floor() as i64,
        )
    };
    let mut grid: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
    for (i, p) in pos.iter().enumerate() {
        grid.entry(key(*p)).or_default().push(i as u32);
    }
    pos.iter()
        .enumerate()
        .map(|(i, p)| {
            let q = [-p[0], p[1], p[2]];
            let k = key(q);
            let mut best = (f64::INFINITY, i as u32);
            for r in 0..64i64 {
                for dx in -r..=r {
                    for dy in -r..=r {
                        for dz in -r..=r {
                            if dx.abs().max(dy.abs()).max(dz.abs()) != r {
                                continue;
                            }
                            if let Some(list) = grid.get(&(k.0 + dx, k.1 + dy, k.2 + dz)) {
                                for &j in list {
                                    let s = pos[j as usize];
                                    let d = (s[0] - q[0]).powi(2) + (s[1] - q[1]).powi(2) + (s[2] - q[2]).powi(2);
                                    if d < best.0 {
                                        best = (d, j);
                                    }
                                }
                            }
                        }
                    }
                }
                // Anything in ring r+1 is at least r·cell away.
                if best.0.is_finite() && best.0.sqrt() <= r as f64 * cell {
                    break;
                }
            }
            best.1
        })
        .collect()
}

/// Geometric replacement masks for a mesh without MakeHuman targets: spheres around
/// the nose tip (front-most vertex near x = 0) and at typical offsets from it for
/// the mouth and the eyes, scaled by the head height, with smooth falloff.
pub fn geometric_masks(mean: &[[f64; 3]]) -> ReplacementMasks {
    let tip = mean
        .iter()
        .enumerate()
        .filter(|(_, p)| p[0].abs() < 0.01)
        .max_by(|a, b| a.1[2].partial_cmp(&b.1[2]).unwrap_or(std::cmp::Ordering::Equal))
        .map_or([0.0; 3], |(_, p)| *p);
    let miny = mean.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    let maxy = mean.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
    let s = ((maxy - miny) / 0.3).clamp(0.2, 5.0);
    let ball = |centres: &[[f64; 3]], r: f64| -> Vec<f64> {
        mean.iter()
            .map(|p| {
                let d = centres
                    .iter()
                    .map(|c| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt())
                    .fold(f64::INFINITY, f64::min);
                let t = (1.5 - d / (r * s)).clamp(0.0, 1.0);
                t * t * (3.0 - 2.0 * t)
            })
            .collect()
    };
    let nose = ball(&[[0.0, tip[1] + 0.005 * s, tip[2] - 0.012 * s]], 0.018);
    let mouth = ball(&[[0.0, tip[1] - 0.035 * s, tip[2] - 0.02 * s]], 0.02);
    let eyes = ball(
        &[[0.032 * s, tip[1] + 0.035 * s, tip[2] - 0.03 * s], [-0.032 * s, tip[1] + 0.035 * s, tip[2] - 0.03 * s]],
        0.017,
    );
    ReplacementMasks { nose, mouth, eyes }
}

/// Builds a model from a folder of registered meshes (OBJ/PLY/GLB with one
/// topology, head frame of DESIGN §3; units detected from the size: extents over
/// 50 are millimetres, over 5 centimetres, over 1.5 decimetres, else metres), with
/// the same bases code as the default model (`augment` = the §5.3 augmentation
/// with geometric region masks and a reflection mirror map).
pub fn build_from_meshes(dir: &Path, augment: bool, seed: u64) -> Result<MorphableModel> {
    build_from_meshes_with(dir, augment, &Algorithm1Params { seed, ..Default::default() }, None)
}

/// [`build_from_meshes`] with explicit Algorithm 1 parameters and variants per mesh
/// (default: enough for over 100,000 augmented models).
pub fn build_from_meshes_with(
    dir: &Path,
    augment: bool,
    params: &Algorithm1Params,
    variants: Option<usize>,
) -> Result<MorphableModel> {
    let seed = params.seed;
    let files = crate::register::scan_files(dir)?;
    if files.len() < 2 {
        return Err(BuildError::Meshes {
            path: dir.into(),
            reason: format!("need at least 2 meshes, found {}", files.len()),
        });
    }
    let mut meshes = Vec::new();
    for f in &files {
        meshes.push(
            hifihead_export::read_mesh(f)
                .map_err(|source| BuildError::Mesh { path: f.clone(), source: Box::new(source) })?,
        );
    }
    let first = &meshes[0];
    for (m, f) in meshes.iter().zip(&files) {
        if m.positions.len() != first.positions.len() || m.triangles != first.triangles {
            return Err(BuildError::Meshes { path: f.clone(), reason: "topology differs from the first mesh".into() });
        }
    }
    let (lo, hi) =
        first.bounds().ok_or_else(|| BuildError::Meshes { path: files[0].clone(), reason: "empty mesh".into() })?;
    let extent = (0..3).map(|a| hi[a] - lo[a]).fold(0.0f32, f32::max) as f64;
    let unit = if extent > 50.0 {
        1e-3
    } else if extent > 5.0 {
        1e-2
    } else if extent > 1.5 {
        0.1
    } else {
        1.0
    };
    let reference: Vec<[f64; 3]> =
        first.positions.iter().map(|p| [p[0] as f64 * unit, p[1] as f64 * unit, p[2] as f64 * unit]).collect();
    let n = reference.len();
    let identities: Vec<Vec<f64>> = meshes
        .iter()
        .map(|m| {
            let mut x: Vec<[f64; 3]> =
                m.positions.iter().map(|p| [p[0] as f64 * unit, p[1] as f64 * unit, p[2] as f64 * unit]).collect();
            crate::population::align_rigid(&mut x, &reference, n);
            x.iter().flat_map(|p| p.iter().copied()).collect()
        })
        .collect();
    let mean_pos: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let mut c = [0.0; 3];
            for x in &identities {
                for a in 0..3 {
                    c[a] += x[3 * i + a] / identities.len() as f64;
                }
            }
            c
        })
        .collect();
    let mirror = mirror_by_reflection(&mean_pos);
    let masks = geometric_masks(&mean_pos);
    let variants =
        variants.unwrap_or_else(|| 102_400usize.div_ceil(identities.len()).div_ceil(2) * 2).clamp(2, 1 << 20);
    let bases = population_bases(&identities, &mirror, augment.then_some(&masks), variants, params)?;
    let id = |c: &[f64]| c.to_vec();
    let shape = map_basis(&bases.basis, &bases.sigma, 3 * n, &id)?;
    let plain = map_basis(&bases.plain_basis, &bases.plain_sigma, 3 * n, &id)?;
    let source =
        ModelSource::Scans { count: files.len() as u32, augmented: augment, description: dir.display().to_string() };
    let mut model = MorphableModel::new("scans", source, to_f32_positions(&bases.mean), first.triangles.clone());
    model.topology.uvs = first.uvs.clone();
    model.topology.uv_triangles = first.uv_triangles.clone();
    model.shape = shape;
    model.shape_plain = Some(plain);
    let to_f32 = |w: &[f64]| w.iter().map(|&v| v as f32).collect::<Vec<f32>>();
    model.regions.vertex = vec![
        VertexMask { name: region::NOSE.into(), weights: to_f32(&masks.nose) },
        VertexMask { name: region::MOUTH.into(), weights: to_f32(&masks.mouth) },
        VertexMask { name: region::EYES.into(), weights: to_f32(&masks.eyes) },
    ];
    model.metadata = serde_json::json!({
        "builder": "hifihead model build --meshes",
        "meshes": files.len(),
        "unit_to_metres": unit,
        "seed": seed,
        "construction": bases.stats,
        "landmarks": "none (no embedding for user topologies)",
    });
    model.validate()?;
    Ok(model)
}
