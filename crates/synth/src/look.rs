//! What a subject looks like beyond its head mesh (issue 15, points 1–2): skin tone,
//! skin detail, roughness, eyes, teeth, tongue, hair — seeded, and never drawn from
//! the fitted model's albedo basis.
//!
//! * **Options** ([`LookOptions::draw`], from the subject seed): Fitzpatrick type
//!   I–VI (uniform), iris colour (a palette weighted by the skin type), hair style
//!   (none, or one of `hifihead_rig::hair`'s six) and colour, freckles (0 or 60–300,
//!   likelier on types I–III), moles (3–15), beard shadow (30 %).
//! * **Skin albedo** (a texture in the model's UV layout): the default model's own
//!   procedural skin generator (`hifihead_builder::albedo::ProceduralAlbedo`: two
//!   chromophores, lips, lids, eyebrows, blotches) drawn from population seed
//!   2³² + seed — outside the population the model's albedo basis was built from —
//!   with melanin set by the Fitzpatrick type; without the generator (no MakeHuman data, or a toy model) the crate's own
//!   [`skin_tone`] / [`skin_colour`] per texel, with painted brows. Then detail the
//!   basis cannot represent: moles, freckles, redness blotches
//!   ([`crate::subject::add_out_of_span_albedo_with`]), a lash line along the lid
//!   margins (landmarks 36–47), beard shadow (stippled, below the nose and along the
//!   jaw).
//! * **Roughness map** ([`roughness_map`]): GGX roughness 0.55 on the cheeks, 0.38
//!   on the T-zone (forehead centre, nose), 0.30 on the lips, 0.62 in the beard area,
//!   smooth Gaussian blends between them.
//! * **Parts** ([`model_parts`], model subjects only, reusing `hifihead_rig`):
//!   eyeballs (sclera + iris texture) and glossy corneas (blended, roughness 0.03)
//!   placed in the sockets (`rig::eyes`), the model's teeth and tongue with their
//!   `jawOpen` motion (`rig::mouth`), hair cards with alpha (`rig::hair`; alpha-tested
//!   in colour and depth).

use std::sync::Arc;

use hifihead_core::{Image, TriMesh};
use hifihead_morph::MorphableModel;
use hifihead_render::preview::PreviewAlpha;
use hifihead_rig::hair::HairStyle;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The seeded appearance options of a subject.
#[derive(Clone, Debug, serde::Serialize)]
pub struct LookOptions {
    /// Fitzpatrick skin type 1–6.
    pub fitzpatrick: u8,
    /// Iris colour (linear RGB) and its name.
    pub iris: [f32; 3],
    pub iris_name: &'static str,
    /// `None`: bald.
    pub hair: Option<HairStyle>,
    pub hair_colour: [f32; 3],
    pub hair_colour_name: &'static str,
    pub freckles: usize,
    pub moles: usize,
    pub beard_shadow: bool,
}

const IRIS: [(&str, [f32; 3]); 6] = [
    ("dark brown", [0.05, 0.025, 0.012]),
    ("brown", [0.12, 0.055, 0.025]),
    ("hazel", [0.16, 0.11, 0.04]),
    ("green", [0.09, 0.14, 0.06]),
    ("blue", [0.10, 0.16, 0.26]),
    ("grey", [0.17, 0.18, 0.19]),
];

const HAIR: [(&str, [f32; 3]); 6] = [
    ("black", [0.012, 0.010, 0.009]),
    ("dark brown", [0.045, 0.028, 0.018]),
    ("brown", [0.11, 0.065, 0.035]),
    ("blonde", [0.42, 0.30, 0.15]),
    ("red", [0.30, 0.09, 0.03]),
    ("grey", [0.38, 0.37, 0.36]),
];

