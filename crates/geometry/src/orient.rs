//! Units and orientation of an external mesh (issue 15, point 3).
//!
//! An external scan keeps who it is: its metric size is kept and only its unit and
//! its axes are changed, to the head frame of DESIGN §3 (glTF's: metres, +Y up, +Z
//! out of the face, +X = Y × Z).
//!
//! ## Orientation rule
//! The head frame is chosen among the file's own signed axes (the 24 rotations
//! that permute and flip x, y, z): scans come axis-aligned in some convention
//! (Y-up, Z-up, facing −X …), and a snapped axis keeps the geometry exact.
//! 1. **Lateral axis**: the file axis across which the vertex cloud is most
//!    mirror-symmetric (mean nearest-neighbour distance of the reflected cloud,
//!    through the middle of the bounds). It must be clearly the most symmetric one
//!    (error ≤ 0.6 × the next axis', which must be ≥ 0.5 % of the diagonal: a sphere
//!    or a disc is symmetric across several), otherwise the mesh is refused.
//! 2. **Forward** (+Z): of the four signed directions left, the one whose extreme
//!    point is the sharpest protrusion — the nose tip: the median distance, across
//!    the direction, of the vertices within 2 % of the extent behind the extreme
//!    point, over that depth. It must be ≤ 0.7 × the next candidate's.
//! 3. **Up** (+Y): the remaining axis; its sign puts the longer part of the mesh
//!    below the nose tip (the neck end). The longer side must be ≥ 1.15 × the
//!    shorter one.
//!
//! `--up` / `--forward` override: given both, nothing is detected; given one, the
//! rest is detected with it fixed. A mesh that fails a test is refused with
//! [`OrientError`] (synth's `SynthError::Orientation`), whose message says how to pass the flags.
//!
//! ## Unit rule
//! After orientation, the head width at the height of the nose tip (the old
//! measure: 90th percentile of |x − x_tip| within 5 % of the height, doubled) is
//! measured in file units; the unit is the one of m, dm, cm, mm that puts it in
//! [`HEAD_WIDTH_RANGE_M`] (0.10–0.30 m; the range spans less than a factor 10, so at
//! most one fits). When none fits (e.g. Lee Perry Smith, 3.25 units wide at the
//! nose: 3.2 cm or 32 cm, both implausible, so the nearest power of ten is not
//! taken either), the units are arbitrary: the mesh is rescaled to a 0.15 m head
//! width as before, and `subject.json` says so. `--unit` overrides.

use std::str::FromStr;

/// A mesh whose up and forward axes cannot be told (a sphere, a disc, no nose …); the
/// message says how to pass `--up`/`--forward`.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct OrientError(pub String);

type Result<T> = std::result::Result<T, OrientError>;

/// Plausible head width at the nose (metres) for the unit rule.
pub const HEAD_WIDTH_RANGE_M: [f64; 2] = [0.10, 0.30];
/// Head width used when the units are arbitrary (metres).
pub const FALLBACK_HEAD_WIDTH_M: f64 = 0.15;

/// A mesh unit: metres per file unit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    M,
    Dm,
    Cm,
    Mm,
}

impl Unit {
    pub const ALL: [Unit; 4] = [Unit::M, Unit::Dm, Unit::Cm, Unit::Mm];
    /// Metres per unit.
    pub fn metres(self) -> f64 {
        match self {
            Unit::M => 1.0,
            Unit::Dm => 0.1,
            Unit::Cm => 0.01,
            Unit::Mm => 0.001,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Unit::M => "m",
            Unit::Dm => "dm",
            Unit::Cm => "cm",
            Unit::Mm => "mm",
        }
    }
}

/// A flag value that is not a unit or an axis.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct ParseFlagError(String);

impl FromStr for Unit {
    type Err = ParseFlagError;
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        Unit::ALL
            .into_iter()
            .find(|u| u.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| ParseFlagError(format!("unit must be one of m, dm, cm, mm; got {s:?}")))
    }
}

/// A signed file axis (`+x`, `-z`, …).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Axis {
    /// 0 = x, 1 = y, 2 = z.
    pub index: usize,
    pub negative: bool,
}

