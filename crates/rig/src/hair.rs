//! Hair: six procedural hairstyles grown as alpha-textured cards on the fitted scalp,
//! and the choice of style and colour from the front photo. The styles are
//! procedural (seeded noise and a little physics), not artist-made.
//!
//! * **Scalp**: head vertices above a hairline that runs 5.5 cm above the brows at the
//!   front, drops to the top of the ears at the sides and to 3 cm above the chin's
//!   height at the nape, with their normals pointing away from the head's centre (so
//!   the ears are left out).
//! * **Cards**: roots sampled on the scalp (area-weighted, seeded); each card is a
//!   ribbon of [`CARD_SEGMENTS`] segments that starts [`StyleParams::offset_m`] off the
//!   scalp, is combed away from the crown and towards the back, bends under gravity
//!   once it is behind the front of the ears (never over the face), and is kept
//!   above the head's surface (nearest vertex and its normal, in a 1 cm grid). Its
//!   texture is a strand pattern with alpha (alpha-masked, double-sided).
//! * **Styles**: `buzz` (a few mm, dense, lying flat), `short` (≈ 5 cm, follows the
//!   head), `medium` (≈ 12 cm, to the ears), `bob` (cut level at the jaw), `long`
//!   (≈ 30 cm, past the shoulders) and `tied` (combed flat to the back of the head into
//!   a ponytail).
//! * **From the photo** ([`hair_from_photo`]): the scalp vertices the front camera sees
//!   (and, with depth, whose pixel lies within 4 cm of them, not on the background) are
//!   classified as hair where their pixel's colour is far from the skin's (median of
//!   the cheeks); too few hair pixels means no hair. Hair beside the face is
//!   followed downwards in the photo (colour far from the skin and from the background
//!   above the head, depth within 12 cm of the face) to measure how far it falls; that
//!   length picks the style. The hair colour is the median of the hair pixels.

use hifihead_core::colour::{chroma_distance, luma, median_rgb, SkinColour};
use hifihead_core::{Camera, Image, Pose, SplitMix64, TriMesh};
use hifihead_morph::MorphableModel;

use crate::{add3, norm3, sub3};

/// Points along a card.
pub const CARD_SEGMENTS: usize = 8;

/// The procedural hairstyles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum HairStyle {
    Buzz,
    Short,
    Medium,
    Bob,
    Long,
    Tied,
}

impl HairStyle {
    pub const ALL: [HairStyle; 6] =
        [HairStyle::Buzz, HairStyle::Short, HairStyle::Medium, HairStyle::Bob, HairStyle::Long, HairStyle::Tied];

    pub fn name(self) -> &'static str {
        match self {
            HairStyle::Buzz => "buzz",
            HairStyle::Short => "short",
            HairStyle::Medium => "medium",
            HairStyle::Bob => "bob",
            HairStyle::Long => "long",
            HairStyle::Tied => "tied",
        }
    }

    pub fn parse(s: &str) -> Option<HairStyle> {
        HairStyle::ALL.into_iter().find(|h| h.name() == s)
    }

    /// The shape of the style.
    pub fn params(self) -> StyleParams {
        let p = |cards, length_m, offset_m, width_m, gravity, hug| StyleParams {
            cards,
            length_m,
            offset_m,
            width_m,
            gravity,
            hug,
            cut_below_chin_m: None,
            ponytail: false,
        };
        match self {
            HairStyle::Buzz => p(4000, 0.006, 0.0008, 0.004, 0.0, 1.0),
            HairStyle::Short => p(2600, 0.05, 0.003, 0.008, 0.25, 0.9),
            HairStyle::Medium => p(2200, 0.12, 0.004, 0.010, 0.6, 0.6),
            HairStyle::Bob => StyleParams { cut_below_chin_m: Some(-0.01), ..p(2400, 0.2, 0.005, 0.011, 0.75, 0.5) },
            HairStyle::Long => p(2400, 0.32, 0.005, 0.011, 0.85, 0.45),
            HairStyle::Tied => StyleParams { ponytail: true, ..p(2600, 0.14, 0.0015, 0.008, 0.0, 1.0) },
        }
    }
}