impl LookOptions {
    /// Draws the options of subject `seed`.
    pub fn draw(seed: u64) -> LookOptions {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x100C_0F75_EED5);
        let fitzpatrick = rng.gen_range(1..=6u8);
        let light = fitzpatrick <= 3;
        // Light skin: any iris; dark skin: mostly brown.
        let iris_k =
            if light { rng.gen_range(0..IRIS.len()) } else { rng.gen_range(0..3usize).min(rng.gen_range(1..3)) };
        let hair = if rng.gen_bool(0.15) { None } else { Some(HairStyle::ALL[rng.gen_range(0..HairStyle::ALL.len())]) };
        let hair_k = if light {
            rng.gen_range(0..HAIR.len())
        } else if rng.gen_bool(0.1) {
            5
        } else {
            rng.gen_range(0..2)
        };
        let freckles = if rng.gen_bool(if light { 0.5 } else { 0.15 }) { rng.gen_range(60..=300) } else { 0 };
        let moles = rng.gen_range(3..=15);
        let beard_shadow = rng.gen_bool(0.3);
        LookOptions {
            fitzpatrick,
            iris: IRIS[iris_k].1,
            iris_name: IRIS[iris_k].0,
            hair,
            hair_colour: HAIR[hair_k].1,
            hair_colour_name: HAIR[hair_k].0,
            freckles,
            moles,
            beard_shadow,
        }
    }

    /// Melanin of the default model's albedo generator for this type (the band that
    /// population draws the type from, `hifihead_builder::albedo::FITZPATRICK_MELANIN`).
    pub fn melanin(&self, rng: &mut ChaCha8Rng) -> f32 {
        let m = hifihead_builder::albedo::FITZPATRICK_MELANIN[(self.fitzpatrick.clamp(1, 6) - 1) as usize];
        m * rng.gen_range(0.85..1.15)
    }
}

/// A skin tone of the crate's own generator (two-chromophore-like: melanin darkens
/// all channels, blue most; haemoglobin reddens) with smooth spatial variation.
#[derive(Clone, Copy, Debug)]
pub struct SkinTone {
    pub base: [f32; 3],
    freq: [f32; 3],
}

/// Draws a tone; `fitzpatrick` 1–6 sets the melanin band, `None` draws it freely.
pub fn skin_tone(rng: &mut ChaCha8Rng, fitzpatrick: Option<u8>) -> SkinTone {
    let mel: f32 = match fitzpatrick {
        Some(t) => {
            let lo = [0.05f32, 0.2, 0.35, 0.5, 0.66, 0.8][(t.clamp(1, 6) - 1) as usize];
            lo + rng.gen_range(0.0..0.14)
        }
        None => rng.gen_range(0.15..0.8),
    };
    let hb: f32 = rng.gen_range(0.2..0.6);
    let base = [0.75 - 0.45 * mel, 0.55 - 0.40 * mel - 0.10 * hb, 0.45 - 0.38 * mel - 0.12 * hb];
    let freq: [f32; 3] = [rng.gen_range(40.0..80.0), rng.gen_range(40.0..80.0), rng.gen_range(40.0..80.0)];
    SkinTone { base, freq }
}

/// The tone's colour (linear RGB) at head-frame point `p`.
pub fn skin_colour(tone: &SkinTone, p: [f32; 3]) -> [f32; 3] {
    let f = tone.freq;
    let v = 1.0 + 0.06 * ((p[0] * f[0]).sin() * (p[1] * f[1]).cos() + 0.5 * (p[2] * f[2]).sin());
    tone.base.map(|b| (b * v).clamp(0.02, 1.0))
}

/// Fills the texels of `mesh`'s UV layout in `tex` with the tone's colour at their
/// head-frame positions.
pub fn paint_skin(tex: &mut Image<f32>, mesh: &TriMesh, tone: &SkinTone) {
    for (x, y, p) in texels(mesh, tex.width()) {
        let c = skin_colour(tone, p);
        for k in 0..3 {
            tex.set(x, y, k, c[k]);
        }
    }
}

