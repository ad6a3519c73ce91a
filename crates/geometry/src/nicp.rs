//! Optimal-step non-rigid ICP (Amberg, Romdhani, Vetter, CVPR 2007) on the shared
//! [`StiffSolver`](crate::solver::StiffSolver).
//!
//! Every template vertex `v_i` carries a 3×4 affine transform `X_i` (4 × 3 unknowns:
//! the deformed vertex is `[v_i 1] X_i`). For each stage of the stiffness schedule
//! (α decreasing, landmark weight β decreasing) the energy
//!
//! ```text
//! α Σ_edges ‖G (X_i − X_j)‖² + Σ_i w_i ‖[v_i 1] X_i − c_i‖² + β Σ_l ‖Σ_k b_lk [v_lk 1] X_lk − L_l‖²
//! ```
//!
//! is minimised exactly (one sparse solve) with the correspondences `c_i` (closest
//! point on the target, BVH) fixed, then the correspondences are found again, until
//! the vertices move less than `tolerance` or `iterations` are spent.
//!
//! **Units.** Both meshes are taken into a normalised frame first — the template's
//! centroid at 0 and its RMS radius 1 — so α, β and `G = diag(1, 1, 1, γ)` are
//! scale-free: a data row weighs 1 per vertex, an edge α. (For a 17k-vertex head the
//! RMS radius is ≈ 0.1 m.) Distances in the options and the report are in the
//! caller's units.
//!
//! **Rejection** (robust to missing parts): a correspondence counts only when it is
//! within `max_distance`, the angle between the deformed template normal and the
//! target triangle's normal is below `max_normal_angle_deg` (the target's normals are
//! flipped globally if most pairs disagree: scans come with either winding), and the
//! closest point does not lie on a boundary edge of the target (a hole, the cut at the
//! neck, the missing back of the head). Rejected vertices follow their neighbours
//! through the stiffness term, so the template's shape fills what the target lacks.

use rayon::prelude::*;

use crate::bvh::MeshBvh;
use crate::solver::{mesh_edges, Row, SolverError, StiffSolver};

/// One stage of the stiffness schedule.
#[derive(Clone, Copy, Debug)]
pub struct NicpStage {
    /// α (normalised units, see the module doc).
    pub stiffness: f64,
    /// β per landmark.
    pub landmark_weight: f64,
    /// Most solves at this α.
    pub iterations: usize,
}

/// Options of [`nicp`].
#[derive(Clone, Debug)]
pub struct NicpOptions {
    pub stages: Vec<NicpStage>,
    /// Weight of the translation column in the stiffness term (Amberg's γ).
    pub gamma: f64,
    /// Largest accepted correspondence distance (caller's units).
    pub max_distance: f64,
    /// Largest accepted angle between the normals, degrees.
    pub max_normal_angle_deg: f64,
    /// Reject correspondences on the target's boundary edges.
    pub reject_boundary: bool,
    /// Stop a stage when the mean vertex move is below this (caller's units).
    pub tolerance: f64,
    /// Weight of the reverse correspondences (0 = none): every target vertex pulls
    /// its closest point on the deformed template (a barycentric row on that
    /// triangle's three vertices), with the same rejection — and none on the
    /// template's own boundary, so that shoulders or a neck beyond the template do
    /// not drag its border. They make the template cover what the forward
    /// closest points skip (nostrils, lid and lip creases). Used in the stages with
    /// `stiffness ≤ reverse_below`.
    pub reverse_weight: f64,
    pub reverse_below: f64,
}

impl Default for NicpOptions {
    fn default() -> Self {
        let st = |stiffness, landmark_weight, iterations| NicpStage { stiffness, landmark_weight, iterations };
        NicpOptions {
            stages: vec![
                st(50.0, 10.0, 3),
                st(20.0, 5.0, 3),
                st(10.0, 2.0, 3),
                st(5.0, 1.0, 3),
                st(2.0, 0.5, 3),
                st(1.0, 0.2, 3),
                st(0.5, 0.1, 3),
            ],
            gamma: 1.0,
            max_distance: f64::INFINITY,
            max_normal_angle_deg: 60.0,
            reject_boundary: true,
            tolerance: 0.0,
            reverse_weight: 0.0,
            reverse_below: 0.0,
        }
    }
}

