//! Head-pose refinement on depth: rigid point-to-plane ICP of a frame's depth (inside
//! the landmark box) against the morphable model's mean face, started from the PnP
//! pose.
//!
//! Why: PnP is only as good as the 2-D landmarks, and dlib's 68-point predictor drifts
//! towards a frontal shape on strongly turned faces (on the synthetic captures its inner
//! points are off by 20–30 px at 40° yaw, and PnP then says 10–25°). The depth of the
//! face does not care: the nose, brows and cheeks pin the rotation. Each iteration
//! takes the depth samples (at most [`MAX_SAMPLES`], a regular grid over the box) into
//! the head frame, pairs each with its nearest mean-face vertex (looked up in a 3-mm
//! voxel table built once from a dense grid of 1-cm cells),
//! keeps pairs closer than a threshold shrinking from 4 cm to 1 cm, and solves the
//! linearised point-to-plane problem for a small rigid motion. The mean face is not the
//! subject's, so a few millimetres of residual remain; the rotation is what matters.

use hifihead_core::{Camera, DepthMap, Pose};
use hifihead_morph::MorphableModel;
use nalgebra::{Matrix6, Rotation3, Vector3, Vector6};

/// Most depth samples per frame.
pub const MAX_SAMPLES: usize = 900;
/// Most depth samples of [`FaceIcp::refine_quick`].
pub const QUICK_SAMPLES: usize = 300;
/// Iterations of [`FaceIcp::refine_quick`].
pub const QUICK_ITERATIONS: usize = 4;
/// Pair-distance threshold per iteration (metres).
const FULL_SCHEDULE: [f64; 12] = [0.04, 0.03, 0.02, 0.015, 0.012, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01];
/// The schedule of [`FaceIcp::refine_near`]: from a pose within a few millimetres and
/// degrees (the same frame's fit on a slightly different face), the end of
/// [`FULL_SCHEDULE`].
const NEAR_SCHEDULE: [f64; 8] = [0.015, 0.012, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01];
const CELL_M: f64 = 0.01;

/// The mean face, indexed for nearest-vertex queries.
#[derive(Debug)]
pub struct FaceIcp {
    /// The model vertex of each point.
    vertices: Vec<u32>,
    points: Vec<Vector3<f64>>,
    normals: Vec<Vector3<f64>>,
    grid: CellGrid,
    near: NearTable,
}

/// Edge of the voxels of [`NearTable`], metres.
const VOXEL_M: f64 = 0.003;

/// The nearest mean-face point of every voxel centre of a 3-mm lattice over the face's
/// bounds grown by 1.5 cm (`u32::MAX`: none within the cell search's reach). A query
/// takes the nearest to it of the ≤ 8 points stored at the voxel centres around it —
/// within a fraction of a millimetre of the exact nearest point on the ≈ 3-mm vertex
/// spacing of the face, at 8 distance evaluations instead of a 27-cell search.
#[derive(Debug)]
struct NearTable {
    origin: Vector3<f64>,
    dims: [usize; 3],
    nearest: Vec<u32>,
}
/// The mean-face points binned into 1-cm cells: a dense box of cells over the points'
/// bounds, each cell a range of `order` (compressed rows), so that a lookup is an index
/// computation instead of a hash.
#[derive(Debug)]
struct CellGrid {
    /// Cell coordinates of the first cell.
    origin: [i32; 3],
    dims: [usize; 3],
    /// `start[c]..start[c + 1]` indexes `order` for cell `c`.
    start: Vec<u32>,
    order: Vec<u32>,
}

