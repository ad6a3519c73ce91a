//! Subjects: a head whose geometry (and albedo, when known) is the ground truth, with
//! the parts and skin of [`crate::look`].

use std::sync::Arc;

use hifihead_core::{Image, TriMesh};
use hifihead_morph::MorphableModel;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use hifihead_builder::albedo::ProceduralAlbedo;

use crate::look::{LookOptions, Part};
use crate::orient::MeshFrameOptions;
use crate::{Result, SynthError};

/// How much wider than the model's own population the source identities' sliders
/// are drawn ([`hifihead_builder::HeadTemplate::identity_spread`]).
pub const SOURCE_SPREAD: f64 = 1.6;
/// Side of the subjects' albedo and roughness maps.
pub const ALBEDO_SIZE: usize = 512;

/// Surface colour of a subject (linear RGB).
#[derive(Clone, Debug)]
pub enum SubjectAlbedo {
    /// A texture in the mesh's UV layout (v = 0 at the top).
    Texture(Image<f32>),
    /// One colour per vertex (procedural skin for untextured meshes).
    PerVertex(Vec<[f32; 3]>),
}

/// A head in the head frame (DESIGN §3, metres).
#[derive(Clone, Debug)]
pub struct Subject {
    /// `"model"` (a random identity of a morphable model) or `"mesh"` (an external mesh).
    pub kind: String,
    pub mesh: TriMesh,
    pub albedo: SubjectAlbedo,
    /// Vertex indices of the face region when the subject defines one (a model
    /// subject: the model's face mask). `None` for an external mesh: its face region
    /// is the evaluation's NoW-like crop (`hifihead_eval::regions::external_face_region`),
    /// and `gt/` then has no `face_mask.json`.
    pub face: Option<Vec<u32>>,
    /// The model the subject came from: landmark embedding and ARKit blendshapes.
    pub model: Option<Arc<MorphableModel>>,
    /// What was done, and what could not be (written to `gt/subject.json`).
    pub notes: Vec<String>,
    /// The head's rotation centre (head frame).
    pub pivot: [f64; 3],
    /// Whether the mesh already has shoulders (then no shoulder proxy is drawn).
    pub has_body: bool,
    /// Eyes, corneas, teeth, tongue, hair (model subjects; see [`crate::look`]).
    pub parts: Vec<Part>,
    /// GGX roughness map of the skin in the mesh's UVs (`None`: uniform 0.5).
    pub roughness: Option<Image<f32>>,
    /// Ambient occlusion per head vertex (1 = open sky), with the parts in place.
    pub occlusion: Vec<f32>,
    /// The seeded appearance options (written to `gt/subject.json`).
    pub look: LookOptions,
}

/// Albedo detail the model's basis cannot represent (so that a texture stage is not
/// judged on albedos from the very basis the fit uses): over the face region of the
/// UV layout, 12 moles (radius 1.2–2.5 texels at 512², 35–60 % of the colour,
/// brownish), 80 freckles (0.7–1.3 texels, 80–90 %) and 4 smooth redness blotches
/// (8–20 texels). Multiplicative, Gaussian fall-off. Returns a summary for the notes.
pub fn add_out_of_span_albedo(
    tex: &mut Image<f32>,
    mesh: &TriMesh,
    face_weight: &[f32],
    rng: &mut ChaCha8Rng,
) -> String {
    add_out_of_span_albedo_with(tex, mesh, face_weight, [12, 80, 4], rng)
}

