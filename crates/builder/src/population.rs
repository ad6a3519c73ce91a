//! The seeded source population: identities generated from the MakeHuman macro
//! targets (gender, age, muscle, weight, ethnicity) and the face-family modifier
//! targets, restricted to the head (and its helper geometry), converted to metres
//! and rigidly aligned to the template head.
//!
//! # Distributions (all drawn with `ChaCha8Rng` seeded from `(seed, index)`)
//! * gender: female or male with probability ½, then the slider value is drawn
//!   uniformly within 0.2 of that end (0 = female, 1 = male);
//! * age: uniform 25–65 years, mapped to MakeHuman's age slider (0.5 = 25 y,
//!   1 = 90 y), i.e. a young/old blend;
//! * muscle: uniform 0.25–0.75, weight: uniform 0.2–0.8 (MakeHuman sliders, 0.5 =
//!   average; min/average/max targets blended piecewise-linearly);
//! * ethnicity: African/Asian/Caucasian proportions from a flat Dirichlet(1,1,1);
//! * face modifiers of the families `nose, mouth, eyes, eyebrows, cheek, chin,
//!   forehead, head, ears, neck`: each slider ~ N(0, σ_f) clipped to [−1, 1]
//!   (σ_f = 0.2, `neck` 0.1); sided sliders share one draw plus a per-side
//!   N(0, 0.04) asymmetry; one-sided "shape" sliders take |N(0, σ_f)|. The `asym`
//!   and `expression` families are not used (asymmetry comes from the per-side
//!   draws, expressions are blendshapes).
//!
//! The universal macro targets blend multi-linearly as in MakeHuman:
//! `w(universal-G-A-M-W) = w_G·w_A·w_M·w_W`, `w(E-G-A) = w_E·w_G·w_A`.

use std::collections::HashMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::makehuman::{read_target, read_target_json, AnnyPaths};
use hifihead_morph::Result;

/// Decimetres → metres.
pub const DM_TO_M: f64 = 0.1;

/// Families of face modifiers used by the population.
pub const FACE_FAMILIES: [&str; 10] =
    ["nose", "mouth", "eyes", "eyebrows", "cheek", "chin", "forehead", "head", "ears", "neck"];

/// A target restricted to the generator's vertices (local indices, metres).
#[derive(Clone, Debug, Default)]
pub struct LocalTarget {
    pub name: String,
    pub indices: Vec<u32>,
    pub offsets: Vec<[f64; 3]>,
}

impl LocalTarget {
    pub fn add_to(&self, w: f64, x: &mut [[f64; 3]]) {
        if w == 0.0 {
            return;
        }
        for (&i, d) in self.indices.iter().zip(&self.offsets) {
            let p = &mut x[i as usize];
            p[0] += w * d[0];
            p[1] += w * d[1];
            p[2] += w * d[2];
        }
    }
}

/// Loads a target file restricted to `local` (base index → local index), scaled to metres.
pub fn load_local_target(path: &std::path::Path, n_base: usize, local: &HashMap<u32, u32>) -> Result<LocalTarget> {
    let t = read_target(path, n_base)?;
    let mut lt = LocalTarget {
        name: path.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
        ..Default::default()
    };
    for (&i, d) in t.indices.iter().zip(&t.offsets) {
        if let Some(&l) = local.get(&i) {
            lt.indices.push(l);
            lt.offsets.push([d[0] * DM_TO_M, d[1] * DM_TO_M, d[2] * DM_TO_M]);
        }
    }
    Ok(lt)
}

#[derive(Clone, Debug)]
struct Modifier {
    name: String,
    family: String,
    sided: bool,
    one_sided: bool,
    /// [left/unsided, right] target indices.
    neg: [Option<usize>; 2],
    pos: [Option<usize>; 2],
}