impl CellGrid {
    fn new(points: &[Vector3<f64>]) -> Self {
        let cells: Vec<(i32, i32, i32)> = points.iter().map(cell).collect();
        let (mut lo, mut hi) = ([i32::MAX; 3], [i32::MIN; 3]);
        for c in &cells {
            for (k, v) in [c.0, c.1, c.2].into_iter().enumerate() {
                lo[k] = lo[k].min(v);
                hi[k] = hi[k].max(v);
            }
        }
        if cells.is_empty() {
            return CellGrid { origin: [0; 3], dims: [0; 3], start: vec![0], order: Vec::new() };
        }
        let dims = [0, 1, 2].map(|k| (hi[k] - lo[k] + 1) as usize);
        let index = |c: &(i32, i32, i32)| {
            ((c.2 - lo[2]) as usize * dims[1] + (c.1 - lo[1]) as usize) * dims[0] + (c.0 - lo[0]) as usize
        };
        let total = dims[0] * dims[1] * dims[2];
        let mut count = vec![0u32; total + 1];
        for c in &cells {
            count[index(c) + 1] += 1;
        }
        for i in 0..total {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut order = vec![0u32; cells.len()];
        for (i, c) in cells.iter().enumerate() {
            let k = index(c);
            order[fill[k] as usize] = i as u32;
            fill[k] += 1;
        }
        CellGrid { origin: lo, dims, start: count, order }
    }

    /// The points of cell `c` (empty outside the box).
    fn cell(&self, c: (i32, i32, i32)) -> &[u32] {
        let (x, y, z) = (c.0 - self.origin[0], c.1 - self.origin[1], c.2 - self.origin[2]);
        if x < 0 || y < 0 || z < 0 {
            return &[];
        }
        let (x, y, z) = (x as usize, y as usize, z as usize);
        if x >= self.dims[0] || y >= self.dims[1] || z >= self.dims[2] {
            return &[];
        }
        let k = (z * self.dims[1] + y) * self.dims[0] + x;
        &self.order[self.start[k] as usize..self.start[k + 1] as usize]
    }
}

/// The outcome of [`FaceIcp::refine`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpFit {
    pub camera_from_head: Pose,
    /// RMS point-to-plane distance of the final pairs (metres).
    pub rms_m: f64,
    /// Pairs used in the last iteration.
    pub pairs: usize,
}

fn cell(p: &Vector3<f64>) -> (i32, i32, i32) {
    ((p[0] / CELL_M).floor() as i32, (p[1] / CELL_M).floor() as i32, (p[2] / CELL_M).floor() as i32)
}

impl FaceIcp {
    /// The model's `face` region of the mean shape (or, without one, the vertices in
    /// front of the ears between the chin and 3 cm above the brows), with normals.
    pub fn new(model: &MorphableModel, frontal_landmarks: &[[f64; 3]]) -> Option<Self> {
        let mean: Vec<[f32; 3]> = model.mean.to_vec();
        let (mut x_max, mut y_lo, mut y_hi, mut z_lo) = (0f64, f64::MAX, f64::MIN, f64::MAX);
        for p in frontal_landmarks {
            x_max = x_max.max(p[0].abs());
            y_lo = y_lo.min(p[1]);
            y_hi = y_hi.max(p[1]);
            z_lo = z_lo.min(p[2]);
        }
        let in_box = |p: &[f32; 3]| {
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            x.abs() <= x_max && y >= y_lo - 0.01 && y <= y_hi + 0.03 && z >= z_lo - 0.01
        };
        let chosen: Vec<u32> = match model.regions.vertices("face") {
            Some(v) if v.len() > 200 => v.into_iter().filter(|&i| mean.get(i as usize).is_some_and(in_box)).collect(),
            _ => (0..mean.len() as u32).filter(|&i| in_box(&mean[i as usize])).collect(),
        };
        if chosen.len() < 100 {
            return None;
        }
        Self::on_shape(model, &mean, &chosen)
    }