/// [`add_out_of_span_albedo`] with `[moles, freckles, blotches]` counts.
pub fn add_out_of_span_albedo_with(
    tex: &mut Image<f32>,
    mesh: &TriMesh,
    face_weight: &[f32],
    counts: [usize; 3],
    rng: &mut ChaCha8Rng,
) -> String {
    let (w, h) = tex.dims();
    let Ok(uv) = hifihead_render::uv::rasterize_uv(mesh, w, h, &hifihead_render::uv::UvOptions { dilate_px: 0 }) else {
        return "none (the UV layout could not be rasterised)".into();
    };
    let face: Vec<(usize, usize)> = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .filter(|&(x, y)| {
            let t = uv.triangle.get(x, y, 0);
            mesh.triangles
                .get(t as usize)
                .is_some_and(|tri| tri.iter().all(|&v| face_weight.get(v as usize).copied().unwrap_or(0.0) > 0.5))
        })
        .collect();
    if face.is_empty() {
        return "none (no face texel)".into();
    }
    let spot = |tex: &mut Image<f32>, (cx, cy): (usize, usize), r: f64, gain: [f64; 3]| {
        let ext = (3.0 * r).ceil() as i64;
        for y in (cy as i64 - ext).max(0)..=(cy as i64 + ext).min(h as i64 - 1) {
            for x in (cx as i64 - ext).max(0)..=(cx as i64 + ext).min(w as i64 - 1) {
                let d2 = ((x - cx as i64).pow(2) + (y - cy as i64).pow(2)) as f64;
                let f = (-d2 / (2.0 * r * r)).exp();
                for c in 0..3 {
                    let v = tex.get(x as usize, y as usize, c) as f64;
                    tex.set(x as usize, y as usize, c, (v * (1.0 + (gain[c] - 1.0) * f)).clamp(0.0, 1.0) as f32);
                }
            }
        }
    };
    let [moles, freckles, blotches] = counts;
    for _ in 0..moles {
        let (c, r, k) = (face[rng.gen_range(0..face.len())], rng.gen_range(1.2..2.5), rng.gen_range(0.35..0.6));
        spot(tex, c, r, [k, k * 0.85, k * 0.8]);
    }
    for _ in 0..freckles {
        let (c, r, k) = (face[rng.gen_range(0..face.len())], rng.gen_range(0.7..1.3), rng.gen_range(0.8..0.9));
        spot(tex, c, r, [k, k * 0.92, k * 0.88]);
    }
    for _ in 0..blotches {
        let (c, r, a) = (face[rng.gen_range(0..face.len())], rng.gen_range(8.0..20.0), rng.gen_range(0.5..1.0));
        spot(tex, c, r, [1.0 + 0.10 * a, 1.0 - 0.08 * a, 1.0 - 0.06 * a]);
    }
    format!("{moles} moles, {freckles} freckles, {blotches} redness blotches in the face region")
}