impl Axis {
    pub fn new(index: usize, negative: bool) -> Axis {
        Axis { index, negative }
    }
    fn sign(self) -> f64 {
        if self.negative {
            -1.0
        } else {
            1.0
        }
    }
    fn vector(self) -> [f64; 3] {
        let mut v = [0.0; 3];
        v[self.index] = self.sign();
        v
    }
    fn of(self, p: [f32; 3]) -> f64 {
        self.sign() * p[self.index] as f64
    }
}

impl std::fmt::Display for Axis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}{}", if self.negative { '-' } else { '+' }, ['x', 'y', 'z'][self.index])
    }
}

impl FromStr for Axis {
    type Err = ParseFlagError;
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        let t = s.trim().to_ascii_lowercase();
        let (neg, rest) = match t.as_bytes().first() {
            Some(b'-') => (true, &t[1..]),
            Some(b'+') => (false, &t[1..]),
            _ => (false, t.as_str()),
        };
        let index = match rest {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return Err(ParseFlagError(format!("axis must be one of +x, -x, +y, -y, +z, -z; got {s:?}"))),
        };
        Ok(Axis::new(index, neg))
    }
}

/// How an external mesh is brought to the head frame; `None` = detect.
#[derive(Clone, Copy, Debug, Default)]
pub struct MeshFrameOptions {
    pub unit: Option<Unit>,
    pub up: Option<Axis>,
    pub forward: Option<Axis>,
}

const HOW: &str = "pass the mesh's axes, e.g. `--up +y --forward +z` (glTF / ICT), `--up +z --forward -y` (Z-up scan), and `--unit m|dm|cm|mm` if needed";

fn refuse(why: String) -> OrientError {
    OrientError(format!("{why}; {HOW}"))
}

