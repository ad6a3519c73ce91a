//! The refinement past the model's span (issue 10, point 3).
//!
//! A linear model cannot represent a real face exactly; after the model fit, each
//! round
//! 1. re-registers every view rigidly to the current mesh (point-to-plane ICP with
//!    projective association: the rendered surface point and normal of each face pixel
//!    against the filtered depth at that pixel, residuals beyond 10 mm dropped), then
//! 2. solves for a displacement `D_i` along the fitted model's normal `n_i` of every
//!    face-region vertex: with `r_iv` the point-to-plane distance from vertex i to the
//!    depth surface of view v where i is visible (weight `w_iv` = cosine of the viewing
//!    angle), minimise
//!    `Σ_i Σ_v w_iv (D_i − D_i⁰ − r_iv)² + λ Σ_(i,j)∈edges (D_i − D_j)²`
//!    with `D = 0` beyond a band of [`RAMP_RINGS`] vertex rings around the face
//!    region (a membrane pinned there; the band has no data, so the displacement ramps
//!    down across it instead of stepping at the region's edge), by sparse Cholesky in the non-rigid solver shared with scan registration (`hifihead_geometry::solver`). The prior acts on the total displacement, so later rounds
//!    do not add up smoothing or noise.
//!
//! In the model's `eyes` region only residuals within [`EYE_MAX_RESIDUAL_MM`] count:
//! a sensor sees the eyeball and lashes there, and the lid rolling into the socket
//! behind them must not be pulled out onto the eyeball. Holes in the depth get no data term and are filled smoothly by the membrane;
//! residuals beyond `max_residual_mm` are outliers.

use hifihead_core::{Camera, Pose};
use hifihead_morph::MorphableModel;
use hifihead_render::{render, Albedo, Outputs, RenderOptions, Scene, View, NO_TRIANGLE};
use serde::Serialize;

use crate::views::FitView;
use crate::Result;

/// Rings of vertices around the data region over which the displacement ramps to 0.
pub const RAMP_RINGS: usize = 6;
/// Largest residual (mm) that counts in the model's `eyes` region.
pub const EYE_MAX_RESIDUAL_MM: f64 = 1.5;

/// Options of [`refine_depth`].
#[derive(Clone, Copy, Debug)]
pub struct RefineOptions {
    pub rounds: usize,
    pub smoothness: f64,
    pub max_residual_mm: f64,
    /// Rigid ICP iterations per view per round.
    pub icp_iterations: usize,
    /// Free vertices: all but the model's `back_head` region (else the `face` region).
    pub whole_front: bool,
    /// Treat the `eyes` region like the rest of the face (no tighter residual cut).
    pub eye_data: bool,
}

/// What the refinement did.
#[derive(Clone, Debug, Serialize)]
pub struct RefineReport {
    pub rounds: usize,
    /// Face vertices that moved, and those of them with depth data.
    pub free_vertices: usize,
    pub data_vertices: usize,
    pub displacement_rms_mm: f64,
    pub displacement_max_mm: f64,
    /// Median point-to-plane residual of the face pixels per view (mm), before and after.
    pub residual_before_mm: Vec<f64>,
    pub residual_after_mm: Vec<f64>,
}

/// The refined vertices (the whole head: only the face region moves), the views'
/// re-registered poses and the report.
#[derive(Clone, Debug)]
pub struct Refined {
    pub vertices: Vec<[f32; 3]>,
    pub poses: Vec<Pose>,
    pub report: RefineReport,
}

fn render_geometry(
    model: &MorphableModel,
    v: &[[f32; 3]],
    camera: &Camera,
    pose: &Pose,
) -> Result<hifihead_render::Frame<f32>> {
    let scene = Scene { positions: v, triangles: &model.topology.triangles, albedo: Albedo::Uniform([1.0; 3]) };
    let view = View { camera: *camera, camera_from_head: *pose, sh: [0.0; 27] };
    let opts = RenderOptions { outputs: Outputs { normal: true, ..Default::default() }, ..Default::default() };
    Ok(render(&scene, &view, &opts)?)
}