/// What makes a style.
#[derive(Clone, Copy, Debug)]
pub struct StyleParams {
    pub cards: usize,
    /// Card length (metres).
    pub length_m: f32,
    /// Root height above the scalp.
    pub offset_m: f32,
    pub width_m: f32,
    /// How strongly the hair falls once off the head (0 none, 1 straight down).
    pub gravity: f32,
    /// How long (fraction of the length) the hair follows the head before falling.
    pub hug: f32,
    /// Cut the ends at this height relative to the chin (bob).
    pub cut_below_chin_m: Option<f32>,
    /// Comb everything to the back of the head and add a ponytail there.
    pub ponytail: bool,
}

/// The head's bounding ellipsoid (axis-aligned in the head frame): centre and size.
#[derive(Clone, Copy, Debug)]
struct Ellipsoid {
    centre: [f32; 3],
    radii: [f32; 3],
}

/// The head's surface for collisions: its vertices and normals in a 1 cm grid.
#[derive(Clone, Debug)]
struct Surface {
    cell: f32,
    grid: std::collections::HashMap<(i32, i32, i32), Vec<u32>>,
    points: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
}

impl Surface {
    fn new(points: &[[f32; 3]], normals: &[[f32; 3]]) -> Self {
        let cell = 0.01;
        let mut grid: std::collections::HashMap<(i32, i32, i32), Vec<u32>> = Default::default();
        for (i, p) in points.iter().enumerate() {
            grid.entry(Self::key(cell, *p)).or_default().push(i as u32);
        }
        Surface { cell, grid, points: points.to_vec(), normals: normals.to_vec() }
    }

    fn key(cell: f32, p: [f32; 3]) -> (i32, i32, i32) {
        ((p[0] / cell).floor() as i32, (p[1] / cell).floor() as i32, (p[2] / cell).floor() as i32)
    }

    /// The nearest head vertex within 1.5 cells.
    fn nearest(&self, p: [f32; 3]) -> Option<usize> {
        let k = Self::key(self.cell, p);
        let mut best: Option<(usize, f32)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(v) = self.grid.get(&(k.0 + dx, k.1 + dy, k.2 + dz)) else { continue };
                    for &i in v {
                        let d = norm3(sub3(p, self.points[i as usize]));
                        if best.is_none_or(|b| d < b.1) {
                            best = Some((i as usize, d));
                        }
                    }
                }
            }
        }
        best.map(|b| b.0)
    }

    /// `p` moved out along the nearest vertex's normal until it is `offset` above it.
    fn push_out(&self, p: [f32; 3], offset: f32) -> [f32; 3] {
        let Some(i) = self.nearest(p) else { return p };
        let (q, n) = (self.points[i], self.normals[i]);
        let h = dot(sub3(p, q), n);
        if h >= offset {
            return p;
        }
        let k = offset - h;
        add3(p, [n[0] * k, n[1] * k, n[2] * k])
    }

    /// Height of `p` above the nearest vertex's tangent plane (None far from the head).
    #[cfg(test)]
    fn height(&self, p: [f32; 3]) -> Option<f32> {
        self.nearest(p).map(|i| dot(sub3(p, self.points[i]), self.normals[i]))
    }
}

/// Facts of the head that the hair needs, in the head frame.
#[derive(Clone, Debug)]
pub struct ScalpInfo {
    /// Scalp flag per head vertex.
    pub scalp: Vec<bool>,
    pub brow_y: f32,
    pub chin_y: f32,
    pub eye_y: f32,
    pub top_y: f32,
    pub back_z: f32,
    /// Depth of the jaw's ends (landmarks 0 and 16): hair falls only 2 cm behind it.
    pub ear_z: f32,
    ell: Ellipsoid,
    surface: Surface,
}