/// Distance from `p` to the polyline `line`, and the parameter (0–1 along it) of the
/// nearest point.
fn polyline_distance(p: [f32; 3], line: &[[f32; 3]]) -> (f32, f32) {
    let mut best = (f32::INFINITY, 0.0);
    let segs = (line.len().max(2) - 1) as f32;
    for (k, w) in line.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
        let l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
        let t = if l2 > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2).clamp(0.0, 1.0) } else { 0.0 };
        let d = [ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]];
        let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if dist < best.0 {
            best = (dist, (k as f32 + t) / segs);
        }
    }
    best
}

/// The texels of `mesh`'s UV layout at `size`², with their head-frame positions.
fn texels(mesh: &TriMesh, size: usize) -> Vec<(usize, usize, [f32; 3])> {
    let Ok(uv) = hifihead_render::uv::rasterize_uv(mesh, size, size, &hifihead_render::uv::UvOptions { dilate_px: 2 })
    else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for y in 0..size {
        for x in 0..size {
            if uv.triangle.get(x, y, 0) != hifihead_render::NO_TRIANGLE {
                out.push((x, y, [0, 1, 2].map(|c| uv.position.get(x, y, c))));
            }
        }
    }
    out
}

/// The 68 landmarks' polylines used for painting.
struct FaceLines {
    upper_lids: [Vec<[f32; 3]>; 2],
    lower_lids: [Vec<[f32; 3]>; 2],
    brows: [Vec<[f32; 3]>; 2],
    lips: Vec<[f32; 3]>,
    nose_tip: [f32; 3],
    nose_base: [f32; 3],
    forehead: [f32; 3],
    jaw: Vec<[f32; 3]>,
}

impl FaceLines {
    fn new(lm: &[[f32; 3]]) -> Option<FaceLines> {
        if lm.len() < 68 {
            return None;
        }
        let pick = |ix: &[usize]| ix.iter().map(|&i| lm[i]).collect::<Vec<_>>();
        let brow_mid = {
            let mut c = [0.0f32; 3];
            for i in 17..27 {
                for a in 0..3 {
                    c[a] += lm[i][a] / 10.0;
                }
            }
            c
        };
        Some(FaceLines {
            upper_lids: [pick(&[36, 37, 38, 39]), pick(&[42, 43, 44, 45])],
            lower_lids: [pick(&[39, 40, 41, 36]), pick(&[45, 46, 47, 42])],
            brows: [pick(&[17, 18, 19, 20, 21]), pick(&[22, 23, 24, 25, 26])],
            lips: pick(&[48, 49, 50, 51, 52, 53, 54, 55, 56, 57, 58, 59, 48]),
            nose_tip: lm[30],
            nose_base: lm[33],
            forehead: [brow_mid[0], brow_mid[1] + 0.03, brow_mid[2] - 0.005],
            jaw: pick(&(2..15).collect::<Vec<_>>()),
        })
    }
}

