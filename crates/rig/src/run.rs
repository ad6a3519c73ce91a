//! [`build_rig`]: completion, blendshape transfer, eyes, teeth — the avatar's parts.

use std::time::Instant;

use rayon::prelude::*;

use hifihead_core::{Camera, Image, Pose, TriMesh};
use hifihead_export::{AlphaMode, Material, MorphTarget, Node};
use hifihead_morph::MorphableModel;

use crate::complete::{complete_head, CompletionOptions, CompletionReport};
use crate::eyes::{self, EyeOptions, PlacedEye};
use crate::hair::{hair_from_photo, hair_mesh, hair_texture, HairEstimate, HairStyle};
use crate::mouth::{place_mouth, MouthOptions, MouthReport};
use crate::transfer::{transfer_with_contacts, TransferOptions};
use crate::{dense_deltas, Result, RigError};

/// Which hair to grow.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HairChoice {
    None,
    /// From the front photo (none when it shows no hair or there is no photo).
    Auto,
    Style(HairStyle),
}

impl HairChoice {
    /// `none`, `auto` or a style name.
    pub fn parse(s: &str) -> Option<HairChoice> {
        match s {
            "none" => Some(HairChoice::None),
            "auto" => Some(HairChoice::Auto),
            _ => HairStyle::parse(s).map(HairChoice::Style),
        }
    }
}

/// Options of [`build_rig`].
#[derive(Clone, Copy, Debug)]
pub struct RigOptions {
    pub hair: HairChoice,
    /// Seed of the hair cards.
    pub hair_seed: u64,
    /// Run head completion (off: the fitted head as it is).
    pub complete: bool,
    pub completion: CompletionOptions,
    pub transfer: TransferOptions,
    pub eyes: EyeOptions,
    pub mouth: MouthOptions,
}

impl Default for RigOptions {
    fn default() -> Self {
        RigOptions {
            hair: HairChoice::Auto,
            hair_seed: 0,
            complete: true,
            completion: CompletionOptions::default(),
            transfer: TransferOptions::default(),
            eyes: EyeOptions::default(),
            mouth: MouthOptions::default(),
        }
    }
}

/// A photo to read the iris colour from: the front view with its camera and pose.
#[derive(Clone, Copy, Debug)]
pub struct Photo<'a> {
    pub image: &'a Image<f32>,
    /// Depth registered to the image (metres, NaN invalid), when there is one.
    pub depth: Option<&'a Image<f32>>,
    pub camera: &'a Camera,
    pub camera_from_head: &'a Pose,
}

/// What [`build_rig`] did, for `report.json`.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RigReport {
    pub completion: Option<CompletionReport>,
    pub blendshapes: usize,
    /// Blendshapes transferred with contact pairs (the eyelids of the blinks).
    pub contacts: Vec<(String, usize)>,
    /// Vertices moved by the largest transferred blendshape.
    pub blendshape_vertices_max: usize,
    pub eyes: Vec<PlacedEye>,
    /// Linear RGB; `estimated` says whether it came from the photo.
    pub iris_colour: [f32; 3],
    pub iris_estimated: bool,
    pub mouth: MouthReport,
    /// The hairstyle grown (`None`: no hair), and what the photo said.
    pub hair: Option<HairStyle>,
    pub hair_estimate: Option<HairEstimate>,
    pub hair_colour: [f32; 3],
    pub timings_s: RigTimings,
}

#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct RigTimings {
    pub completion: f64,
    pub transfer: f64,
    pub eyes: f64,
    pub mouth: f64,
    pub hair: f64,
    pub total: f64,
}

/// The rigged avatar: the head with its blendshapes, and the accessory nodes.
#[derive(Clone, Debug)]
pub struct Rig {
    /// `head` (the model's topology and UVs; material `skin` without textures — the
    /// texture stage adds them), 52 morph targets.
    pub head: Node,
    /// `eye_left`, `eye_right`, `cornea_left`, `cornea_right`, `teeth_upper`,
    /// `teeth_lower`, `tongue` (those the model has), `hair` (when grown).
    pub parts: Vec<Node>,
    pub report: RigReport,
}

impl Rig {
    /// All nodes, head first.
    pub fn nodes(&self) -> Vec<Node> {
        self.node_refs().cloned().collect()
    }

    /// The head, then the parts, borrowed.
    pub fn node_refs(&self) -> impl Iterator<Item = &Node> {
        std::iter::once(&self.head).chain(&self.parts)
    }