/// The scalp of `head` (model topology): see the module doc.
pub fn scalp(model: &MorphableModel, head: &[[f32; 3]]) -> ScalpInfo {
    let lm = model.landmarks_3d(head, None);
    let get = |i: usize| lm.get(i).copied().unwrap_or([0.0; 3]);
    let brow_y = (17..27).map(|i| get(i)[1]).sum::<f32>() / 10.0;
    let eye_y = (36..48).map(|i| get(i)[1]).sum::<f32>() / 12.0;
    let chin_y = get(8)[1];
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for p in head.iter().filter(|p| p[1] > chin_y) {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (eye_y + hi[1]), 0.5 * (lo[2] + hi[2])];
    let radii = [0.5 * (hi[0] - lo[0]), hi[1] - 0.5 * (eye_y + hi[1]), 0.5 * (hi[2] - lo[2])];
    let ell = Ellipsoid { centre, radii: radii.map(|r| r.max(0.01)) };
    let normals = hifihead_core::mesh::vertex_normals(head, &model.topology.triangles);
    let front_line = brow_y + 0.055;
    let side_line = eye_y + 0.025;
    let back_line = chin_y + 0.03;
    let scalp = head
        .iter()
        .zip(&normals)
        .map(|(p, n)| {
            let d = sub3(*p, centre);
            // Azimuth from the front (0) to the back (π).
            let az = d[0].atan2(d[2]).abs();
            let t = (az / std::f32::consts::FRAC_PI_2).min(2.0);
            let line = if t <= 1.0 {
                front_line + (side_line - front_line) * (0.5 - 0.5 * (std::f32::consts::PI * t).cos())
            } else {
                side_line + (back_line - side_line) * (0.5 - 0.5 * (std::f32::consts::PI * (t - 1.0)).cos())
            };
            let radial = {
                let l = norm3(d).max(1e-6);
                (d[0] * n[0] + d[1] * n[1] + d[2] * n[2]) / l
            };
            p[1] > line && radial > 0.75
        })
        .collect();
    let ear_z = 0.5 * (get(0)[2] + get(16)[2]);
    let surface = Surface::new(head, &normals);
    ScalpInfo { scalp, brow_y, chin_y, eye_y, top_y: hi[1], back_z: lo[2], ear_z, ell, surface }
}