/// Point-to-plane residuals (observed − model, metres) of the face pixels of a view,
/// with the camera-frame model point and normal: projective association.
fn pixel_pairs(
    frame: &hifihead_render::Frame<f32>,
    view: &FitView,
    face_tri: &[bool],
) -> Vec<([f64; 3], [f64; 3], f64)> {
    let Some(nimg) = &frame.normal else { return Vec::new() };
    let cam = &view.camera;
    let mut out = Vec::new();
    for y in 0..frame.height() {
        for x in 0..frame.width() {
            let t = frame.triangle.get(x, y, 0);
            if t == NO_TRIANGLE || !face_tri[t as usize] {
                continue;
            }
            let zo = view.depth.get(x, y, 0) as f64;
            let zm = frame.depth.get(x, y, 0) as f64;
            if !(zo.is_finite() && zo > 0.0 && zm.is_finite()) {
                continue;
            }
            let p = cam.unproject(x as f64, y as f64, zm);
            let q = cam.unproject(x as f64, y as f64, zo);
            let n = [nimg.get(x, y, 0) as f64, nimg.get(x, y, 1) as f64, nimg.get(x, y, 2) as f64];
            let r = n[0] * (q[0] - p[0]) + n[1] * (q[1] - p[1]) + n[2] * (q[2] - p[2]);
            out.push((p, n, r));
        }
    }
    out
}

fn median_abs_mm(pairs: &[([f64; 3], [f64; 3], f64)]) -> f64 {
    if pairs.is_empty() {
        return f64::NAN;
    }
    let mut v: Vec<f64> = pairs.iter().map(|p| p.2.abs() * 1e3).collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Rigid point-to-plane ICP of one view onto the mesh `v`; returns the new pose.
pub fn icp_view(
    model: &MorphableModel,
    v: &[[f32; 3]],
    view: &FitView,
    pose: Pose,
    face_tri: &[bool],
    iterations: usize,
) -> Result<Pose> {
    let mut pose = pose;
    for it in 0..iterations {
        let frame = render_geometry(model, v, &view.camera, &pose)?;
        let pairs = pixel_pairs(&frame, view, face_tri);
        let cut = if it == 0 { 0.010 } else { 0.005 };
        let mut ata = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        let mut atb = nalgebra::SVector::<f64, 6>::zeros();
        let mut used = 0usize;
        for (p, n, r) in &pairs {
            if r.abs() > cut {
                continue;
            }
            // Model point moves as p' = p + δω × p + δt: r(δ) = r − (p × n)·δω − n·δt.
            let pxn = [p[1] * n[2] - p[2] * n[1], p[2] * n[0] - p[0] * n[2], p[0] * n[1] - p[1] * n[0]];
            let j = nalgebra::SVector::<f64, 6>::from_column_slice(&[pxn[0], pxn[1], pxn[2], n[0], n[1], n[2]]);
            ata += j * j.transpose();
            atb += j * *r;
            used += 1;
        }
        if used < 200 {
            break;
        }
        for d in 0..6 {
            ata[(d, d)] += 1e-9 * used as f64;
        }
        let Some(delta) = ata.cholesky().map(|c| c.solve(&atb)) else { break };
        if delta.iter().any(|d| !d.is_finite()) {
            break;
        }
        let inc = Pose::new([delta[0], delta[1], delta[2]], [delta[3], delta[4], delta[5]]);
        pose = inc.compose(&pose);
        if delta.norm() < 1e-6 {
            break;
        }
    }
    Ok(pose)
}

/// Unique undirected edges of the triangles.
fn edges(triangles: &[[u32; 3]], n: usize) -> Vec<Vec<u32>> {
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    for t in triangles {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            if (a as usize) < n && (b as usize) < n {
                adj[a as usize].push(b);
                adj[b as usize].push(a);
            }
        }
    }
    for l in &mut adj {
        l.sort_unstable();
        l.dedup();
    }
    adj
}