    /// The head, then the parts, without copying them.
    pub fn into_nodes(self) -> Vec<Node> {
        let mut v = Vec::with_capacity(1 + self.parts.len());
        v.push(self.head);
        v.extend(self.parts);
        v
    }
}

fn secs(t: Instant) -> f64 {
    (t.elapsed().as_secs_f64() * 1000.0).round() / 1000.0
}

/// The change of `mesh`'s vertex normals (area-weighted, as
/// `hifihead_core::mesh::vertex_normals`) when the vertices of `e` move by its deltas:
/// only the vertices of triangles around a moved vertex change; the rest stay 0.
fn normal_deltas(mesh: &TriMesh, around: &[Vec<u32>], e: &hifihead_morph::Expression) -> Vec<[f32; 3]> {
    let n = mesh.positions.len();
    let mut moved = mesh.positions.clone();
    for (&i, d) in e.indices.iter().zip(&e.deltas) {
        if let Some(p) = moved.get_mut(i as usize) {
            *p = crate::add3(*p, *d);
        }
    }
    let mut out = vec![[0.0f32; 3]; n];
    let mut seen = vec![false; n];
    let mut affected = Vec::new();
    for &i in e.indices.iter().filter(|&&i| (i as usize) < n) {
        for &t in &around[i as usize] {
            for v in mesh.triangles[t as usize] {
                if !std::mem::replace(&mut seen[v as usize], true) {
                    affected.push(v);
                }
            }
        }
    }
    for v in affected {
        let mut acc = [0.0f64; 3];
        for &t in &around[v as usize] {
            let [a, b, c] = mesh.triangles[t as usize].map(|i| moved[i as usize]);
            let e1 = [(b[0] - a[0]) as f64, (b[1] - a[1]) as f64, (b[2] - a[2]) as f64];
            let e2 = [(c[0] - a[0]) as f64, (c[1] - a[1]) as f64, (c[2] - a[2]) as f64];
            acc[0] += e1[1] * e2[2] - e1[2] * e2[1];
            acc[1] += e1[2] * e2[0] - e1[0] * e2[2];
            acc[2] += e1[0] * e2[1] - e1[1] * e2[0];
        }
        let l = (acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]).sqrt();
        let n1 = if l > 0.0 { acc.map(|x| (x / l) as f32) } else { [0.0, 0.0, 1.0] };
        out[v as usize] = crate::sub3(n1, mesh.normals[v as usize]);
    }
    out
}