/// The parameters of one identity (recorded in the model metadata for the record).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IdentityParams {
    pub gender: f64,
    pub age_years: f64,
    pub muscle: f64,
    pub weight: f64,
    /// African, Asian, Caucasian.
    pub ethnicity: [f64; 3],
    /// One value per modifier side (left/unsided, right).
    pub modifiers: Vec<[f64; 2]>,
}

/// Generates identities on a vertex set (the head plus helper vertices).
#[derive(Clone, Debug)]
pub struct SourceGenerator {
    /// Template positions of the generator's vertices (metres, head frame).
    pub template: Vec<[f64; 3]>,
    /// The first `align_count` vertices (the head) drive the rigid alignment.
    pub align_count: usize,
    /// Head frame origin in MakeHuman coordinates (decimetres).
    pub origin_dm: [f64; 3],
    targets: Vec<LocalTarget>,
    universal: HashMap<String, usize>,
    ethnic: HashMap<String, usize>,
    modifiers: Vec<Modifier>,
}

/// MakeHuman's piecewise-linear blend of a slider over named levels at 0, 0.5, 1.
fn three_level(v: f64) -> [f64; 3] {
    let v = v.clamp(0.0, 1.0);
    if v < 0.5 {
        let a = v / 0.5;
        [1.0 - a, a, 0.0]
    } else {
        let a = (v - 0.5) / 0.5;
        [0.0, 1.0 - a, a]
    }
}

impl SourceGenerator {
    /// Loads the macro and face targets for base-mesh vertices `vertices` (head
    /// first, `align_count` of them), with `base` positions (decimetres).
    pub fn load(
        paths: &AnnyPaths,
        base: &[[f64; 3]],
        vertices: &[u32],
        align_count: usize,
        origin_dm: [f64; 3],
    ) -> Result<Self> {
        let n_base = base.len();
        let local: HashMap<u32, u32> = vertices.iter().enumerate().map(|(i, &g)| (g, i as u32)).collect();
        let template = vertices
            .iter()
            .map(|&g| {
                let p = base[g as usize];
                [(p[0] - origin_dm[0]) * DM_TO_M, (p[1] - origin_dm[1]) * DM_TO_M, (p[2] - origin_dm[2]) * DM_TO_M]
            })
            .collect();
        let mut targets = Vec::new();
        let mut universal = HashMap::new();
        let mut ethnic = HashMap::new();
        let md = paths.macrodetails();
        for g in ["female", "male"] {
            for a in ["young", "old"] {
                for m in ["minmuscle", "averagemuscle", "maxmuscle"] {
                    for w in ["minweight", "averageweight", "maxweight"] {
                        let name = format!("universal-{g}-{a}-{m}-{w}");
                        targets.push(load_local_target(&md.join(format!("{name}.target.gz")), n_base, &local)?);
                        universal.insert(name, targets.len() - 1);
                    }
                }
                for e in ["african", "asian", "caucasian"] {
                    let name = format!("{e}-{g}-{a}");
                    targets.push(load_local_target(&md.join(format!("{name}.target.gz")), n_base, &local)?);
                    ethnic.insert(name, targets.len() - 1);
                }
            }
        }
        let cats = read_target_json(&paths.target_json(), &FACE_FAMILIES)?;
        let mut by_name: HashMap<String, usize> = HashMap::new();
        let mut modifiers = Vec::new();
        for c in cats {
            let mut load = |name: &Option<String>| -> Result<Option<usize>> {
                let Some(n) = name else { return Ok(None) };
                if let Some(&i) = by_name.get(n) {
                    return Ok(Some(i));
                }
                let p = paths.target(&c.family, n);
                if !p.exists() {
                    return Ok(None);
                }
                targets.push(load_local_target(&p, n_base, &local)?);
                by_name.insert(n.clone(), targets.len() - 1);
                Ok(Some(targets.len() - 1))
            };
            let mut neg = [None; 2];
            let mut pos = [None; 2];
            for s in 0..c.negative.len().min(2) {
                neg[s] = load(&c.negative[s])?;
                pos[s] = load(&c.positive[s])?;
            }
            if neg.iter().chain(pos.iter()).all(Option::is_none) {
                continue;
            }
            let one_sided = neg.iter().all(Option::is_none);
            modifiers.push(Modifier { name: c.name, family: c.family, sided: c.sided, one_sided, neg, pos });
        }
        Ok(SourceGenerator { template, align_count, origin_dm, targets, universal, ethnic, modifiers })
    }