/// Runs the refinement from the fitted model shape `base` and the views' poses.
pub fn refine_depth(
    model: &MorphableModel,
    base: &[[f32; 3]],
    views: &[FitView],
    poses: &[Pose],
    face_tri: &[bool],
    opts: &RefineOptions,
) -> Result<Refined> {
    let n = base.len();
    let face_w: Vec<f32> = match model.regions.get("face") {
        Some(m) if m.weights.len() == n => m.weights.clone(),
        _ => vec![1.0; n],
    };
    let back: Option<&Vec<f32>> = model.regions.get("back_head").map(|m| &m.weights).filter(|w| w.len() == n);
    let free: Vec<bool> = match (opts.whole_front, back) {
        (true, Some(b)) => b.iter().map(|&w| w < 0.5).collect(),
        _ => face_w.iter().map(|&w| w > 0.5).collect(),
    };
    let normals = hifihead_core::mesh::vertex_normals(base, &model.topology.triangles);
    let adj = edges(&model.topology.triangles, n);
    // Data come from the region; the membrane also spans a band of `RAMP_RINGS` rings
    // around it (no data there), so the displacement ramps down to the pinned border
    // instead of stepping at the region's edge.
    let data_region = free.clone();
    let mut free = free;
    let mut frontier: Vec<usize> = (0..n).filter(|&i| free[i]).collect();
    for _ in 0..RAMP_RINGS {
        let mut next = Vec::new();
        for &i in &frontier {
            for &j in &adj[i] {
                if !free[j as usize] {
                    free[j as usize] = true;
                    next.push(j as usize);
                }
            }
        }
        frontier = next;
    }
    // In the eye region a sensor sees the eyeball and lashes, not the lid that rolls
    // into the socket behind them: residuals there count only within
    // `EYE_MAX_RESIDUAL_MM` (a lid on the eyeball agrees to that; the socket does not).
    let eyes: Option<&Vec<f32>> =
        model.regions.get("eyes").map(|m| &m.weights).filter(|w| w.len() == n && !opts.eye_data);
    let max_res: Vec<f64> = (0..n)
        .map(|i| if eyes.is_some_and(|e| e[i] > 0.5) { EYE_MAX_RESIDUAL_MM.min(opts.max_residual_mm) } else { opts.max_residual_mm } * 1e-3)
        .collect();
    let mut poses = poses.to_vec();
    let mut disp = vec![0.0f64; n];
    let mut current = base.to_vec();
    let residual_before: Vec<f64> = views
        .iter()
        .zip(&poses)
        .map(|(v, p)| {
            render_geometry(model, &current, &v.camera, p).map(|f| median_abs_mm(&pixel_pairs(&f, v, face_tri)))
        })
        .collect::<Result<_>>()?;
    let mut data_vertices = 0;
    for _round in 0..opts.rounds {
        for (vi, view) in views.iter().enumerate() {
            poses[vi] = icp_view(model, &current, view, poses[vi], face_tri, opts.icp_iterations)?;
        }
        // Data terms: a_i (Σ w) and b_i (Σ w · target displacement).
        let mut a = vec![0.0f64; n];
        let mut b = vec![0.0f64; n];
        for (vi, view) in views.iter().enumerate() {
            let frame = render_geometry(model, &current, &view.camera, &poses[vi])?;
            let r = poses[vi].rotation_matrix();
            let cam = &view.camera;
            for i in 0..n {
                if !data_region[i] {
                    continue;
                }
                let p = frame.camera_positions[i];
                let p = [p[0] as f64, p[1] as f64, p[2] as f64];
                let Some(uv) = cam.project(p) else { continue };
                let (x, y) = (uv[0].round(), uv[1].round());
                if x < 0.0 || y < 0.0 || x >= cam.width as f64 || y >= cam.height as f64 {
                    continue;
                }
                let (xi, yi) = (x as usize, y as usize);
                let zr = frame.depth.get(xi, yi, 0) as f64;
                if !(zr.is_finite() && (zr - p[2]).abs() < 2.5e-3) {
                    continue;
                }
                let Some(zo) = sample_depth(&view.depth, uv[0], uv[1]) else { continue };
                let q = cam.unproject(uv[0], uv[1], zo);
                let nh = normals[i];
                let nc = [
                    r[(0, 0)] * nh[0] as f64 + r[(0, 1)] * nh[1] as f64 + r[(0, 2)] * nh[2] as f64,
                    r[(1, 0)] * nh[0] as f64 + r[(1, 1)] * nh[1] as f64 + r[(1, 2)] * nh[2] as f64,
                    r[(2, 0)] * nh[0] as f64 + r[(2, 1)] * nh[1] as f64 + r[(2, 2)] * nh[2] as f64,
                ];
                let len = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                let cos = -(nc[0] * p[0] + nc[1] * p[1] + nc[2] * p[2]) / len;
                if cos < 0.25 {
                    continue;
                }
                let res = nc[0] * (q[0] - p[0]) + nc[1] * (q[1] - p[1]) + nc[2] * (q[2] - p[2]);
                if res.abs() > max_res[i] {
                    continue;
                }
                a[i] += cos;
                b[i] += cos * (disp[i] + res);
            }
        }
        data_vertices = a.iter().zip(&free).filter(|(&ai, &f)| f && ai > 0.0).count();
        disp = solve_membrane(&a, &b, &free, &adj, opts.smoothness, &disp);
        for i in 0..n {
            let d = disp[i] as f32;
            current[i] =
                [base[i][0] + d * normals[i][0], base[i][1] + d * normals[i][1], base[i][2] + d * normals[i][2]];
        }
    }
    let residual_after: Vec<f64> = views
        .iter()
        .zip(&poses)
        .map(|(v, p)| {
            render_geometry(model, &current, &v.camera, p).map(|f| median_abs_mm(&pixel_pairs(&f, v, face_tri)))
        })
        .collect::<Result<_>>()?;
    let moved: Vec<f64> = disp.iter().zip(&free).filter(|(_, &f)| f).map(|(d, _)| d * 1e3).collect();
    let rms =
        if moved.is_empty() { 0.0 } else { (moved.iter().map(|d| d * d).sum::<f64>() / moved.len() as f64).sqrt() };
    let max = moved.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    Ok(Refined {
        vertices: current,
        poses,
        report: RefineReport {
            rounds: opts.rounds,
            free_vertices: moved.len(),
            data_vertices,
            displacement_rms_mm: rms,
            displacement_max_mm: max,
            residual_before_mm: residual_before,
            residual_after_mm: residual_after,
        },
    })
}