fn normal_sample(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller (deterministic, no extra dependency).
    let u1: f64 = rng.gen_range(1e-12..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Smooth local deformations the basis cannot represent ("out-of-span detail"):
/// `count` Gaussian bumps along the vertex normals, centred on random face vertices,
/// amplitude ±[0.6, 1.8] mm, radius [8, 20] mm, faded out by the face weight.
pub fn add_out_of_span_detail(
    positions: &mut [[f32; 3]],
    normals: &[[f32; 3]],
    face_weight: &[f32],
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<String> {
    let face: Vec<usize> = (0..positions.len()).filter(|&i| face_weight.get(i).copied().unwrap_or(0.0) > 0.5).collect();
    if face.is_empty() {
        return vec![];
    }
    let mut log = vec![];
    let orig: Vec<[f32; 3]> = positions.to_vec();
    for _ in 0..count {
        let c = orig[face[rng.gen_range(0..face.len())]];
        let amp = rng.gen_range(0.0006..0.0018) * if rng.gen::<bool>() { 1.0 } else { -1.0 };
        let r = rng.gen_range(0.008..0.020f64);
        for (i, p) in positions.iter_mut().enumerate() {
            let q = orig[i];
            let d2 = ((q[0] - c[0]).powi(2) + (q[1] - c[1]).powi(2) + (q[2] - c[2]).powi(2)) as f64;
            if d2 > 9.0 * r * r {
                continue;
            }
            let w =
                amp * (-d2 / (2.0 * r * r)).exp() * face_weight.get(i).copied().unwrap_or(0.0).clamp(0.0, 1.0) as f64;
            let n = normals.get(i).copied().unwrap_or([0.0; 3]);
            for a in 0..3 {
                p[a] += (w * n[a] as f64) as f32;
            }
        }
        log.push(format!(
            "bump {:+.2} mm r {:.0} mm at ({:.3}, {:.3}, {:.3})",
            amp * 1000.0,
            r * 1000.0,
            c[0],
            c[1],
            c[2]
        ));
    }
    log
}

impl Subject {
    /// A new identity from the default model's own source generator (MakeHuman macro
    /// and face targets, `hifihead_builder::HeadTemplate`), drawn from
    /// population seed `2^32 + seed` — a different population from the one the model
    /// was built from — with the sliders' spread widened [`SOURCE_SPREAD`] times
    /// beyond the model's population, subdivided to the model's mesh, plus 8
    /// out-of-span bumps; the albedo is the same generator's procedural skin
    /// (`hifihead_builder::albedo::ProceduralAlbedo`, population seed `2^32 + seed`,
    /// melanin from the Fitzpatrick type) plus detail ([`crate::look`]); the parts
    /// as in [`Subject::random_from_model`].
    pub fn source_identity(
        model: Arc<MorphableModel>,
        template: &hifihead_builder::HeadTemplate,
        seed: u64,
    ) -> Result<Subject> {
        let (coarse, _) = template.identity_spread((1u64 << 32) + seed, 0, SOURCE_SPREAD);
        let fine = template.subdivide_flat(&coarse);
        if fine.len() != 3 * model.vertex_count() {
            return Err(SynthError::InvalidSubject(format!(
                "source generator gives {} vertices, the model has {}",
                fine.len() / 3,
                model.vertex_count()
            )));
        }
        let shape: Vec<[f32; 3]> = fine.chunks_exact(3).map(|c| [c[0] as f32, c[1] as f32, c[2] as f32]).collect();
        let generator = ProceduralAlbedo::new(template, &model.mean, &model.regions, ALBEDO_SIZE)
            .map_err(|e| SynthError::InvalidSubject(format!("the procedural albedo generator: {e}")))?;
        let mut s = Self::model_subject(model, seed, Some(&generator))?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0B0B_5EED);
        let face_w: Vec<f32> = s
            .model
            .as_ref()
            .and_then(|m| m.regions.get(hifihead_morph::model::region::FACE).map(|m| m.weights.clone()))
            .unwrap_or_else(|| vec![1.0; shape.len()]);
        let mut shape = shape;
        let tris = s.mesh.triangles.clone();
        let normals = hifihead_core::mesh::vertex_normals(&shape, &tris);
        let bumps = add_out_of_span_detail(&mut shape, &normals, &face_w, 8, &mut rng);
        s.mesh.positions = shape;
        s.mesh.compute_normals();
        s.pivot = crate::trajectory::pivot_of(&s.mesh);
        s.notes.retain(|n| !n.starts_with("random identity") && !n.starts_with("out-of-span"));
        s.notes.insert(
            0,
            format!(
                "source identity {} of the default model's generator (population seed 2^32 + {seed}), sliders' spread {SOURCE_SPREAD}x the model population's (face sliders sigma 0.2 -> {:.2}; age, muscle, weight ranges {SOURCE_SPREAD}x as wide)",
                0,
                0.2 * SOURCE_SPREAD
            ),
        );
        s.notes.insert(1, format!("out-of-span detail: {}", bumps.join("; ")));
        s.dress()?;
        Ok(s)
    }

    /// The default "random" subject of `hifihead synth`: the model's own source
    /// generator when it is a MakeHuman-built model and the anny data (`anny_data`,
    /// e.g. `$HIFIHEAD_HOME/anny/data`) is installed; otherwise random coefficients of
    /// the model, with a note saying so. Never fetches anything.
    pub fn default_random(
        model: Arc<MorphableModel>,
        anny_data: Option<&std::path::Path>,
        seed: u64,
    ) -> Result<Subject> {
        let template = anny_data
            .filter(|d| d.join("mpfb2/3dobjs/base.obj").is_file() && model.source.kind() == "makehuman_synthetic")
            .and_then(|d| hifihead_builder::HeadTemplate::load(d).ok());
        if let Some(s) = template.as_ref().and_then(|t| Subject::source_identity(model.clone(), t, seed).ok()) {
            return Ok(s);
        }
        let mut s = Subject::random_from_model(model, seed)?;
        s.notes.push("the model's source generator is unavailable: random coefficients instead".into());
        Ok(s)
    }

    /// A random identity of `model`: shape coefficients ~ N(0, 0.8²) σ-units (clipped
    /// to ±2.5), 8 out-of-span bumps ([`add_out_of_span_detail`]); skin from the
    /// crate's own tone generator ([`crate::look::skin_tone`], never the model's
    /// albedo basis) with moles, freckles, blotches ([`add_out_of_span_albedo_with`]),
    /// lash line, brows and beard shadow ([`crate::look::paint_face_detail`]), a
    /// roughness map, and the parts of [`crate::look::model_parts`].
    pub fn random_from_model(model: Arc<MorphableModel>, seed: u64) -> Result<Subject> {
        let mut s = Self::model_subject(model, seed, None)?;
        s.dress()?;
        Ok(s)
    }

    /// A random identity of `model` with its skin (from `generator` when given, the
    /// crate's own otherwise) and parts; occlusion not yet computed.
    fn model_subject(model: Arc<MorphableModel>, seed: u64, generator: Option<&ProceduralAlbedo>) -> Result<Subject> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x005E_ED5B_1EC7_u64);
        let k = model.shape_components();
        let coeffs: Vec<f32> = (0..k).map(|_| (0.8 * normal_sample(&mut rng)).clamp(-2.5, 2.5) as f32).collect();
        let mut shape = model.shape(&coeffs);
        let face_w: Vec<f32> = model
            .regions
            .get(hifihead_morph::model::region::FACE)
            .map(|m| m.weights.clone())
            .unwrap_or_else(|| vec![1.0; shape.len()]);
        let normals = hifihead_core::mesh::vertex_normals(&shape, &model.topology.triangles);
        let mut notes = vec![format!(
            "random identity of model {:?}: {k} shape coefficients ~ N(0, 0.8²)σ, clipped ±2.5σ",
            model.name
        )];
        let bumps = add_out_of_span_detail(&mut shape, &normals, &face_w, 8, &mut rng);
        notes.push(format!("out-of-span detail: {}", bumps.join("; ")));
        let mesh = model.to_trimesh(&shape);
        let face: Vec<u32> = (0..shape.len() as u32).filter(|&i| face_w[i as usize] > 0.5).collect();
        let face = Some(face);
        let look = LookOptions::draw(seed);
        let lm = model.landmarks_3d(&shape, None);
        let mut arng = ChaCha8Rng::seed_from_u64(seed ^ 0x00A1_BED0_5EED);
        let (albedo, roughness) = if mesh.has_uvs() {
            let (mut tex, source) = match generator {
                Some(g) => {
                    let m = look.melanin(&mut arng);
                    (
                        g.sample((1u64 << 32) + seed, 0, Some(m)),
                        format!(
                            "the default model's procedural skin generator, population seed 2^32 + {seed} (outside the albedo basis' population), melanin {m:.2} for Fitzpatrick type {}",
                            look.fitzpatrick
                        ),
                    )
                }
                None => {
                    let tone = crate::look::skin_tone(&mut arng, Some(look.fitzpatrick));
                    let mut t = Image::new(ALBEDO_SIZE, ALBEDO_SIZE, 3, 0.0f32);
                    crate::look::paint_skin(&mut t, &mesh, &tone);
                    (t, format!("the synth crate's own skin tone generator, Fitzpatrick type {}", look.fitzpatrick))
                }
            };
            let spots =
                add_out_of_span_albedo_with(&mut tex, &mesh, &face_w, [look.moles, look.freckles, 4], &mut arng);
            let painted = crate::look::paint_face_detail(&mut tex, &mesh, &lm, &look, generator.is_none(), &mut arng);
            notes.push(format!(
                "albedo: {source} (never the model's albedo basis) plus out-of-span detail: {spots}; painted: {}",
                painted.join(", ")
            ));
            (SubjectAlbedo::Texture(tex), Some(crate::look::roughness_map(&mesh, &lm, look.beard_shadow, ALBEDO_SIZE)))
        } else {
            notes.push("albedo: the model has no UV layout; procedural per-vertex skin".into());
            let tone = crate::look::skin_tone(&mut arng, Some(look.fitzpatrick));
            (
                SubjectAlbedo::PerVertex(mesh.positions.iter().map(|p| crate::look::skin_colour(&tone, *p)).collect()),
                None,
            )
        };
        let (parts, part_notes) = crate::look::model_parts(&model, &shape, &look, seed);
        notes.extend(part_notes);
        for name in ["eyeBlinkLeft", "eyeBlinkRight", "jawOpen"] {
            if model.expression_index(name).is_none() {
                notes.push(format!("the model has no {name} blendshape: that effect is skipped"));
            }
        }
        let pivot = crate::trajectory::pivot_of(&mesh);
        Ok(Subject {
            kind: "model".into(),
            mesh,
            albedo,
            face,
            model: Some(model),
            notes,
            pivot,
            has_body: false,
            parts,
            roughness,
            occlusion: Vec::new(),
            look,
        })
    }

    /// Computes the ambient occlusion of the head and its parts, as placed
    /// ([`hifihead_render::preview::vertex_occlusion`], 32 directions, 384² maps; the
    /// teeth and tongue keep their fixed dimming).
    pub fn dress(&mut self) -> Result<()> {
        use hifihead_render::preview::{vertex_occlusion, PreviewMaterial, PreviewMesh};
        let mut meshes = vec![PreviewMesh { mesh: &self.mesh, material: PreviewMaterial::default() }];
        for p in &self.parts {
            meshes.push(PreviewMesh {
                mesh: &p.mesh,
                material: PreviewMaterial {
                    base_colour_texture: p.texture.as_ref(),
                    alpha: p.alpha,
                    ..Default::default()
                },
            });
        }
        let ao = vertex_occlusion(&meshes, 32, 384)?;
        let mut it = ao.into_iter();
        self.occlusion = it.next().unwrap_or_default();
        for (p, o) in self.parts.iter_mut().zip(it) {
            if !(p.name.starts_with("teeth") || p.name == "tongue") {
                p.occlusion = o;
            }
        }
        Ok(())
    }

    /// An external mesh with the default [`MeshFrameOptions`] (everything detected):
    /// see [`Subject::from_mesh_with`].
    pub fn from_mesh(mesh: TriMesh, texture: Option<Image<f32>>, seed: u64) -> Result<Subject> {
        Self::from_mesh_with(mesh, texture, seed, &MeshFrameOptions::default())
    }

    /// An external mesh, brought to the head frame keeping its metric size: rotated
    /// by a signed permutation of its axes (up and forward detected, or given) and
    /// scaled only by a power of ten (m, dm, cm, mm; detected from the head width,
    /// or given) — the rules are in [`crate::orient`]; a mesh whose units fit no
    /// power of ten is rescaled to a 0.15 m head width, with a note. Then the nose
    /// tip is moved 9 cm in front of the origin, which is the rotation pivot. The
    /// nose tip is the most +Z vertex of the upper half within the central quarter
    /// of the width. A bust (more than 0.15 m below the tip) keeps its own
    /// shoulders. Its own texture is used when given, a procedural skin otherwise.
    /// Open meshes (holes, no back of the head) are fine: the renderer draws both
    /// sides of every triangle. A mesh that cannot be oriented is refused with
    /// [`SynthError::Orientation`].
    pub fn from_mesh_with(
        mut mesh: TriMesh,
        texture: Option<Image<f32>>,
        seed: u64,
        frame: &MeshFrameOptions,
    ) -> Result<Subject> {
        mesh.validate().map_err(|source| SynthError::InvalidMesh { path: None, source })?;
        let (lo, hi) =
            mesh.bounds().ok_or_else(|| SynthError::InvalidSubject("subject mesh has no vertices".into()))?;
        let (up, forward, mut notes) = crate::orient::orientation(&mesh.positions, frame)?;
        if crate::orient::apply_orientation(&mut mesh.positions, up, forward) {
            notes.push(format!("rotated: file axis {up} → +Y, {forward} → +Z"));
        }
        let (lo2, hi2) = mesh.bounds().unwrap_or((lo, hi));
        let wx = hi2[0] - lo2[0];
        let (width, tip) = crate::orient::head_width_at_nose(&mesh.positions)
            .ok_or_else(|| SynthError::InvalidSubject("subject mesh: cannot find the nose tip".into()))?;
        let (s, unit_note) = crate::orient::choose_scale(width, frame.unit);
        notes.push(format!("mesh {wx:.4} units wide, head {width:.4} units wide at the nose"));
        notes.push(unit_note);
        let lo = lo2;
        // Origin 9 cm behind the nose tip.
        let t = [-tip[0] as f64 * s, -tip[1] as f64 * s, -tip[2] as f64 * s + 0.09];
        mesh.scale_translate(s as f32, [t[0] as f32, t[1] as f32, t[2] as f32]);
        mesh.compute_normals();
        let below = (tip[1] - lo[1]) as f64 * s;
        let has_body = below > 0.15;
        if has_body {
            notes.push(format!("the mesh reaches {below:.2} m below the nose: its own shoulders, no proxy"));
        }
        notes.push(
            "face region: not written (no face_mask.json); the evaluation uses its NoW-like crop, within 95 mm of the nose tip and in front of the ears"
                .into(),
        );
        notes.push("an external mesh has no landmark embedding or ARKit blendshapes: landmarks are null, blink and mouth-open are skipped".into());
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xA1BED0);
        let look = LookOptions::draw(seed);
        let albedo = match texture {
            Some(t) if mesh.has_uvs() => {
                notes.push(format!("albedo: the mesh's own texture ({}×{})", t.width(), t.height()));
                SubjectAlbedo::Texture(t)
            }
            _ => {
                notes.push(format!(
                    "albedo: procedural per-vertex skin, Fitzpatrick type {} (the mesh has no texture)",
                    look.fitzpatrick
                ));
                let tone = crate::look::skin_tone(&mut rng, Some(look.fitzpatrick));
                SubjectAlbedo::PerVertex(mesh.positions.iter().map(|p| crate::look::skin_colour(&tone, *p)).collect())
            }
        };
        notes.push("an external mesh gets no eyes, teeth or hair (they need the model's topology)".into());
        let mut s = Subject {
            kind: "mesh".into(),
            mesh,
            albedo,
            face: None,
            model: None,
            notes,
            pivot: [0.0, 0.0, 0.0],
            has_body,
            parts: Vec::new(),
            roughness: None,
            occlusion: Vec::new(),
            look,
        };
        s.dress()?;
        Ok(s)
    }
}