    /// The same face points on another shape of the model (`shape`: one position per
    /// model vertex, e.g. a fitted identity, [`super::identity`]), with its normals.
    /// The nearest-point table is derived from this one's instead of searched anew
    /// (the search costs ≈ 50 ms; this ≈ 5): each voxel takes the nearer of its stored
    /// point and the point this face finds at the voxel centre moved back by that
    /// point's displacement — exact for a displacement that is locally a translation,
    /// and the displacements of an identity are smooth and a few millimetres.
    pub fn with_shape(&self, model: &MorphableModel, shape: &[[f32; 3]]) -> Option<Self> {
        use rayon::prelude::*;
        if shape.len() != model.vertex_count() {
            return None;
        }
        let mesh = model.to_trimesh(shape);
        let mut points = Vec::with_capacity(self.points.len());
        let mut normals = Vec::with_capacity(self.points.len());
        for (k, &v) in self.vertices.iter().enumerate() {
            let p = shape.get(v as usize)?;
            let p = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            if !p.iter().all(|x| x.is_finite()) {
                return None;
            }
            let n = mesh.normals.get(v as usize).map(|n| Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64));
            let n = match n {
                Some(n) if n.norm() > 0.5 => n.normalize(),
                _ => self.normals[k],
            };
            points.push(p);
            normals.push(n);
        }
        let disp: Vec<Vector3<f64>> = points.iter().zip(&self.points).map(|(a, b)| a - b).collect();
        let t = &self.near;
        let plane = t.dims[0] * t.dims[1];
        let nearest: Vec<u32> = (0..t.dims[2])
            .into_par_iter()
            .flat_map_iter(|z| {
                let (points, disp) = (&points, &disp);
                (0..plane).map(move |k| {
                    let j0 = t.nearest[z * plane + k];
                    if j0 == u32::MAX {
                        return j0;
                    }
                    let (x, y) = (k % t.dims[0], k / t.dims[0]);
                    let c = t.origin + Vector3::new(x as f64, y as f64, z as f64) * VOXEL_M;
                    let j1 = self.nearest(&(c - disp[j0 as usize])).map_or(j0, |(j, _)| j as u32);
                    let d = |j: u32| (points[j as usize] - c).norm_squared();
                    if d(j1) < d(j0) {
                        j1
                    } else {
                        j0
                    }
                })
            })
            .collect();
        Some(FaceIcp {
            vertices: self.vertices.clone(),
            grid: CellGrid::new(&points),
            points,
            normals,
            near: NearTable { origin: t.origin, dims: t.dims, nearest },
        })
    }

    fn on_shape(model: &MorphableModel, shape: &[[f32; 3]], chosen: &[u32]) -> Option<Self> {
        if shape.len() != model.vertex_count() {
            return None;
        }
        let mesh = model.to_trimesh(shape);
        if mesh.normals.len() != shape.len() {
            return None;
        }
        let mut vertices = Vec::with_capacity(chosen.len());
        let mut points = Vec::with_capacity(chosen.len());
        let mut normals = Vec::with_capacity(chosen.len());
        for &i in chosen {
            let (Some(p), Some(n)) = (shape.get(i as usize), mesh.normals.get(i as usize)) else { continue };
            let p = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let n = Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
            if !p.iter().all(|v| v.is_finite()) || n.norm().is_nan() || n.norm() <= 0.5 {
                continue;
            }
            vertices.push(i);
            points.push(p);
            normals.push(n.normalize());
        }
        if points.len() < 100 {
            return None;
        }
        let grid = CellGrid::new(&points);
        let mut icp = FaceIcp {
            vertices,
            points,
            normals,
            grid,
            near: NearTable { origin: Vector3::zeros(), dims: [0; 3], nearest: Vec::new() },
        };
        icp.near = icp.near_table();
        Some(icp)
    }

    /// The model vertex of each point.
    pub fn vertices(&self) -> &[u32] {
        &self.vertices
    }

    /// The face points (head frame, metres).
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }

    /// The unit normal at each point.
    pub fn normals(&self) -> &[Vector3<f64>] {
        &self.normals
    }

    fn near_table(&self) -> NearTable {
        use rayon::prelude::*;
        let (mut lo, mut hi) = (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN));
        for p in &self.points {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let margin = Vector3::repeat(0.015);
        let origin = lo - margin;
        let ext = hi + margin - origin;
        let dims = [0, 1, 2].map(|k| (ext[k] / VOXEL_M).ceil() as usize + 1);
        let plane = dims[0] * dims[1];
        let nearest: Vec<u32> = (0..dims[2])
            .into_par_iter()
            .flat_map_iter(|z| {
                (0..plane).map(move |k| {
                    let (x, y) = (k % dims[0], k / dims[0]);
                    let c = origin + Vector3::new(x as f64, y as f64, z as f64) * VOXEL_M;
                    self.nearest_exact(&c).map_or(u32::MAX, |(i, _)| i as u32)
                })
            })
            .collect();
        NearTable { origin, dims, nearest }
    }

    /// The nearest face point of `p` (head frame) and its distance, from the voxel table
    /// of nearest points (`NearTable`: the nearest of the points stored at the 8 voxel
    /// centres around `p`); `None` outside the table (1.5 cm beyond the face's bounds).
    pub fn nearest(&self, p: &Vector3<f64>) -> Option<(usize, f64)> {
        let t = &self.near;
        let f = (p - t.origin) / VOXEL_M;
        let (fx, fy, fz) = (f[0].floor(), f[1].floor(), f[2].floor());
        if fx < 0.0 || fy < 0.0 || fz < 0.0 {
            return None;
        }
        let (x0, y0, z0) = (fx as usize, fy as usize, fz as usize);
        if x0 + 1 >= t.dims[0] || y0 + 1 >= t.dims[1] || z0 + 1 >= t.dims[2] {
            return None;
        }
        let mut best: Option<(usize, f64)> = None;
        for dz in 0..2 {
            for dy in 0..2 {
                for dx in 0..2 {
                    let i = t.nearest[((z0 + dz) * t.dims[1] + y0 + dy) * t.dims[0] + x0 + dx];
                    if i == u32::MAX {
                        continue;
                    }
                    let d = (self.points[i as usize] - p).norm_squared();
                    if best.is_none_or(|b| d < b.1) {
                        best = Some((i as usize, d));
                    }
                }
            }
        }
        best.map(|(i, d)| (i, d.sqrt()))
    }

    /// Nearest point among the 27 cells around `p`'s.
    fn nearest_exact(&self, p: &Vector3<f64>) -> Option<(usize, f64)> {
        let c = cell(p);
        let mut best: Option<(usize, f64)> = None;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    for &i in self.grid.cell((c.0 + dx, c.1 + dy, c.2 + dz)) {
                        let d = (self.points[i as usize] - p).norm_squared();
                        if best.is_none_or(|b| d < b.1) {
                            best = Some((i as usize, d));
                        }
                    }
                }
            }
        }
        best.map(|(i, d)| (i, d.sqrt()))
    }

    /// Refines `init` (`camera_from_head`) on the depth inside `rect` (`[x0, y0, x1,
    /// y1]`, pixels); `None` when too few samples pair up.
    pub fn refine(&self, depth: &DepthMap, camera: &Camera, rect: [usize; 4], init: &Pose) -> Option<IcpFit> {
        self.refine_with(depth, camera, rect, init, MAX_SAMPLES, &FULL_SCHEDULE)
    }

    /// A cheap [`refine`](Self::refine) for ranking several starts: at most
    /// [`QUICK_SAMPLES`] samples and the first [`QUICK_ITERATIONS`] thresholds of the
    /// schedule (4 → 1.5 cm). Its RMS and pairs compare with other quick fits only.
    pub fn refine_quick(&self, depth: &DepthMap, camera: &Camera, rect: [usize; 4], init: &Pose) -> Option<IcpFit> {
        self.refine_with(depth, camera, rect, init, QUICK_SAMPLES, &FULL_SCHEDULE[..QUICK_ITERATIONS])
    }

    fn refine_with(
        &self,
        depth: &DepthMap,
        camera: &Camera,
        rect: [usize; 4],
        init: &Pose,
        max_samples: usize,
        schedule: &[f64],
    ) -> Option<IcpFit> {
        let samples = depth_samples(depth, camera, rect, max_samples);
        self.refine_samples(&samples, init, schedule, 5)
    }

    /// [`refine`](Self::refine) on samples already taken ([`depth_samples`] at
    /// [`MAX_SAMPLES`]), with the full schedule.
    pub fn refine_on(&self, samples: &[Vector3<f64>], init: &Pose) -> Option<IcpFit> {
        self.refine_samples(samples, init, &FULL_SCHEDULE, 5)
    }

    /// [`refine_on`](Self::refine_on) from a pose already near (`init` a fit of the
    /// same samples on a face a few millimetres different): the shorter
    /// `NEAR_SCHEDULE` (1.5 cm → 1 cm), converged after 3 iterations or more.
    pub fn refine_near(&self, samples: &[Vector3<f64>], init: &Pose) -> Option<IcpFit> {
        self.refine_samples(samples, init, &NEAR_SCHEDULE, 2)
    }

    /// ICP of `samples` from `init` through `schedule`'s pair thresholds, stopping at
    /// convergence from iteration `min_iterations` on.
    fn refine_samples(
        &self,
        samples: &[Vector3<f64>],
        init: &Pose,
        schedule: &[f64],
        min_iterations: usize,
    ) -> Option<IcpFit> {
        if samples.len() < 30 {
            return None;
        }
        // head_from_camera as (R, t).
        let hc = init.inverse();
        let mut r = hc.rotation_matrix();
        let mut t = Vector3::from(hc.translation);
        let mut last = (f64::NAN, 0usize);
        for (it, &thr) in schedule.iter().enumerate() {
            let mut a = Matrix6::<f64>::zeros();
            let mut b = Vector6::<f64>::zeros();
            let (mut n, mut sse) = (0usize, 0.0);
            for s in samples {
                let p = r * s + t;
                let Some((i, d)) = self.nearest(&p) else { continue };
                if d > thr {
                    continue;
                }
                let nn = self.normals[i];
                let res = (p - self.points[i]).dot(&nn);
                let jr = p.cross(&nn);
                let j = Vector6::new(jr[0], jr[1], jr[2], nn[0], nn[1], nn[2]);
                a += j * j.transpose();
                b += j * res;
                n += 1;
                sse += res * res;
            }
            if n < 30 {
                return None;
            }
            last = ((sse / n as f64).sqrt(), n);
            for k in 0..6 {
                a[(k, k)] += 1e-9;
            }
            let delta = a.cholesky()?.solve(&(-b));
            let dr = Rotation3::new(Vector3::new(delta[0], delta[1], delta[2])).into_inner();
            r = dr * r;
            t = dr * t + Vector3::new(delta[3], delta[4], delta[5]);
            // Converged at the final threshold: a step under 0.005° and 5 µm changes
            // nothing the selection reads.
            if it >= min_iterations
                && thr == schedule[schedule.len() - 1]
                && Vector3::new(delta[0], delta[1], delta[2]).norm() < 0.005f64.to_radians()
                && Vector3::new(delta[3], delta[4], delta[5]).norm() < 5e-6
            {
                break;
            }
        }
        let head_from_camera = Pose::from_rt(&r, [t[0], t[1], t[2]]);
        let camera_from_head = head_from_camera.inverse();
        camera_from_head
            .rotation
            .iter()
            .chain(camera_from_head.translation.iter())
            .all(|v| v.is_finite())
            .then_some(IcpFit { camera_from_head, rms_m: last.0, pairs: last.1 })
    }
}