/// A landmark: a point on the template (three vertices, barycentric weights) and
/// where it must go (caller's units).
#[derive(Clone, Copy, Debug)]
pub struct Landmark {
    pub vertices: [u32; 3],
    pub weights: [f64; 3],
    pub target: [f64; 3],
}

/// What one stage did.
#[derive(Clone, Debug)]
pub struct StageReport {
    pub stiffness: f64,
    pub landmark_weight: f64,
    pub iterations: usize,
    /// Accepted correspondences after the last solve of the stage.
    pub accepted: usize,
    /// Mean distance of the accepted correspondences (caller's units).
    pub mean_distance: f64,
}

/// What [`nicp`] did.
#[derive(Clone, Debug)]
pub struct NicpReport {
    pub stages: Vec<StageReport>,
    pub iterations: usize,
    /// Whether the target's normals were flipped to agree with the template's.
    pub target_flipped: bool,
    /// Per template vertex: whether it had an accepted correspondence at the end.
    pub matched: Vec<bool>,
    /// Seconds in correspondence search and in the sparse solves.
    pub match_s: f64,
    pub solve_s: f64,
}

/// Per-vertex area-weighted normals (unnormalised sums, then normalised).
pub fn vertex_normals(p: &[[f64; 3]], tris: &[[u32; 3]]) -> Vec<[f64; 3]> {
    let mut n = vec![[0.0f64; 3]; p.len()];
    for t in tris {
        let [a, b, c] = t.map(|i| i as usize);
        if a >= p.len() || b >= p.len() || c >= p.len() {
            continue;
        }
        let u = sub(p[b], p[a]);
        let v = sub(p[c], p[a]);
        let f = cross(u, v);
        for i in [a, b, c] {
            for k in 0..3 {
                n[i][k] += f[k];
            }
        }
    }
    for v in &mut n {
        let l = dot(*v, *v).sqrt();
        if l > 0.0 {
            *v = v.map(|x| x / l);
        }
    }
    n
}

/// Edges used by exactly one triangle.
pub fn boundary_edges(tris: &[[u32; 3]]) -> std::collections::HashSet<(u32, u32)> {
    let mut count: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
    for t in tris {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            *count.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    count.into_iter().filter(|(_, c)| *c == 1).map(|(e, _)| e).collect()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn seg_dist2(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab = sub(b, a);
    let l = dot(ab, ab);
    let t = if l > 0.0 { (dot(sub(p, a), ab) / l).clamp(0.0, 1.0) } else { 0.0 };
    let q = [a[0] + ab[0] * t, a[1] + ab[1] * t, a[2] + ab[2] * t];
    let d = sub(p, q);
    dot(d, d)
}

/// A target mesh prepared for correspondence search.
pub struct Target {
    bvh: MeshBvh,
    positions: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    boundary: std::collections::HashSet<(u32, u32)>,
    normals: Vec<[f64; 3]>,
    /// Tolerance for "on a boundary edge" (squared, caller's units).
    on_edge2: f64,
}

impl Target {
    pub fn new(positions: &[[f64; 3]], triangles: &[[u32; 3]]) -> Target {
        let n = positions.len() as u32;
        let triangles: Vec<[u32; 3]> = triangles.iter().copied().filter(|t| t.iter().all(|&i| i < n)).collect();
        let pf: Vec<[f32; 3]> = positions.iter().map(|p| p.map(|x| x as f32)).collect();
        let bvh = MeshBvh::new(&pf, &triangles);
        let normals = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| positions[i as usize]);
                let f = cross(sub(b, a), sub(c, a));
                let l = dot(f, f).sqrt();
                if l > 0.0 {
                    f.map(|x| x / l)
                } else {
                    [0.0; 3]
                }
            })
            .collect();
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let diag = dot(sub(hi, lo), sub(hi, lo)).sqrt();
        let on_edge = (diag * 1e-6).max(1e-12);
        Target {
            bvh,
            boundary: boundary_edges(&triangles),
            positions: positions.to_vec(),
            triangles,
            normals,
            on_edge2: on_edge * on_edge,
        }
    }

    /// Closest point, its triangle's normal, and whether it lies on a boundary edge.
    pub fn closest(&self, p: [f64; 3]) -> Option<([f64; 3], [f64; 3], bool, f64)> {
        let c = self.bvh.closest(p)?;
        let t = *self.triangles.get(c.triangle as usize)?;
        let mut on_boundary = false;
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            if self.boundary.contains(&(a.min(b), a.max(b)))
                && seg_dist2(c.point, self.positions[a as usize], self.positions[b as usize]) <= self.on_edge2
            {
                on_boundary = true;
            }
        }
        Some((c.point, self.normals[c.triangle as usize], on_boundary, c.distance))
    }
}