/// Reads a subject mesh with its base-colour texture when it has one (GLB/glTF
/// materials, OBJ `map_Kd`); the nodes are merged and the first textured node's
/// texture is used (linear RGB).
pub fn read_subject(path: &std::path::Path) -> Result<(TriMesh, Option<Image<f32>>)> {
    let scene = hifihead_export::read_scene(path)?;
    let mut mesh = scene.merged_mesh();
    mesh.validate().map_err(|source| SynthError::InvalidMesh { path: Some(path.to_path_buf()), source })?;
    mesh.compute_normals();
    let tex = scene.nodes.iter().find_map(|n| n.material.base_color_texture.clone()).map(|t| {
        if t.channels() == 3 {
            t
        } else {
            let (w, h) = t.dims();
            let c = t.channels();
            let data: Vec<f32> = (0..w * h).flat_map(|i| [0, 1, 2].map(|k| t.data()[i * c + k.min(c - 1)])).collect();
            Image::from_vec(w, h, 3, data).unwrap_or_else(|_| Image::new(w, h, 3, 0.5))
        }
    });
    // A texture beside the file (e.g. a GLB whose colour map ships as color.jpg).
    let tex = tex.or_else(|| {
        if !mesh.has_uvs() {
            return None;
        }
        let dir = path.parent()?;
        let stem = path.file_stem()?.to_string_lossy().into_owned();
        ["color", "albedo", "texture", "diffuse", stem.as_str()]
            .iter()
            .flat_map(|n| ["png", "jpg", "jpeg"].map(|e| dir.join(format!("{n}.{e}"))))
            .find(|p| p.is_file())
            .and_then(|p| hifihead_core::io::read_rgb_linear(p).ok())
            .map(|t| {
                // A loose texture beside a glTF file follows the OpenGL/three.js
                // convention (v = 0 at the bottom, `flipY`): flip it to ours.
                let (w, h) = t.dims();
                let mut f = t.clone();
                for y in 0..h {
                    for x in 0..w {
                        f.pixel_mut(x, y).copy_from_slice(t.pixel(x, h - 1 - y));
                    }
                }
                f
            })
    });
    Ok((mesh, tex))
}