fn bounds(p: &[[f32; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for q in p {
        for a in 0..3 {
            lo[a] = lo[a].min(q[a] as f64);
            hi[a] = hi[a].max(q[a] as f64);
        }
    }
    (lo, hi)
}

/// Up to `n` vertices, evenly spaced through the list (deterministic).
fn subsample(p: &[[f32; 3]], n: usize) -> Vec<[f32; 3]> {
    let step = p.len().div_ceil(n.max(1)).max(1);
    p.iter().step_by(step).copied().collect()
}

/// Mean nearest-neighbour distance of the cloud mirrored across the plane
/// `x[axis] = mid`, relative to the cloud's diagonal.
fn mirror_error(queries: &[[f32; 3]], cloud: &[[f32; 3]], axis: usize, mid: f64, diag: f64) -> f64 {
    let mut sum = 0.0;
    for q in queries {
        let mut r = [q[0] as f64, q[1] as f64, q[2] as f64];
        r[axis] = 2.0 * mid - r[axis];
        let d2 = cloud
            .iter()
            .map(|c| (0..3).map(|a| (c[a] as f64 - r[a]).powi(2)).sum::<f64>())
            .fold(f64::INFINITY, f64::min);
        sum += d2.sqrt();
    }
    sum / queries.len().max(1) as f64 / diag.max(1e-300)
}

/// Sharpness of the extreme point along `d` (smaller = sharper): the median distance
/// across `d` of the vertices within 2 % of the extent behind it, over that depth.
/// A dome of radius R scores √(2R/h); a nose tip about 1.5 (ICT heads 1.5–1.8, Lee
/// Perry Smith 1.35, against ≥ 3.7 for the top of the head).
fn protrusion(p: &[[f32; 3]], d: Axis, extent: f64) -> f64 {
    let Some(tip) = p.iter().copied().max_by(|a, b| d.of(*a).total_cmp(&d.of(*b))) else {
        return f64::INFINITY;
    };
    let h = 0.02 * extent;
    let top = d.of(tip);
    let mut dist: Vec<f64> = p
        .iter()
        .filter(|q| d.of(**q) > top - h)
        .map(|q| (0..3).filter(|&a| a != d.index).map(|a| (q[a] as f64 - tip[a] as f64).powi(2)).sum::<f64>().sqrt())
        .collect();
    dist.sort_by(f64::total_cmp);
    dist.get(dist.len() / 2).copied().unwrap_or(f64::INFINITY) / h.max(1e-300)
}

/// The up sign along `axis`: the longer side below the nose tip (`tip` in file
/// coordinates). Returns the axis and the long/short ratio.
fn up_sign(p: &[[f32; 3]], axis: usize, tip: [f32; 3]) -> (Axis, f64) {
    let (lo, hi) = bounds(p);
    let (below_neg, above_pos) = (tip[axis] as f64 - lo[axis], hi[axis] - tip[axis] as f64);
    // Up = +axis when the negative side (below) is the longer one.
    let up = Axis::new(axis, below_neg < above_pos);
    let (a, b) = (below_neg.max(above_pos), below_neg.min(above_pos));
    (up, a / b.max(1e-300))
}

/// Detects (or takes) up and forward; returns them with notes.
pub fn orientation(p: &[[f32; 3]], opts: &MeshFrameOptions) -> Result<(Axis, Axis, Vec<String>)> {
    let mut notes = vec![];
    if p.len() < 4 {
        return Err(refuse(format!("the mesh has {} vertices", p.len())));
    }
    let (lo, hi) = bounds(p);
    let ext: Vec<f64> = (0..3).map(|a| hi[a] - lo[a]).collect();
    let diag = ext.iter().map(|e| e * e).sum::<f64>().sqrt();
    if let (Some(u), Some(f)) = (opts.up, opts.forward) {
        if u.index == f.index {
            return Err(refuse(format!("--up {u} and --forward {f} are not perpendicular")));
        }
        notes.push(format!("orientation: up {u}, forward {f} (given by --up/--forward)"));
        return Ok((u, f, notes));
    }
    let fixed = opts.up.map(|a| a.index).or(opts.forward.map(|a| a.index));
    let queries = subsample(p, 600);
    let cloud = subsample(p, 4000);
    let mut sym: Vec<(usize, f64)> = (0..3)
        .filter(|&a| Some(a) != fixed)
        .map(|a| (a, mirror_error(&queries, &cloud, a, 0.5 * (lo[a] + hi[a]), diag)))
        .collect();
    sym.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (lateral, e0) = sym[0];
    let e1 = sym[1].1;
    // Both comparisons false on NaN: refused.
    let clear = e0 <= 0.6 * e1 && e1 >= 0.005;
    if !clear {
        return Err(refuse(format!(
            "cannot find the mesh's plane of symmetry (mirror errors {:.4} and {:.4} of the diagonal along {} and {})",
            e0,
            e1,
            ['x', 'y', 'z'][lateral],
            ['x', 'y', 'z'][sym[1].0]
        )));
    }
    let lat_note = format!(
        "symmetric across {} (mirror error {:.4} of the diagonal, next {:.4})",
        ['x', 'y', 'z'][lateral],
        e0,
        e1
    );
    let forward = match opts.forward {
        Some(f) => f,
        None => {
            let mut cands: Vec<(Axis, f64)> = (0..3)
                .filter(|&a| a != lateral && Some(a) != opts.up.map(|u| u.index))
                .flat_map(|a| [Axis::new(a, false), Axis::new(a, true)])
                .map(|d| (d, protrusion(p, d, ext[d.index])))
                .collect();
            cands.sort_by(|a, b| a.1.total_cmp(&b.1));
            let clear = cands[0].1 <= 0.7 * cands[1].1;
            if !clear {
                return Err(refuse(format!(
                    "cannot tell the face's front: no clear nose (protrusion {:.3} along {} vs {:.3} along {})",
                    cands[0].1, cands[0].0, cands[1].1, cands[1].0
                )));
            }
            notes.push(format!(
                "forward {}: the sharpest protrusion, the nose (score {:.3}, next {:.3} along {})",
                cands[0].0, cands[0].1, cands[1].1, cands[1].0
            ));
            cands[0].0
        }
    };
    let up = match opts.up {
        Some(u) => u,
        None => {
            let axis = (0..3).find(|&a| a != lateral && a != forward.index).unwrap_or(1);
            let tip = p.iter().copied().max_by(|a, b| forward.of(*a).total_cmp(&forward.of(*b))).unwrap_or([0.0; 3]);
            let (u, ratio) = up_sign(p, axis, tip);
            if ratio < 1.15 {
                return Err(refuse(format!(
                    "cannot tell up from down along {}: the mesh reaches as far above the nose as below it (ratio {ratio:.2})",
                    ['x', 'y', 'z'][axis]
                )));
            }
            notes.push(format!("up {u}: the longer side below the nose is the neck end (ratio {ratio:.2})"));
            u
        }
    };
    if up.index == forward.index {
        return Err(refuse(format!("up {up} and forward {forward} are not perpendicular")));
    }
    notes.insert(
        0,
        format!(
            "orientation: up {up}, forward {forward} ({}{lat_note})",
            if opts.up.is_some() || opts.forward.is_some() { "one given by flag; " } else { "detected; " }
        ),
    );
    Ok((up, forward, notes))
}

/// Rotates the positions so that `up` → +Y and `forward` → +Z (exact: a signed
/// permutation). Returns whether anything changed.
pub fn apply_orientation(p: &mut [[f32; 3]], up: Axis, forward: Axis) -> bool {
    let (u, f) = (up.vector(), forward.vector());
    let x = [u[1] * f[2] - u[2] * f[1], u[2] * f[0] - u[0] * f[2], u[0] * f[1] - u[1] * f[0]];
    let rows = [x, u, f];
    let identity = rows.iter().enumerate().all(|(i, r)| (0..3).all(|j| r[j] == if i == j { 1.0 } else { 0.0 }));
    if identity {
        return false;
    }
    for q in p.iter_mut() {
        let o = *q;
        *q = rows.map(|r| (r[0] * o[0] as f64 + r[1] * o[1] as f64 + r[2] * o[2] as f64) as f32);
    }
    true
}

/// The head width at the nose, in mesh units, of an oriented mesh, and the nose tip.
pub fn head_width_at_nose(p: &[[f32; 3]]) -> Option<(f64, [f32; 3])> {
    let (lo, hi) = bounds(p);
    let (xc, ymid) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]));
    let (wx, hy) = (hi[0] - lo[0], hi[1] - lo[1]);
    let tip = p
        .iter()
        .filter(|q| (q[0] as f64 - xc).abs() < 0.25 * wx && q[1] as f64 >= ymid)
        .max_by(|a, b| a[2].total_cmp(&b[2]))
        .copied()?;
    let mut half: Vec<f32> =
        p.iter().filter(|q| ((q[1] - tip[1]) as f64).abs() < 0.05 * hy).map(|q| (q[0] - tip[0]).abs()).collect();
    half.sort_by(f32::total_cmp);
    let width = 2.0 * half.get(half.len() * 9 / 10).copied().unwrap_or((wx / 2.0) as f32) as f64;
    Some((width, tip))
}