/// Deforms `template` (vertices, triangles) onto `target` by optimal-step NICP.
/// `data_weight[i]` scales vertex i's data term (0 = never matched, e.g. inner parts);
/// returns the deformed vertices (caller's units) and the report.
pub fn nicp(
    template: &[[f64; 3]],
    triangles: &[[u32; 3]],
    target: &Target,
    landmarks: &[Landmark],
    data_weight: &[f64],
    opts: &NicpOptions,
) -> Result<(Vec<[f64; 3]>, NicpReport), SolverError> {
    let n = template.len();
    if n == 0 || data_weight.len() != n {
        return Err(SolverError::Invalid(format!("template has {n} vertices and {} data weights", data_weight.len())));
    }
    // Normalised frame: centroid 0, RMS radius 1.
    let mut centre = [0.0f64; 3];
    for p in template {
        for k in 0..3 {
            centre[k] += p[k] / n as f64;
        }
    }
    let scale = (template.iter().map(|p| dot(sub(*p, centre), sub(*p, centre))).sum::<f64>() / n as f64).sqrt();
    if !(scale.is_finite() && scale > 0.0) {
        return Err(SolverError::Invalid("degenerate template".into()));
    }
    let norm = |p: [f64; 3]| sub(p, centre).map(|x| x / scale);
    let v: Vec<[f64; 3]> = template.iter().map(|&p| norm(p)).collect();
    let edges = mesh_edges(triangles, n);
    let solver = StiffSolver::new(&vec![true; n], &edges, 4, 3)?;
    // Identity transforms.
    let mut x = vec![0.0f64; n * 12];
    for i in 0..n {
        for r in 0..3 {
            x[(i * 4 + r) * 3 + r] = 1.0;
        }
    }
    let apply = |x: &[f64]| -> Vec<[f64; 3]> {
        (0..n)
            .map(|i| {
                let h = [v[i][0], v[i][1], v[i][2], 1.0];
                std::array::from_fn(|c| (0..4).map(|r| h[r] * x[(i * 4 + r) * 3 + c]).sum::<f64>())
            })
            .collect()
    };
    let cos_max = opts.max_normal_angle_deg.to_radians().cos();
    let max_d = opts.max_distance / scale;
    let lm_rows = |beta: f64| -> Vec<Row> {
        landmarks
            .iter()
            .filter(|l| l.vertices.iter().all(|&i| (i as usize) < n))
            .map(|l| {
                let mut coeffs = [[0.0; 4]; 3];
                for k in 0..3 {
                    let p = v[l.vertices[k] as usize];
                    let b = l.weights[k];
                    coeffs[k] = [b * p[0], b * p[1], b * p[2], b];
                }
                let t = norm(l.target);
                Row { vertices: l.vertices, coeffs, weight: beta, target: [t[0], t[1], t[2]] }
            })
            .collect()
    };
    let gamma = [1.0, 1.0, 1.0, opts.gamma];
    let mut flip: Option<bool> = None;
    let mut stages = Vec::new();
    let mut total = 0;
    let mut matched = vec![false; n];
    let mut current = apply(&x);
    let (mut match_s, mut solve_s) = (0.0, 0.0);
    for st in &opts.stages {
        let mut rep = StageReport {
            stiffness: st.stiffness,
            landmark_weight: st.landmark_weight,
            iterations: 0,
            accepted: 0,
            mean_distance: f64::NAN,
        };
        for _ in 0..st.iterations {
            let tm = std::time::Instant::now();
            let normals = vertex_normals(&current, triangles);
            let found: Vec<Option<([f64; 3], f64, f64)>> = (0..n)
                .into_par_iter()
                .map(|i| {
                    if data_weight[i] <= 0.0 {
                        return None;
                    }
                    let p = current[i];
                    let q = [p[0] * scale + centre[0], p[1] * scale + centre[1], p[2] * scale + centre[2]];
                    let (c, nt, on_b, d) = target.closest(q)?;
                    if opts.reject_boundary && on_b {
                        return None;
                    }
                    Some((norm(c), dot(nt, normals[i]), d / scale))
                })
                .collect();
            if flip.is_none() {
                let (pos, neg) =
                    found.iter().flatten().fold(
                        (0usize, 0usize),
                        |(a, b), f| {
                            if f.1 >= 0.0 {
                                (a + 1, b)
                            } else {
                                (a, b + 1)
                            }
                        },
                    );
                flip = Some(neg > pos);
            }
            let sign = if flip == Some(true) { -1.0 } else { 1.0 };
            let mut rows = lm_rows(st.landmark_weight);
            let (mut acc, mut dsum) = (0usize, 0.0);
            for (i, f) in found.iter().enumerate() {
                matched[i] = false;
                let Some((c, cos, d)) = *f else { continue };
                if d > max_d || sign * cos < cos_max {
                    continue;
                }
                matched[i] = true;
                acc += 1;
                dsum += d;
                rows.push(Row::single(i as u32, [v[i][0], v[i][1], v[i][2], 1.0], data_weight[i], c));
            }
            if opts.reverse_weight > 0.0 && st.stiffness <= opts.reverse_below {
                rows.extend(reverse_rows(
                    &current,
                    triangles,
                    &normals,
                    target,
                    &v,
                    centre,
                    scale,
                    max_d,
                    cos_max,
                    sign,
                    opts.reverse_weight,
                ));
            }
            let damping = 1e-6 * st.stiffness.max(1e-3);
            match_s += tm.elapsed().as_secs_f64();
            let ts = std::time::Instant::now();
            let next = solver.solve(st.stiffness, &gamma, &rows, damping, &x)?;
            solve_s += ts.elapsed().as_secs_f64();
            let moved = apply(&next);
            let mean_move = moved.iter().zip(&current).map(|(a, b)| dot(sub(*a, *b), sub(*a, *b)).sqrt()).sum::<f64>()
                / n as f64
                * scale;
            x = next;
            current = moved;
            rep.iterations += 1;
            rep.accepted = acc;
            rep.mean_distance = if acc > 0 { dsum / acc as f64 * scale } else { f64::NAN };
            total += 1;
            if mean_move < opts.tolerance {
                break;
            }
        }
        stages.push(rep);
    }
    let out = current
        .iter()
        .map(|p| [p[0] * scale + centre[0], p[1] * scale + centre[1], p[2] * scale + centre[2]])
        .collect();
    Ok((out, NicpReport { stages, iterations: total, target_flipped: flip == Some(true), matched, match_s, solve_s }))
}