/// A uniform number in [0, 1).
fn unit(rng: &mut SplitMix64) -> f32 {
    (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32
}

fn normalize(v: [f32; 3]) -> [f32; 3] {
    let l = norm3(v).max(1e-12);
    [v[0] / l, v[1] / l, v[2] / l]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// One card's centre line from `root` with surface normal `n`.
fn grow(root: [f32; 3], n: [f32; 3], info: &ScalpInfo, sp: &StyleParams, length: f32) -> Vec<[f32; 3]> {
    let crown = [info.ell.centre[0], info.top_y, info.ell.centre[2] - 0.25 * info.ell.radii[2]];
    let tie = [info.ell.centre[0], info.eye_y + 0.02, info.back_z];
    let mut pts = vec![add3(root, [n[0] * sp.offset_m, n[1] * sp.offset_m, n[2] * sp.offset_m])];
    let step = length / CARD_SEGMENTS as f32;
    let mut p = pts[0];
    for k in 1..=CARD_SEGMENTS {
        let s = k as f32 / CARD_SEGMENTS as f32;
        // The combing direction in the tangent plane of the head at p.
        let radial = normalize(sub3(p, info.ell.centre));
        let comb = if sp.ponytail {
            normalize(sub3(tie, p))
        } else {
            // Combed back: in front of the ears towards a point high on the back of the
            // head (so the hairline is swept up and back, not into a fringe), behind
            // them away from the crown and down.
            if p[2] > info.ear_z - 0.02 {
                normalize(sub3([p[0], info.top_y - 0.02, info.back_z], p))
            } else {
                let away = normalize(sub3(p, crown));
                normalize(add3([away[0] * 0.6, away[1] * 0.6, away[2] * 0.3], [0.0, -0.2, -1.0]))
            }
        };
        let tangent = normalize(sub3(comb, {
            let c = dot(comb, radial);
            [radial[0] * c, radial[1] * c, radial[2] * c]
        }));
        // Hair falls only once it is behind the front of the ears: in front of them it
        // keeps following the head backwards, so no strand hangs over the face.
        let behind = p[2] < info.ear_z - 0.02;
        let fall =
            if s <= sp.hug || !behind { 0.0 } else { sp.gravity * ((s - sp.hug) / (1.0 - sp.hug).max(1e-3)).min(1.0) };
        let dir = normalize([tangent[0] * (1.0 - fall), tangent[1] * (1.0 - fall) - fall, tangent[2] * (1.0 - fall)]);
        p = add3(p, [dir[0] * step, dir[1] * step, dir[2] * step]);
        p = info.surface.push_out(p, sp.offset_m);
        if let Some(cut) = sp.cut_below_chin_m {
            if p[1] < info.chin_y + cut {
                break;
            }
        }
        pts.push(p);
    }
    pts
}

/// Appends a ribbon along `line` (width `w`, flat against `up`) to `mesh`.
fn ribbon(mesh: &mut TriMesh, line: &[[f32; 3]], w: f32, info: &ScalpInfo) {
    if line.len() < 2 {
        return;
    }
    let base = mesh.positions.len() as u32;
    let last = (line.len() - 1) as f32;
    for (k, &p) in line.iter().enumerate() {
        let t = normalize(if k + 1 < line.len() { sub3(line[k + 1], p) } else { sub3(p, line[k - 1]) });
        let out = normalize(sub3(p, info.ell.centre));
        let side = normalize(cross(t, out));
        // Cards taper towards the tip.
        let half = 0.5 * w * (1.0 - 0.5 * k as f32 / last);
        mesh.positions.push(add3(p, [side[0] * half, side[1] * half, side[2] * half]));
        mesh.positions.push(sub3(p, [side[0] * half, side[1] * half, side[2] * half]));
        let v = k as f32 / last;
        mesh.uvs.push([0.0, v]);
        mesh.uvs.push([1.0, v]);
    }
    for k in 0..line.len() as u32 - 1 {
        let (a, b, c, d) = (base + 2 * k, base + 2 * k + 1, base + 2 * k + 2, base + 2 * k + 3);
        mesh.triangles.push([a, c, b]);
        mesh.triangles.push([b, c, d]);
    }
}

/// The hair mesh of `style` on `head` (cards with UVs; normals computed).
pub fn hair_mesh(model: &MorphableModel, head: &[[f32; 3]], style: HairStyle, seed: u64) -> TriMesh {
    let info = scalp(model, head);
    let sp = style.params();
    let tris: Vec<&[u32; 3]> =
        model.topology.triangles.iter().filter(|t| t.iter().all(|&v| info.scalp[v as usize])).collect();
    let area = |t: &[u32; 3]| {
        let (a, b, c) = (head[t[0] as usize], head[t[1] as usize], head[t[2] as usize]);
        0.5 * norm3(cross(sub3(b, a), sub3(c, a)))
    };
    let mut cdf = Vec::with_capacity(tris.len());
    let mut total = 0.0f32;
    for t in &tris {
        total += area(t);
        cdf.push(total);
    }
    let normals = hifihead_core::mesh::vertex_normals(head, &model.topology.triangles);
    let mut rng = SplitMix64::new(seed ^ 0x4841_4952);
    let mut mesh = TriMesh::default();
    if total <= 0.0 {
        return mesh;
    }
    for _ in 0..sp.cards {
        let r = unit(&mut rng) * total;
        let k = cdf.partition_point(|&c| c < r).min(tris.len() - 1);
        let t = tris[k];
        let (mut u, mut v) = (unit(&mut rng), unit(&mut rng));
        if u + v > 1.0 {
            u = 1.0 - u;
            v = 1.0 - v;
        }
        let w = [1.0 - u - v, u, v];
        let mut root = [0.0f32; 3];
        let mut n = [0.0f32; 3];
        for i in 0..3 {
            for a in 0..3 {
                root[a] += w[i] * head[t[i] as usize][a];
                n[a] += w[i] * normals[t[i] as usize][a];
            }
        }
        let length = sp.length_m * (0.8 + 0.4 * unit(&mut rng));
        let line = grow(root, normalize(n), &info, &sp, length);
        ribbon(&mut mesh, &line, sp.width_m, &info);
    }
    if sp.ponytail {
        let tie = [info.ell.centre[0], info.eye_y + 0.02, info.back_z - 0.01];
        for _ in 0..sp.cards / 12 {
            let jitter = [(unit(&mut rng) - 0.5) * 0.02, (unit(&mut rng) - 0.5) * 0.02, 0.0];
            let start = add3(tie, jitter);
            let length = 0.22 * (0.8 + 0.4 * unit(&mut rng));
            let line: Vec<[f32; 3]> = (0..=CARD_SEGMENTS)
                .map(|k| {
                    let s = k as f32 / CARD_SEGMENTS as f32;
                    // Out and back, then down.
                    let out = 0.04 * (s * 3.0).min(1.0);
                    let spread = 1.0 + 1.5 * s;
                    [start[0] + jitter[0] * spread, start[1] - length * s * s.sqrt(), start[2] - out]
                })
                .collect();
            ribbon(&mut mesh, &line, 0.012, &info);
        }
    }
    mesh.uv_triangles = mesh.triangles.clone();
    mesh.compute_normals();
    mesh
}

/// The strand texture (RGBA, linear, `w × h`): hair colour with darker roots and
/// lighter tips, alpha in thin strands that thin out towards the tip.
pub fn hair_texture(colour: [f32; 3], w: usize, h: usize, seed: u64) -> Image<f32> {
    let mut img = Image::new(w, h, 4, 0.0f32);
    let mut rng = SplitMix64::new(seed ^ 0x5354_5244);
    let strands = (w / 3).max(4);
    for _ in 0..strands {
        let x0 = unit(&mut rng) * w as f32;
        let end = 0.6 + 0.4 * unit(&mut rng);
        let shade = 0.75 + 0.5 * unit(&mut rng);
        let wave = (unit(&mut rng) - 0.5) * 3.0;
        for y in 0..h {
            let v = y as f32 / h as f32;
            if v > end {
                break;
            }
            let x = x0 + wave * (v * 9.0).sin();
            let xi = x.round() as i64;
            for dx in -1i64..=1 {
                let xx = xi + dx;
                if xx < 0 || xx >= w as i64 {
                    continue;
                }
                let a = if dx == 0 { 1.0 } else { 0.35 } * (1.0 - (v / end).powi(4));
                let tone = shade * (0.7 + 0.5 * v);
                let px = img.pixel_mut(xx as usize, y);
                px[0] = (colour[0] * tone).min(1.0);
                px[1] = (colour[1] * tone).min(1.0);
                px[2] = (colour[2] * tone).min(1.0);
                px[3] = px[3].max(a);
            }
        }
    }
    img
}

/// A dark brown, used when no photo tells the colour.
pub const DEFAULT_HAIR: [f32; 3] = [0.045, 0.028, 0.018];

/// What the photo says about the hair.
#[derive(Clone, Debug, serde::Serialize)]
pub struct HairEstimate {
    /// `None`: no hair seen (bald, or the scalp is not visible).
    pub style: Option<HairStyle>,
    pub colour: [f32; 3],
    /// Fraction of the visible scalp points classified as hair.
    pub scalp_coverage: f32,
    /// How far hair beside the face falls below the eyes (metres), when measured.
    pub fall_below_eyes_m: Option<f32>,
    pub scalp_points: usize,
}

/// Whether `c` looks like the hair colour `hair` (hue close, brightness within 2×).
fn like_hair(c: [f32; 3], hair: [f32; 3]) -> bool {
    let r = luma(c).max(1e-4) / luma(hair).max(1e-4);
    chroma_distance(c, hair) < 0.05 && (0.5..2.0).contains(&r)
}

/// Estimates style and colour from the front `photo` (linear RGB) with its `depth`
/// (metres, NaN invalid; optional), `camera` and pose; `head` is the fitted head.
pub fn hair_from_photo(
    model: &MorphableModel,
    head: &[[f32; 3]],
    photo: &Image<f32>,
    depth: Option<&Image<f32>>,
    camera: &Camera,
    camera_from_head: &Pose,
) -> HairEstimate {
    let info = scalp(model, head);
    let (w, h) = photo.dims();
    let px = |u: [f64; 2]| -> Option<[f32; 3]> {
        let (x, y) = (u[0].round() as i64, u[1].round() as i64);
        if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 || photo.channels() < 3 {
            return None;
        }
        let p = photo.pixel(x as usize, y as usize);
        Some([p[0], p[1], p[2]])
    };
    let project =
        |p: [f32; 3]| camera.project(camera_from_head.transform_point([p[0] as f64, p[1] as f64, p[2] as f64]));
    // Skin: the cheeks (between landmarks 1–3 / 13–15 and the nose).
    let lm = model.landmarks_3d(head, None);
    let mut skin: Vec<[f32; 3]> = Vec::new();
    for (a, b) in [(2usize, 31usize), (14, 35), (3, 48), (13, 54)] {
        if let (Some(pa), Some(pb)) = (lm.get(a), lm.get(b)) {
            for k in 1..8 {
                let t = k as f32 / 8.0;
                let q = [pa[0] + (pb[0] - pa[0]) * t, pa[1] + (pb[1] - pa[1]) * t, pa[2] + (pb[2] - pa[2]) * t];
                if let Some(c) = project(q).and_then(px) {
                    skin.push(c);
                }
            }
        }
    }
    let Some(skin) = SkinColour::from_samples(&skin) else {
        return HairEstimate {
            style: None,
            colour: DEFAULT_HAIR,
            scalp_coverage: 0.0,
            fall_below_eyes_m: None,
            scalp_points: 0,
        };
    };
    // Visible scalp points (facing the camera).
    let normals = hifihead_core::mesh::vertex_normals(head, &model.topology.triangles);
    let r = camera_from_head.rotation_matrix();
    let mut hair_px = Vec::new();
    let mut seen = 0usize;
    for (v, p) in head.iter().enumerate().step_by(2) {
        if !info.scalp[v] {
            continue;
        }
        let n = normals[v];
        let nc = r * nalgebra::Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        let pc = camera_from_head.transform_point([p[0] as f64, p[1] as f64, p[2] as f64]);
        // Facing the camera: the normal points against the viewing ray.
        if nc[0] * pc[0] + nc[1] * pc[1] + nc[2] * pc[2] > -0.3 * (pc[0].powi(2) + pc[1].powi(2) + pc[2].powi(2)).sqrt()
        {
            continue;
        }
        let Some(u) = project(*p) else { continue };
        let Some(c) = px(u) else { continue };
        // With depth, the pixel must be on the head (within 4 cm of the point), not on
        // the background beyond the silhouette.
        if let Some(d) = depth {
            let (xi, yi) = (u[0].round() as usize, u[1].round() as usize);
            let z = if xi < d.width() && yi < d.height() { d.get(xi, yi, 0) as f64 } else { f64::NAN };
            if !(z.is_finite() && (z - pc[2]).abs() < 0.04) {
                continue;
            }
        }
        seen += 1;
        if skin.unlike(c) {
            hair_px.push(c);
        }
    }
    let coverage = if seen > 0 { hair_px.len() as f32 / seen as f32 } else { 0.0 };
    let colour = median_rgb(&hair_px).unwrap_or(DEFAULT_HAIR);
    if seen < 30 || coverage < 0.3 {
        let colour = DEFAULT_HAIR;
        return HairEstimate {
            style: None,
            colour,
            scalp_coverage: coverage,
            fall_below_eyes_m: None,
            scalp_points: seen,
        };
    }
    // How far hair falls beside the face: walk down just outside the face's widest
    // points (landmarks 0 and 16) while the pixels look like the hair.
    let face_depth = camera_from_head.transform_point([0.0, info.eye_y as f64, 0.0])[2];
    let mut fall: Option<f32> = None;
    for (side, lmk) in [(-1.0f32, 0usize), (1.0, 16usize)] {
        let Some(edge) = lm.get(lmk) else { continue };
        let x = edge[0] + side * 0.012;
        let mut lowest: Option<f32> = None;
        let mut misses = 0;
        let mut y = info.eye_y;
        while y > info.chin_y - 0.25 {
            let q = [x, y, edge[2] - 0.02];
            let Some(u) = project(q) else { break };
            let Some(c) = px(u) else { break };
            let near = depth.is_none_or(|d| {
                let (xi, yi) = (u[0].round() as usize, u[1].round() as usize);
                xi < d.width() && yi < d.height() && {
                    let z = d.get(xi, yi, 0) as f64;
                    z.is_finite() && (z - face_depth).abs() < 0.12
                }
            });
            if near && like_hair(c, colour) && skin.unlike(c) {
                lowest = Some(y);
                misses = 0;
            } else {
                misses += 1;
                if misses > 4 {
                    break;
                }
            }
            y -= 0.005;
        }
        if let Some(l) = lowest {
            let f = info.eye_y - l;
            fall = Some(fall.map_or(f, |g: f32| g.max(f)));
        }
    }
    let chin_below_eyes = info.eye_y - info.chin_y;
    let style = match fall {
        None => {
            // Hair on the scalp, none beside the face: short, or buzz when it is thin.
            if luma(colour) > 0.7 * luma(skin.median) {
                HairStyle::Buzz
            } else {
                HairStyle::Short
            }
        }
        Some(f) if f < 0.02 => HairStyle::Short,
        Some(f) if f < 0.6 * chin_below_eyes => HairStyle::Medium,
        Some(f) if f < chin_below_eyes + 0.03 => HairStyle::Bob,
        Some(_) => HairStyle::Long,
    };
    HairEstimate { style: Some(style), colour, scalp_coverage: coverage, fall_below_eyes_m: fall, scalp_points: seen }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn styles_parse_and_grow_on_the_toy_scalp() {
        for s in HairStyle::ALL {
            assert_eq!(HairStyle::parse(s.name()), Some(s));
        }
        assert_eq!(HairStyle::parse("mohawk"), None);
        let model = MorphableModel::toy();
        let info = scalp(&model, &model.mean);
        assert!(info.scalp.iter().any(|&s| s), "no scalp on the toy head");
        for s in HairStyle::ALL {
            let m = hair_mesh(&model, &model.mean, s, 1);
            m.validate().unwrap();
            assert!(m.triangle_count() > 100, "{}: {} triangles", s.name(), m.triangle_count());
            // Card centre lines stay above the head's surface (collision): ribbon
            // corners may dip by half a card width on a curved head.
            let inside = m.positions.iter().filter(|p| info.surface.height(**p).is_some_and(|h| h < -0.006)).count();
            assert!(inside < m.positions.len() / 50, "{}: {inside} points inside the head", s.name());
        }
        let long = hair_mesh(&model, &model.mean, HairStyle::Long, 1);
        let short = hair_mesh(&model, &model.mean, HairStyle::Short, 1);
        let low = |m: &TriMesh| m.positions.iter().map(|p| p[1]).fold(f32::MAX, f32::min);
        assert!(low(&long) < low(&short) - 0.05, "long hair should fall lower than short");
        let tex = hair_texture([0.1, 0.05, 0.02], 64, 256, 3);
        assert!(tex.data().chunks(4).any(|p| p[3] > 0.9) && tex.data().chunks(4).any(|p| p[3] == 0.0));
    }
}