    /// Number of vertices generated.
    pub fn vertex_count(&self) -> usize {
        self.template.len()
    }
    /// Number of face modifiers (sliders).
    pub fn modifier_count(&self) -> usize {
        self.modifiers.len()
    }
    /// Number of loaded targets.
    pub fn target_count(&self) -> usize {
        self.targets.len()
    }
    /// Per-vertex maximum displacement (metres) over the targets of one family.
    pub fn family_support(&self, family: &str) -> Vec<f64> {
        let mut s = vec![0.0f64; self.template.len()];
        for m in self.modifiers.iter().filter(|m| m.family == family) {
            for t in m.neg.iter().chain(m.pos.iter()).flatten() {
                let t = &self.targets[*t];
                for (&i, d) in t.indices.iter().zip(&t.offsets) {
                    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                    let v = &mut s[i as usize];
                    *v = v.max(n);
                }
            }
        }
        s
    }
    /// Modifier names, `family/name`.
    pub fn modifier_names(&self) -> Vec<String> {
        self.modifiers.iter().map(|m| format!("{}/{}", m.family, m.name)).collect()
    }

    /// Draws the parameters of identity `index` of population `seed`.
    pub fn sample_params(&self, seed: u64, index: u64) -> IdentityParams {
        self.sample_params_spread(seed, index, 1.0)
    }