/// The reverse rows of [`NicpOptions::reverse_weight`] (normalised frame).
fn reverse_rows(
    current: &[[f64; 3]],
    triangles: &[[u32; 3]],
    normals: &[[f64; 3]],
    target: &Target,
    v: &[[f64; 3]],
    centre: [f64; 3],
    scale: f64,
    max_d: f64,
    cos_max: f64,
    sign: f64,
    weight: f64,
) -> Vec<Row> {
    let n = current.len() as u32;
    let tris: Vec<[u32; 3]> = triangles.iter().copied().filter(|t| t.iter().all(|&i| i < n)).collect();
    let pf: Vec<[f32; 3]> = current.iter().map(|p| p.map(|x| x as f32)).collect();
    let bvh = MeshBvh::new(&pf, &tris);
    let tmpl_boundary = boundary_edges(&tris);
    (0..target.positions.len())
        .into_par_iter()
        .filter_map(|k| {
            let q = target.positions[k];
            let qn = sub(q, centre).map(|x| x / scale);
            let c = bvh.closest(qn)?;
            if c.distance > max_d {
                return None;
            }
            let t = *tris.get(c.triangle as usize)?;
            let [a, b, cc] = t.map(|i| current[i as usize]);
            for (i, j) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                if tmpl_boundary.contains(&(i.min(j), i.max(j)))
                    && seg_dist2(c.point, current[i as usize], current[j as usize]) < 1e-14
                {
                    return None;
                }
            }
            // Barycentrics of the closest point.
            let (e0, e1, e2) = (sub(b, a), sub(cc, a), sub(c.point, a));
            let (d00, d01, d11, d20, d21) = (dot(e0, e0), dot(e0, e1), dot(e1, e1), dot(e2, e0), dot(e2, e1));
            let den = d00 * d11 - d01 * d01;
            if den.abs() < 1e-30 {
                return None;
            }
            let w1 = (d11 * d20 - d01 * d21) / den;
            let w2 = (d00 * d21 - d01 * d20) / den;
            let w = [1.0 - w1 - w2, w1, w2];
            let nt = t.iter().zip(&w).fold([0.0; 3], |acc, (&i, &wi)| {
                let m = normals[i as usize];
                [acc[0] + wi * m[0], acc[1] + wi * m[1], acc[2] + wi * m[2]]
            });
            // The target's normal at its vertex: the mean of its triangles' is not kept;
            // use the closest target triangle to the template point instead.
            let (_, tn, on_b, _) = target.closest(q)?;
            if on_b {
                return None;
            }
            let l = dot(nt, nt).sqrt();
            if l <= 0.0 || sign * dot(tn, nt) / l < cos_max {
                return None;
            }
            let mut coeffs = [[0.0; 4]; 3];
            for s in 0..3 {
                let p = v[t[s] as usize];
                coeffs[s] = [w[s] * p[0], w[s] * p[1], w[s] * p[2], w[s]];
            }
            Some(Row { vertices: t, coeffs, weight, target: qn })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(k: usize, f: impl Fn(f64, f64) -> f64) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        for j in 0..=k {
            for i in 0..=k {
                let (x, y) = (i as f64 / k as f64, j as f64 / k as f64);
                p.push([x, y, f(x, y)]);
            }
        }
        let mut t = Vec::new();
        let id = |i: usize, j: usize| (j * (k + 1) + i) as u32;
        for j in 0..k {
            for i in 0..k {
                t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        (p, t)
    }

    #[test]
    fn flat_sheet_follows_a_bump_where_the_target_exists() {
        let (tp, tt) = grid(20, |_, _| 0.0);
        let bump = |x: f64, y: f64| 0.1 * (-((x - 0.5).powi(2) + (y - 0.5).powi(2)) / 0.05).exp();
        // Target: a finer grid, its right quarter missing.
        let (gp, gt) = grid(30, bump);
        let keep: Vec<[u32; 3]> = gt.into_iter().filter(|t| t.iter().all(|&i| gp[i as usize][0] <= 0.75)).collect();
        let target = Target::new(&gp, &keep);
        let (out, rep) = nicp(&tp, &tt, &target, &[], &vec![1.0; tp.len()], &NicpOptions::default()).expect("nicp");
        assert!(rep.iterations > 0);
        let (mut worst, mut sum, mut cnt) = (0.0f64, 0.0, 0);
        for p in out.iter() {
            if p[0] < 0.7 && p[0] > 0.05 && p[1] > 0.05 && p[1] < 0.95 {
                let e = (p[2] - bump(p[0], p[1])).abs();
                worst = worst.max(e);
                sum += e;
                cnt += 1;
            }
        }
        // The bump is 0.1 high on a 20×20 sheet: the coarse sheet follows it to a few
        // thousandths, its narrow peak to 2 % of the sheet.
        assert!(worst < 0.02 && sum / (cnt as f64) < 0.004, "worst {worst}, mean {}", sum / cnt as f64);
        // Where the target is missing the sheet stays smooth (no fold back onto the cut).
        assert!(out.iter().all(|p| p[0] < 1.2 && p[2].abs() < 0.2));
    }
}