fn dist3(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Paints the lash line, (optionally) brows and beard shadow into `tex` (the UV
/// layout of `mesh`, whose landmarks are `lm`). Returns what was painted.
pub fn paint_face_detail(
    tex: &mut Image<f32>,
    mesh: &TriMesh,
    lm: &[[f32; 3]],
    look: &LookOptions,
    paint_brows: bool,
    rng: &mut ChaCha8Rng,
) -> Vec<String> {
    let Some(fl) = FaceLines::new(lm) else { return vec!["no landmarks: no lashes, brows or beard".into()] };
    let size = tex.width();
    let lash = [0.02f32, 0.015, 0.012];
    let beard = [0.55f32, 0.55, 0.6];
    let hair = look.hair_colour;
    let mut done = vec!["lash line".to_string()];
    if paint_brows {
        done.push("brows".into());
    }
    if look.beard_shadow {
        done.push("beard shadow".into());
    }
    for (x, y, p) in texels(mesh, size) {
        let mut c = [0, 1, 2].map(|k| tex.get(x, y, k));
        // Lashes: dark along the upper lid margin (1 mm), lighter on the lower one.
        for side in 0..2 {
            let (du, _) = polyline_distance(p, &fl.upper_lids[side]);
            let (dl, _) = polyline_distance(p, &fl.lower_lids[side]);
            let w = 0.9 * (-(du / 0.0009).powi(2)).exp() + 0.45 * (-(dl / 0.0006).powi(2)).exp();
            for k in 0..3 {
                c[k] = c[k] * (1.0 - w.min(1.0)) + lash[k] * w.min(1.0);
            }
        }
        if paint_brows {
            for side in 0..2 {
                let (d, t) = polyline_distance(p, &fl.brows[side]);
                // Thicker at the inner end (t = 0 for the right brow's outer end).
                let inner = if side == 0 { t } else { 1.0 - t };
                let half = 0.0025 + 0.002 * inner;
                let strand = 0.75 + 0.25 * ((p[0] * 3000.0).sin() * (p[1] * 2100.0).cos());
                let w = 0.85 * strand * (1.0 - ((d - half) / 0.0012).clamp(0.0, 1.0));
                for k in 0..3 {
                    c[k] = c[k] * (1.0 - w) + hair[k] * w;
                }
            }
        }
        if look.beard_shadow {
            let below_nose = p[1] < fl.nose_base[1] - 0.004;
            let (dlip, _) = polyline_distance(p, &fl.lips);
            let (djaw, _) = polyline_distance(p, &fl.jaw);
            let front = p[2] > fl.jaw[0][2] - 0.02;
            if below_nose && front && djaw < 0.035 {
                let fade = ((dlip - 0.003) / 0.004).clamp(0.0, 1.0) * (1.0 - ((djaw - 0.025) / 0.01).clamp(0.0, 1.0));
                let stipple: f32 = rng.gen_range(0.6..1.0);
                let w = 0.45 * fade * stipple;
                for k in 0..3 {
                    c[k] *= 1.0 - w * (1.0 - beard[k]);
                }
            }
        }
        for k in 0..3 {
            tex.set(x, y, k, c[k].clamp(0.0, 1.0));
        }
    }
    done
}

/// The GGX roughness map (one channel, `size`²) of a face whose landmarks are `lm`
/// in the UV layout of `mesh`: see the module doc. 0.55 everywhere without landmarks.
pub fn roughness_map(mesh: &TriMesh, lm: &[[f32; 3]], beard: bool, size: usize) -> Image<f32> {
    let mut img = Image::new(size, size, 1, 0.55f32);
    let Some(fl) = FaceLines::new(lm) else { return img };
    for (x, y, p) in texels(mesh, size) {
        let g = |c: [f32; 3], r: f32| (-(dist3(p, c) / r).powi(2)).exp();
        let t_zone = g(fl.forehead, 0.025).max(g(fl.nose_tip, 0.018));
        let (dl, _) = polyline_distance(p, &fl.lips);
        let lips = (-(dl / 0.004).powi(2)).exp();
        let mut r = 0.55 + (0.38 - 0.55) * t_zone;
        if beard && p[1] < fl.nose_base[1] - 0.004 {
            r = r.max(0.62 * (1.0 - lips));
        }
        r += (0.30 - r) * lips;
        img.set(x, y, 0, r);
    }
    img
}

/// One rendered accessory of a subject.
#[derive(Clone, Debug)]
pub struct Part {
    /// `eye_left`, `cornea_left`, …, `teeth_upper`, `teeth_lower`, `tongue`, `hair`.
    pub name: String,
    pub mesh: TriMesh,
    /// RGB or RGBA (alpha for [`PreviewAlpha::Mask`]) in the part's UVs.
    pub texture: Option<Image<f32>>,
    pub colour: [f32; 3],
    pub roughness: f32,
    pub f0: f32,
    pub alpha: PreviewAlpha,
    /// Offsets at `jawOpen` = 1 (the lower teeth and the tongue).
    pub jaw_open: Option<Vec<[f32; 3]>>,
    /// Ambient occlusion per vertex (1 = open sky).
    pub occlusion: Vec<f32>,
}

/// The eyes, teeth, tongue and hair of a model subject with head vertices `head`
/// (the model's topology), from `hifihead_rig`. Returns the parts and notes.
pub fn model_parts(
    model: &Arc<MorphableModel>,
    head: &[[f32; 3]],
    look: &LookOptions,
    seed: u64,
) -> (Vec<Part>, Vec<String>) {
    use hifihead_rig::{eyes, hair, mouth};
    let mut parts = Vec::new();
    let mut notes = Vec::new();
    let part = |name: &str, mesh: TriMesh| Part {
        name: name.into(),
        occlusion: vec![1.0; mesh.positions.len()],
        mesh,
        texture: None,
        colour: [1.0; 3],
        roughness: 0.5,
        f0: 0.04,
        alpha: PreviewAlpha::Opaque,
        jaw_open: None,
    };
    let eo = eyes::EyeOptions::default();
    match eyes::place_eyes(model, head, &model.expressions, &eo) {
        Ok(placed) => {
            let tex = eyes::eye_texture(look.iris, &eyes::EyeOptions { texture_size: 256, ..eo });
            for e in &placed {
                parts.push(Part {
                    texture: Some(tex.clone()),
                    roughness: 0.3,
                    ..part(&format!("eye_{}", e.side), eyes::eyeball_mesh(e))
                });
            }
            for e in &placed {
                parts.push(Part {
                    roughness: 0.03,
                    f0: 0.025,
                    alpha: PreviewAlpha::Blend(0.04),
                    ..part(&format!("cornea_{}", e.side), eyes::cornea_mesh(e, &eo))
                });
            }
            notes.push(format!("eyes: eyeballs and glossy corneas from hifihead_rig::eyes, {} iris", look.iris_name));
        }
        Err(e) => notes.push(format!("no eyes: {e}")),
    }
    match mouth::place_mouth(model, head, &model.expressions, &mouth::MouthOptions::default()) {
        Ok((mparts, _)) => {
            for p in mparts {
                let jaw = p.targets.iter().find(|(n, _)| n == "jawOpen").map(|(_, d)| d.clone());
                let (colour, roughness) =
                    if p.name == "tongue" { ([0.55, 0.18, 0.17], 0.45) } else { ([0.82, 0.78, 0.68], 0.3) };
                let mut q = part(&p.name, p.mesh);
                // Inside the mouth: dim (no occlusion pass sees into the closed mouth).
                q.occlusion = vec![0.45; q.mesh.positions.len()];
                parts.push(Part { colour, roughness, jaw_open: jaw, ..q });
            }
            if parts.iter().any(|p| p.name.starts_with("teeth")) {
                notes.push("teeth and tongue: the model's helpers (hifihead_rig::mouth), following jawOpen".into());
            }
        }
        Err(e) => notes.push(format!("no teeth: {e}")),
    }
    if let Some(style) = look.hair {
        let mesh = hair::hair_mesh(model, head, style, seed);
        if mesh.triangle_count() > 0 {
            let tex = hair::hair_texture(look.hair_colour, 128, 512, seed);
            parts.push(Part {
                texture: Some(tex),
                roughness: 0.45,
                f0: 0.046,
                alpha: PreviewAlpha::Mask(0.35),
                ..part("hair", mesh)
            });
            notes.push(format!(
                "hair: {} {} (hifihead_rig::hair cards, alpha-tested; the depth sensor sees the cards)",
                look.hair_colour_name,
                style.name()
            ));
        }
    } else {
        notes.push("hair: none (bald)".into());
    }
    (parts, notes)
}