    /// [`Self::sample_params`] with the population widened by `spread` (1: the
    /// model's own population, exactly): the face sliders' σ (0.2, neck 0.1) times
    /// `spread`, and age, muscle and weight drawn from ranges `spread` times as wide
    /// about their centres (clamped to 18–90 years and [0, 1]). Same draws, so the
    /// same seed gives the same kind of person, further from the mean.
    pub fn sample_params_spread(&self, seed: u64, index: u64, spread: f64) -> IdentityParams {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x1D_E4717);
        let male = rng.gen_bool(0.5);
        let gd: f64 = rng.gen_range(0.0..0.2);
        let gender = if male { 1.0 - gd } else { gd };
        let widen = |v: f64, lo: f64, hi: f64, min: f64, max: f64| {
            if spread == 1.0 {
                v
            } else {
                let c = 0.5 * (lo + hi);
                (c + (v - c) * spread).clamp(min, max)
            }
        };
        let age_years = widen(rng.gen_range(25.0..65.0), 25.0, 65.0, 18.0, 90.0);
        let muscle = widen(rng.gen_range(0.25..0.75), 0.25, 0.75, 0.0, 1.0);
        let weight = widen(rng.gen_range(0.2..0.8), 0.2, 0.8, 0.0, 1.0);
        let e: [f64; 3] = [
            -rng.gen_range(f64::EPSILON..1.0f64).ln(),
            -rng.gen_range(f64::EPSILON..1.0f64).ln(),
            -rng.gen_range(f64::EPSILON..1.0f64).ln(),
        ];
        let es = e[0] + e[1] + e[2];
        let ethnicity = [e[0] / es, e[1] / es, e[2] / es];
        let normal = |rng: &mut ChaCha8Rng| -> f64 {
            // Box–Muller.
            let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
            let u2: f64 = rng.gen_range(0.0..1.0);
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        };
        let modifiers = self
            .modifiers
            .iter()
            .map(|m| {
                let s = if m.family == "neck" { 0.1 } else { 0.2 };
                let c = normal(&mut rng) * s * spread;
                let (mut l, mut r) =
                    if m.sided { (c + 0.04 * normal(&mut rng), c + 0.04 * normal(&mut rng)) } else { (c, 0.0) };
                if m.one_sided {
                    l = l.abs();
                    r = r.abs();
                }
                [l.clamp(-1.0, 1.0), r.clamp(-1.0, 1.0)]
            })
            .collect();
        IdentityParams { gender, age_years, muscle, weight, ethnicity, modifiers }
    }

    /// Target weights of an identity (index → weight).
    pub fn target_weights(&self, p: &IdentityParams) -> Vec<(usize, f64)> {
        let mut w = Vec::new();
        let wg = [1.0 - p.gender, p.gender];
        let age = (0.5 + 0.5 * (p.age_years - 25.0) / 65.0).clamp(0.5, 1.0);
        let wa = [1.0 - (age - 0.5) / 0.5, (age - 0.5) / 0.5];
        let wm = three_level(p.muscle);
        let ww = three_level(p.weight);
        for (gi, g) in ["female", "male"].iter().enumerate() {
            for (ai, a) in ["young", "old"].iter().enumerate() {
                for (mi, m) in ["minmuscle", "averagemuscle", "maxmuscle"].iter().enumerate() {
                    for (wi, ws) in ["minweight", "averageweight", "maxweight"].iter().enumerate() {
                        let k = wg[gi] * wa[ai] * wm[mi] * ww[wi];
                        if k > 0.0 {
                            w.push((self.universal[&format!("universal-{g}-{a}-{m}-{ws}")], k));
                        }
                    }
                }
                for (ei, e) in ["african", "asian", "caucasian"].iter().enumerate() {
                    let k = wg[gi] * wa[ai] * p.ethnicity[ei];
                    if k > 0.0 {
                        w.push((self.ethnic[&format!("{e}-{g}-{a}")], k));
                    }
                }
            }
        }
        for (m, v) in self.modifiers.iter().zip(&p.modifiers) {
            let sides = if m.sided { 2 } else { 1 };
            for s in 0..sides {
                let x = v[s];
                let t = if x < 0.0 { m.neg[s] } else { m.pos[s] };
                if let Some(t) = t {
                    w.push((t, x.abs()));
                }
            }
        }
        w
    }

    /// The identity's positions (metres), rigidly aligned (Kabsch over the head
    /// vertices) to the template.
    pub fn shape(&self, p: &IdentityParams) -> Vec<[f64; 3]> {
        let mut x = self.template.clone();
        for (t, w) in self.target_weights(p) {
            self.targets[t].add_to(w, &mut x);
        }
        align_rigid(&mut x, &self.template, self.align_count);
        x
    }
}

/// Rigidly aligns `x` to `reference` using their first `count` points (Kabsch, no scale).
pub fn align_rigid(x: &mut [[f64; 3]], reference: &[[f64; 3]], count: usize) {
    let n = count.min(x.len()).min(reference.len());
    if n == 0 {
        return;
    }
    let mut cx = [0.0; 3];
    let mut cr = [0.0; 3];
    for i in 0..n {
        for a in 0..3 {
            cx[a] += x[i][a] / n as f64;
            cr[a] += reference[i][a] / n as f64;
        }
    }
    let mut h = nalgebra::Matrix3::<f64>::zeros();
    for i in 0..n {
        let p = nalgebra::Vector3::new(x[i][0] - cx[0], x[i][1] - cx[1], x[i][2] - cx[2]);
        let q = nalgebra::Vector3::new(reference[i][0] - cr[0], reference[i][1] - cr[1], reference[i][2] - cr[2]);
        h += p * q.transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else { return };
    let mut r = vt.transpose() * u.transpose();
    if r.determinant() < 0.0 {
        let mut v = vt.transpose();
        v.column_mut(2).neg_mut();
        r = v * u.transpose();
    }
    for p in x.iter_mut() {
        let d = nalgebra::Vector3::new(p[0] - cx[0], p[1] - cx[1], p[2] - cx[2]);
        let q = r * d;
        *p = [q[0] + cr[0], q[1] + cr[1], q[2] + cr[2]];
    }
}