/// The scale (metres per unit) from the unit rule, with a note.
pub fn choose_scale(width_units: f64, unit: Option<Unit>) -> (f64, String) {
    if let Some(u) = unit {
        return (
            u.metres(),
            format!(
                "unit: {} (given by --unit): head {:.4} m wide at the nose, size kept",
                u.name(),
                width_units * u.metres()
            ),
        );
    }
    let [a, b] = HEAD_WIDTH_RANGE_M;
    if let Some(u) = Unit::ALL.into_iter().find(|u| (a..=b).contains(&(width_units * u.metres()))) {
        return (
            u.metres(),
            format!(
                "unit: {} (detected: the head is {width_units:.4} units wide at the nose, {:.4} m in {}, the one of m/dm/cm/mm within {a}–{b} m): size kept",
                u.name(),
                width_units * u.metres(),
                u.name()
            ),
        );
    }
    let s = FALLBACK_HEAD_WIDTH_M / width_units.max(1e-12);
    (
        s,
        format!(
            "unit: arbitrary (the head is {width_units:.4} units wide at the nose: no power of ten of m/dm/cm/mm puts it within {a}–{b} m): scaled by {s:.6} to a {FALLBACK_HEAD_WIDTH_M} m head width; pass --unit to keep the size"
        ),
    )
}
