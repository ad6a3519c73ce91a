//! Head extraction from hm08: the body faces labelled `head`, `mouth_cavity` and
//! `eye_cavity.L/R` in the UV label map, plus a band of neck faces below, made
//! mirror-closed through `hm08.mirror`.

use std::collections::{HashMap, HashSet};

use super::{BaseMesh, LabelMap};
use hifihead_morph::{MorphError, Result};

/// Labels of the segmentation map that belong to the head.
pub const HEAD_LABELS: [&str; 4] = ["head", "mouth_cavity", "eye_cavity.L", "eye_cavity.R"];

/// The coarse head: a sub-mesh of the hm08 body.
#[derive(Clone, Debug)]
pub struct CoarseHead {
    /// Base-mesh vertex index of each head vertex (sorted).
    pub vertices: Vec<u32>,
    /// Quads in head-local vertex indices.
    pub quads: Vec<[u32; 4]>,
    /// Per-corner base-mesh UV index of each quad.
    pub quad_uvs: Vec<[u32; 4]>,
    /// Segmentation label of each quad (index into `labels`; the neck band is `body`).
    pub quad_label: Vec<String>,
    /// Head-local mirror of each head vertex.
    pub mirror: Vec<u32>,
    /// Side of each head vertex (`b'l'` = subject's left = +X, `b'r'`, `b'm'`).
    pub side: Vec<u8>,
}

impl CoarseHead {
    /// Head-local index of a base-mesh vertex.
    pub fn local_index(&self) -> HashMap<u32, u32> {
        self.vertices.iter().enumerate().map(|(i, &g)| (g, i as u32)).collect()
    }
    /// Gathers base-mesh positions onto the head.
    pub fn gather(&self, base: &[[f64; 3]]) -> Vec<[f64; 3]> {
        self.vertices.iter().map(|&g| base[g as usize]).collect()
    }
}

/// Extracts the head. `neck_band_dm` is how far (decimetres) below the lowest
/// `head`-labelled vertex the neck band reaches (front of the neck, under the chin).
pub fn extract_head(
    base: &BaseMesh,
    labels: &LabelMap,
    mirror: &[u32],
    side: &[u8],
    neck_band_dm: f64,
) -> Result<CoarseHead> {
    let body = base.group_index("body").ok_or_else(|| MorphError::Invalid("base mesh has no 'body' group".into()))?;
    let n = base.positions.len();
    // Label per body face (at the UV centroid).
    let mut face_label: Vec<Option<String>> = vec![None; base.faces.len()];
    for (fi, f) in base.faces.iter().enumerate() {
        if f.group != body || f.v.len() != 4 || f.vt.len() != 4 {
            continue;
        }
        let (mut u, mut v) = (0.0, 0.0);
        for &t in &f.vt {
            u += base.uvs[t as usize][0] / 4.0;
            v += base.uvs[t as usize][1] / 4.0;
        }
        face_label[fi] = Some(labels.label_at(u, v).unwrap_or("unknown").to_string());
    }
    let mut selected: HashSet<usize> = face_label
        .iter()
        .enumerate()
        .filter(|(_, l)| l.as_deref().is_some_and(|l| HEAD_LABELS.contains(&l)))
        .map(|(i, _)| i)
        .collect();
    if selected.is_empty() {
        return Err(MorphError::Invalid("no body face is labelled 'head' in the segmentation map".into()));
    }
    let head_min_y = selected
        .iter()
        .flat_map(|&f| base.faces[f].v.iter())
        .map(|&v| base.positions[v as usize][1])
        .fold(f64::INFINITY, f64::min);
    // Neck band: grow through body faces whose vertices all lie above the cut,
    // starting from the head faces (connected growth, so shoulders stay out).
    let y_cut = head_min_y - neck_band_dm;
    // The band stays inside a vertical cylinder around the neck: the radius of the
    // lowest ring of head vertices (+5 %), so that no shoulder faces come along.
    let ring: Vec<[f64; 3]> = selected
        .iter()
        .flat_map(|&f| base.faces[f].v.iter())
        .map(|&v| base.positions[v as usize])
        .filter(|p| p[1] < head_min_y + 0.15)
        .collect();
    let zc = ring.iter().map(|p| p[2]).sum::<f64>() / ring.len().max(1) as f64;
    let r_max = ring.iter().map(|p| (p[0] * p[0] + (p[2] - zc).powi(2)).sqrt()).fold(0.0, f64::max) * 1.05;
    let inside = |p: [f64; 3]| p[1] >= y_cut && (p[0] * p[0] + (p[2] - zc).powi(2)).sqrt() <= r_max;
    let mut v_faces: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (fi, f) in base.faces.iter().enumerate() {
        if face_label[fi].is_some() {
            for &v in &f.v {
                v_faces[v as usize].push(fi);
            }
        }
    }
    let mut frontier: Vec<usize> = selected.iter().copied().collect();
    while let Some(f) = frontier.pop() {
        for &v in &base.faces[f].v {
            for &g in &v_faces[v as usize] {
                if selected.contains(&g) {
                    continue;
                }
                if base.faces[g].v.iter().all(|&w| inside(base.positions[w as usize])) {
                    selected.insert(g);
                    frontier.push(g);
                }
            }
        }
    }
    // Mirror closure: a face is kept when its mirror face is kept.
    let mut by_verts: HashMap<[u32; 4], usize> = HashMap::new();
    for (fi, f) in base.faces.iter().enumerate() {
        if face_label[fi].is_some() {
            let mut k = [f.v[0], f.v[1], f.v[2], f.v[3]];
            k.sort_unstable();
            by_verts.insert(k, fi);
        }
    }
    let mut extra = Vec::new();
    for &f in &selected {
        let fv = &base.faces[f].v;
        let mut k = [mirror[fv[0] as usize], mirror[fv[1] as usize], mirror[fv[2] as usize], mirror[fv[3] as usize]];
        k.sort_unstable();
        match by_verts.get(&k) {
            Some(&g) if !selected.contains(&g) => extra.push(g),
            Some(_) => {}
            None => {}
        }
    }
    selected.extend(extra);
    let mut faces: Vec<usize> = selected.into_iter().collect();
    faces.sort_unstable();
    let mut verts: Vec<u32> = faces.iter().flat_map(|&f| base.faces[f].v.iter().copied()).collect();
    verts.sort_unstable();
    verts.dedup();
    let local: HashMap<u32, u32> = verts.iter().enumerate().map(|(i, &g)| (g, i as u32)).collect();
    let mut head_mirror = Vec::with_capacity(verts.len());
    for &g in &verts {
        let m = mirror[g as usize];
        let lm = *local
            .get(&m)
            .ok_or_else(|| MorphError::Invalid(format!("head vertex {g} has its mirror {m} outside the head")))?;
        head_mirror.push(lm);
    }
    let quads = faces
        .iter()
        .map(|&f| {
            let v = &base.faces[f].v;
            [local[&v[0]], local[&v[1]], local[&v[2]], local[&v[3]]]
        })
        .collect();
    let quad_uvs = faces
        .iter()
        .map(|&f| {
            let t = &base.faces[f].vt;
            [t[0], t[1], t[2], t[3]]
        })
        .collect();
    let quad_label = faces.iter().map(|&f| face_label[f].clone().unwrap_or_default()).collect();
    let head_side = verts.iter().map(|&g| side[g as usize]).collect();
    Ok(CoarseHead { vertices: verts, quads, quad_uvs, quad_label, mirror: head_mirror, side: head_side })
}