/// Rigs the fitted head `fitted` (model topology, head frame, metres).
pub fn build_rig(
    model: &MorphableModel,
    fitted: &[[f32; 3]],
    photo: Option<Photo<'_>>,
    opts: &RigOptions,
) -> Result<Rig> {
    let t_all = Instant::now();
    if fitted.len() != model.vertex_count() {
        return Err(RigError::Mismatch(format!(
            "rig: the head has {} vertices, the model {}",
            fitted.len(),
            model.vertex_count()
        )));
    }
    if model.expressions.is_empty() {
        return Err(RigError::Model { model: model.name.clone(), detail: "no expression blendshapes".into() });
    }
    let mut report = RigReport::default();

    let t = Instant::now();
    let head_vertices = if opts.complete {
        let (v, rep) = complete_head(model, fitted, &opts.completion)?;
        report.completion = Some(rep);
        v
    } else {
        fitted.to_vec()
    };
    report.timings_s.completion = secs(t);

    let t = Instant::now();
    let contacts = crate::transfer::eyelid_contacts(model);
    report.contacts = contacts.iter().map(|c| (c.expression.clone(), c.pairs.len())).collect();
    let exprs = transfer_with_contacts(
        &model.mean,
        &head_vertices,
        &model.topology.triangles,
        &model.expressions,
        &contacts,
        &opts.transfer,
    )?;
    report.blendshapes = exprs.len();
    report.blendshape_vertices_max = exprs.iter().map(|e| e.indices.len()).max().unwrap_or(0);
    report.timings_s.transfer = secs(t);

    let mesh = model.to_trimesh(&head_vertices);
    let n = mesh.positions.len();
    let mut around: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for &v in tri {
            around[v as usize].push(t as u32);
        }
    }
    let morph_targets: Vec<MorphTarget> = exprs
        .par_iter()
        .map(|e| MorphTarget {
            name: e.name.clone(),
            position_deltas: dense_deltas(e, n),
            normal_deltas: normal_deltas(&mesh, &around, e),
        })
        .collect();
    let head = Node {
        name: "head".into(),
        mesh,
        material: Material { name: "skin".into(), roughness: 0.55, ..Default::default() },
        morph_targets,
    };

    // Eyes.
    let t = Instant::now();
    let placed = eyes::place_eyes(model, &head_vertices, &exprs, &opts.eyes)?;
    let estimated: Vec<[f32; 3]> = photo
        .iter()
        .flat_map(|p| {
            placed.iter().filter_map(|e| eyes::iris_colour(e, &opts.eyes, p.image, p.camera, p.camera_from_head))
        })
        .collect();
    report.iris_estimated = !estimated.is_empty();
    report.iris_colour = if estimated.is_empty() {
        eyes::DEFAULT_IRIS
    } else {
        let k = estimated.len() as f32;
        let mut c = [0.0; 3];
        for e in &estimated {
            for a in 0..3 {
                c[a] += e[a] / k;
            }
        }
        c
    };
    let eye_tex = eyes::eye_texture(report.iris_colour, &opts.eyes);
    let mut parts = Vec::new();
    for e in &placed {
        parts.push(Node {
            name: format!("eye_{}", e.side),
            mesh: eyes::eyeball_mesh(e),
            material: Material {
                name: "eye".into(),
                roughness: 0.35,
                base_color_texture: Some(eye_tex.clone()),
                ..Default::default()
            },
            morph_targets: Vec::new(),
        });
    }
    for e in &placed {
        parts.push(Node {
            name: format!("cornea_{}", e.side),
            mesh: eyes::cornea_mesh(e, &opts.eyes),
            material: Material {
                name: "cornea".into(),
                base_color_factor: [1.0, 1.0, 1.0, 0.08],
                roughness: 0.03,
                alpha_mode: AlphaMode::Blend,
                ..Default::default()
            },
            morph_targets: Vec::new(),
        });
    }
    report.eyes = placed;
    report.timings_s.eyes = secs(t);

    // Teeth and tongue.
    let t = Instant::now();
    let (mouth_parts, mouth_report) = place_mouth(model, &head_vertices, &exprs, &opts.mouth)?;
    for p in mouth_parts {
        let (colour, roughness) =
            if p.name == "tongue" { ([0.55, 0.18, 0.17, 1.0], 0.45) } else { ([0.82, 0.78, 0.68, 1.0], 0.3) };
        parts.push(Node {
            name: p.name.clone(),
            mesh: p.mesh,
            material: Material { name: p.name.clone(), base_color_factor: colour, roughness, ..Default::default() },
            morph_targets: p
                .targets
                .into_iter()
                .map(|(name, d)| MorphTarget { name, position_deltas: d, normal_deltas: Vec::new() })
                .collect(),
        });
    }
    report.mouth = mouth_report;
    report.timings_s.mouth = secs(t);

    // Hair.
    let t = Instant::now();
    let estimate = match (opts.hair, photo) {
        (HairChoice::None, _) | (_, None) => None,
        (_, Some(p)) => Some(hair_from_photo(model, &head_vertices, p.image, p.depth, p.camera, p.camera_from_head)),
    };
    let style = match opts.hair {
        HairChoice::None => None,
        HairChoice::Style(s) => Some(s),
        HairChoice::Auto => estimate.as_ref().and_then(|e| e.style),
    };
    report.hair_colour = match &estimate {
        Some(e) if e.scalp_coverage >= 0.3 => e.colour,
        _ => crate::hair::DEFAULT_HAIR,
    };
    if let Some(style) = style {
        let mesh = hair_mesh(model, &head_vertices, style, opts.hair_seed);
        if mesh.triangle_count() > 0 {
            parts.push(Node {
                name: "hair".into(),
                mesh,
                material: Material {
                    name: format!("hair_{}", style.name()),
                    roughness: 0.45,
                    base_color_texture: Some(hair_texture(report.hair_colour, 128, 512, opts.hair_seed)),
                    alpha_mode: AlphaMode::Mask(0.35),
                    double_sided: true,
                    ..Default::default()
                },
                morph_targets: Vec::new(),
            });
            report.hair = Some(style);
        }
    }
    report.hair_estimate = estimate;
    report.timings_s.hair = secs(t);
    report.timings_s.total = secs(t_all);
    Ok(Rig { head, parts, report })
}