/// Bilinear depth where the four neighbours are valid and within 5 mm of each other,
/// else the nearest valid one.
fn sample_depth(depth: &hifihead_core::Image<f32>, u: f64, v: f64) -> Option<f64> {
    let (w, h) = (depth.width(), depth.height());
    if u < 0.0 || v < 0.0 || u > (w - 1) as f64 || v > (h - 1) as f64 {
        return None;
    }
    let (x0, y0) = (u.floor() as usize, v.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let z = [depth.get(x0, y0, 0), depth.get(x1, y0, 0), depth.get(x0, y1, 0), depth.get(x1, y1, 0)];
    let valid = |z: f32| z.is_finite() && z > 0.0;
    if z.iter().all(|&q| valid(q)) {
        let lo = z.iter().fold(f32::INFINITY, |m, &q| m.min(q));
        let hi = z.iter().fold(0.0f32, |m, &q| m.max(q));
        if hi - lo < 5e-3 {
            let (ax, ay) = (u - x0 as f64, v - y0 as f64);
            let top = z[0] as f64 * (1.0 - ax) + z[1] as f64 * ax;
            let bot = z[2] as f64 * (1.0 - ax) + z[3] as f64 * ax;
            return Some(top * (1.0 - ay) + bot * ay);
        }
    }
    let (xn, yn) = (u.round() as usize, v.round() as usize);
    let zn = depth.get(xn.min(w - 1), yn.min(h - 1), 0);
    valid(zn).then_some(zn as f64)
}

/// Solves `(diag(a) + λ L) D = b` on the free vertices (D = 0 elsewhere, pinned) with
/// the one non-rigid solver of the project ([`hifihead_geometry::solver`], shared with
/// scan registration): blocks of one unknown, a data row `a_i (D_i − b_i / a_i)²`
/// per vertex with data, the membrane on the edges, sparse Cholesky. A free part
/// with neither data nor a pinned neighbour keeps `start` (a 10⁻⁹ damping toward it).
fn solve_membrane(a: &[f64], b: &[f64], free: &[bool], adj: &[Vec<u32>], lambda: f64, start: &[f64]) -> Vec<f64> {
    use hifihead_geometry::solver::{Row, StiffSolver};
    let n = a.len();
    let edges: Vec<(u32, u32)> =
        (0..n).flat_map(|i| adj[i].iter().filter(move |&&j| (j as usize) > i).map(move |&j| (i as u32, j))).collect();
    let rows: Vec<Row> = (0..n)
        .filter(|&i| free[i] && a[i] > 0.0)
        .map(|i| Row::single(i as u32, [1.0, 0.0, 0.0, 0.0], a[i], [b[i] / a[i], 0.0, 0.0]))
        .collect();
    let pinned = |_| (0..n).map(|i| if free[i] { start[i] } else { 0.0 }).collect::<Vec<f64>>();
    let Ok(solver) = StiffSolver::new(free, &edges, 1, 1) else { return pinned(()) };
    let damping = 1e-9 * lambda.max(1e-12);
    match solver.solve(lambda, &[1.0; 4], &rows, damping, start) {
        Ok(x) => x,
        Err(e) => {
            tracing::warn!("refinement: membrane solve failed ({e}); displacements kept");
            pinned(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn membrane_solve_fits_data_and_fills_holes() {
        // A chain 0-1-2-3-4-5 with 0 and 5 pinned; data on 1 and 4 only.
        let n = 6;
        let adj: Vec<Vec<u32>> = (0..n as u32)
            .map(|i| [i.checked_sub(1), (i + 1 < n as u32).then_some(i + 1)].into_iter().flatten().collect())
            .collect();
        // edges() of two triangles: unique, symmetric neighbour lists.
        assert_eq!(edges(&[[0, 1, 2], [2, 1, 3]], 4), vec![vec![1, 2], vec![0, 2, 3], vec![0, 1, 3], vec![1, 2]]);
        let free = vec![false, true, true, true, true, false];
        let mut a = vec![0.0; n];
        let mut b = vec![0.0; n];
        a[1] = 100.0;
        b[1] = 100.0 * 2.0;
        a[4] = 100.0;
        b[4] = 100.0 * 2.0;
        let x = solve_membrane(&a, &b, &free, &adj, 0.01, &vec![0.0; n]);
        assert_eq!(x[0], 0.0);
        assert_eq!(x[5], 0.0);
        assert!((x[1] - 2.0).abs() < 0.01 && (x[4] - 2.0).abs() < 0.01, "{x:?}");
        // The hole between the data is filled at the data's level.
        assert!((x[2] - 2.0).abs() < 0.05 && (x[3] - 2.0).abs() < 0.05, "{x:?}");
        // Strong smoothing pulls everything to the pinned border.
        let y = solve_membrane(&a, &b, &free, &adj, 1e6, &vec![0.0; n]);
        assert!(y.iter().all(|v| v.abs() < 0.01), "{y:?}");
    }
}