/// The depth samples of an ICP fit: a regular grid of at most `max_samples` pixels over
/// `rect` (`[x0, y0, x1, y1]`), those with depth in 0.1–1.5 m, in camera coordinates.
pub fn depth_samples(depth: &DepthMap, camera: &Camera, rect: [usize; 4], max_samples: usize) -> Vec<Vector3<f64>> {
    let (w, h) = depth.dims();
    let [x0, y0, x1, y1] = [rect[0].min(w), rect[1].min(h), rect[2].min(w), rect[3].min(h)];
    if x1 <= x0 + 4 || y1 <= y0 + 4 {
        return Vec::new();
    }
    let area = ((x1 - x0) * (y1 - y0)) as f64;
    let step = ((area / max_samples.max(1) as f64).sqrt().ceil() as usize).max(1);
    let mut samples: Vec<Vector3<f64>> = Vec::new();
    for y in (y0..y1).step_by(step) {
        for x in (x0..x1).step_by(step) {
            let z = depth.get(x, y, 0);
            if z.is_finite() && z > 0.1 && z < 1.5 {
                let p = camera.unproject(x as f64, y as f64, z as f64);
                samples.push(Vector3::new(p[0], p[1], p[2]));
            }
        }
    }
    samples
}

/// The face centre on the depth: the median depth of the middle half of `rect`, on the
/// ray through its centre, 1.5 cm behind the surface (where the landmarks' centroid
/// lies behind the skin).
pub fn depth_anchor(depth: &DepthMap, camera: &Camera, rect: [usize; 4]) -> Option<Vector3<f64>> {
    let (w, h) = depth.dims();
    let [x0, y0, x1, y1] = rect;
    let (qx, qy) = ((x1.saturating_sub(x0)) / 4, (y1.saturating_sub(y0)) / 4);
    let mut zs: Vec<f32> = Vec::new();
    for y in (y0 + qy..(y1 - qy).min(h)).step_by(2) {
        for x in (x0 + qx..(x1 - qx).min(w)).step_by(2) {
            let z = depth.get(x, y, 0);
            if z.is_finite() && z > 0.1 {
                zs.push(z);
            }
        }
    }
    if zs.len() < 10 {
        return None;
    }
    zs.sort_by(f32::total_cmp);
    let z = zs[zs.len() / 2] as f64 + 0.015;
    let p = camera.unproject(0.5 * (x0 + x1) as f64, 0.5 * (y0 + y1) as f64, z);
    Some(Vector3::new(p[0], p[1], p[2]))
}