/// A procedural skin tone (linear RGB per vertex) with smooth low-frequency
/// variation ([`crate::look::skin_tone`] with a free melanin draw).
pub fn procedural_skin(mesh: &TriMesh, rng: &mut ChaCha8Rng) -> Vec<[f32; 3]> {
    let tone = crate::look::skin_tone(rng, None);
    mesh.positions.iter().map(|p| crate::look::skin_colour(&tone, *p)).collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn out_of_span_albedo_marks_only_the_face_and_is_seeded() {
        let mesh = hifihead_render::shapes::head_like(40, 60);
        // The front of the head is the "face".
        let face: Vec<f32> = mesh.positions.iter().map(|p| if p[2] > 0.05 { 1.0 } else { 0.0 }).collect();
        let plain = Image::new(256, 256, 3, 0.5f32);
        let mut a = plain.clone();
        let mut b = plain.clone();
        add_out_of_span_albedo(&mut a, &mesh, &face, &mut ChaCha8Rng::seed_from_u64(3));
        add_out_of_span_albedo(&mut b, &mesh, &face, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(a.data(), b.data());
        let uv = hifihead_render::uv::rasterize_uv(&mesh, 256, 256, &hifihead_render::uv::UvOptions { dilate_px: 0 })
            .unwrap();
        let (mut changed, mut dark, mut outside) = (0, 0, 0);
        for y in 0..256 {
            for x in 0..256 {
                let d = (a.get(x, y, 1) - 0.5).abs();
                if d > 1e-3 {
                    changed += 1;
                    if a.get(x, y, 1) < 0.3 {
                        dark += 1;
                    }
                    // Spots are centred on face texels; their fall-off may reach a few
                    // texels past it, never the back of the head.
                    let t = uv.triangle.get(x, y, 0);
                    let far = mesh
                        .triangles
                        .get(t as usize)
                        .is_some_and(|tri| tri.iter().all(|&v| mesh.positions[v as usize][2] < -0.02));
                    if far {
                        outside += 1;
                    }
                }
            }
        }
        assert!(changed > 500 && dark > 10, "changed {changed}, dark (moles) {dark}");
        assert_eq!(outside, 0);
    }
}
