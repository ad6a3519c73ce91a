//! What the default model is built on, derived from the MakeHuman assets and
//! independent of the seed: the coarse head, its subdivision, packed UVs, the
//! source-identity generator and the accessory helpers ([`HeadTemplate`]), plus the
//! constants that fix them. `albedo`, `embedding`, `capacity` and `default_model` all
//! import this module; it imports none of them.

use std::collections::HashMap;
use std::path::Path;

use crate::augment::{soften_mask, ReplacementMasks};
use crate::makehuman::{extract_head, read_base_obj, read_label_map, read_mirror, AnnyPaths, BaseMesh, CoarseHead};
use crate::population::SourceGenerator;
use crate::subdivide::{catmull_clark, Subdivision};
use crate::uv_layout::{face_first_layout, LayoutOptions};
use hifihead_morph::{Result, Topology};

/// Width, in coarse edge-rings, of the soft border of the nose/mouth/eye replacement masks.
pub const REPLACEMENT_BLEND_RINGS: usize = 6;
/// The pinned asset package.
pub const ANNY_PACKAGE: &str = "anny==0.6.2";
/// How far the neck band reaches below the `head` label (decimetres).
pub const NECK_BAND_DM: f64 = 0.4;
/// Helper groups carried along with the head (accessory anchors).
pub const HELPERS: [(&str, &str); 6] = [
    ("helper-l-eye", "eye_left"),
    ("helper-r-eye", "eye_right"),
    ("helper-upper-teeth", "teeth_upper"),
    ("helper-lower-teeth", "teeth_lower"),
    ("helper-tongue", "tongue"),
    ("helper-hair", "scalp"),
];

/// Everything derived from the assets that does not depend on the seed.
#[derive(Debug)]
pub struct HeadTemplate {
    pub paths: AnnyPaths,
    pub base: BaseMesh,
    pub head: CoarseHead,
    pub subdivision: Subdivision,
    /// Fine UVs in the face-first layout ([`crate::uv_layout`]), glTF orientation (v = 0 at the top).
    pub uvs: Vec<[f32; 2]>,
    /// The same UV corners in the hm08 atlas (OBJ orientation), for texture look-ups.
    pub atlas_uvs: Vec<[f64; 2]>,
    pub generator: SourceGenerator,
    /// Helper name and its range in the generator's vertex list.
    pub helpers: Vec<(String, std::ops::Range<usize>, Vec<[u32; 4]>)>,
    /// Head-frame origin (decimetres, MakeHuman frame).
    pub origin_dm: [f64; 3],
    /// Whether fine triangles had to be flipped to face outwards.
    pub flipped: bool,
    /// The face mask (completion mask A) per fine vertex: the face chart of the layout.
    pub face: Vec<bool>,
}

impl HeadTemplate {
    /// Number of coarse head vertices.
    pub fn coarse_count(&self) -> usize {
        self.head.vertices.len()
    }
    /// Number of fine (model) vertices.
    pub fn fine_count(&self) -> usize {
        self.subdivision.op.rows
    }

    /// Loads and prepares the template from the anny data folder.
    pub fn load(anny_root: &Path) -> Result<Self> {
        let paths = AnnyPaths::new(anny_root);
        let base = read_base_obj(&paths.base_obj())?;
        let (mirror, side) = read_mirror(&paths.mirror(), base.positions.len())?;
        let labels = read_label_map(&paths.label_map(), &paths.label_yaml())?;
        let head = extract_head(&base, &labels, &mirror, &side, NECK_BAND_DM)?;
        // Origin: centroid of the template head, on the mid-sagittal plane.
        let pos = head.gather(&base.positions);
        let mut origin_dm = [0.0; 3];
        for p in &pos {
            for a in 0..3 {
                origin_dm[a] += p[a] / pos.len() as f64;
            }
        }
        origin_dm[0] = 0.0;
        let mut subdivision = catmull_clark(head.vertices.len(), &head.quads, &base.uvs, &head.quad_uvs);
        // Orientation: triangles must face outwards (+Z at the nose tip).
        let fine = subdivision.op.apply3(&pos);
        let tri = subdivision.triangles();
        let mut flux = 0.0;
        for t in &tri {
            let (a, b, c) = (fine[t[0] as usize], fine[t[1] as usize], fine[t[2] as usize]);
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
            let centre = [
                (a[0] + b[0] + c[0]) / 3.0 - origin_dm[0],
                (a[1] + b[1] + c[1]) / 3.0 - origin_dm[1],
                (a[2] + b[2] + c[2]) / 3.0 - origin_dm[2],
            ];
            flux += n[0] * centre[0] + n[1] * centre[1] + n[2] * centre[2];
        }
        let flipped = flux < 0.0;
        if flipped {
            for q in &mut subdivision.quads {
                q.swap(1, 3);
            }
            for q in &mut subdivision.quad_uvs {
                q.swap(1, 3);
            }
        }
        // The face-first UV layout (issue 11 point 0), from the atlas' flattening.
        let face = face_vertices(&paths, &subdivision, fine.len())?;
        let layout = face_first_layout(
            &subdivision.quads,
            &subdivision.quad_uvs,
            &subdivision.uvs,
            &fine,
            &face,
            &LayoutOptions::default(),
        );
        subdivision.quad_uvs = layout.quad_uvs;
        subdivision.uvs = layout.atlas_uvs.clone();
        let atlas_uvs = layout.atlas_uvs;
        let uvs = layout.uvs.iter().map(|p| [p[0] as f32, (1.0 - p[1]) as f32]).collect();
        // Generator vertices: head then helpers.
        let mut verts = head.vertices.clone();
        let mut helpers = Vec::new();
        for (group, name) in HELPERS {
            let gv = base.group_vertices(group);
            let start = verts.len();
            let local: HashMap<u32, u32> = gv.iter().enumerate().map(|(i, &g)| (g, i as u32)).collect();
            let gi = base.group_index(group);
            let quads: Vec<[u32; 4]> = base
                .faces
                .iter()
                .filter(|f| Some(f.group) == gi && f.v.len() == 4)
                .map(|f| [local[&f.v[0]], local[&f.v[1]], local[&f.v[2]], local[&f.v[3]]])
                .collect();
            verts.extend(gv);
            helpers.push((name.to_string(), start..verts.len(), quads));
        }
        let generator = SourceGenerator::load(&paths, &base.positions, &verts, head.vertices.len(), origin_dm)?;
        Ok(HeadTemplate {
            paths,
            base,
            head,
            subdivision,
            uvs,
            atlas_uvs,
            generator,
            helpers,
            origin_dm,
            flipped,
            face,
        })
    }

    /// Fine triangles and UV triangles (outward-facing).
    pub fn topology(&self) -> Topology {
        Topology {
            triangles: self.subdivision.triangles(),
            uvs: self.uvs.clone(),
            uv_triangles: self.subdivision.uv_triangles(),
        }
    }

    /// Identity `index` of population `seed`: the coarse head (flat, metres) and the
    /// helper positions.
    pub fn identity(&self, seed: u64, index: u64) -> (Vec<f64>, Vec<[f64; 3]>) {
        self.identity_spread(seed, index, 1.0)
    }

    /// [`Self::identity`] from a population widened by `spread`
    /// (`SourceGenerator::sample_params_spread`).
    pub fn identity_spread(&self, seed: u64, index: u64, spread: f64) -> (Vec<f64>, Vec<[f64; 3]>) {
        let p = self.generator.sample_params_spread(seed, index, spread);
        let x = self.generator.shape(&p);
        let n = self.coarse_count();
        let flat = x[..n].iter().flat_map(|p| p.iter().copied()).collect();
        (flat, x[n..].to_vec())
    }

    /// Subdivides a flat coarse vector (positions or offsets) to the fine mesh.
    pub fn subdivide_flat(&self, coarse: &[f64]) -> Vec<f64> {
        self.subdivision.op.apply_flat(coarse)
    }

    /// Coarse vertex neighbours (through quad edges).
    pub fn coarse_neighbours(&self) -> Vec<Vec<u32>> {
        let mut nb: Vec<Vec<u32>> = vec![Vec::new(); self.coarse_count()];
        for q in &self.head.quads {
            for i in 0..4 {
                let (a, b) = (q[i], q[(i + 1) % 4]);
                nb[a as usize].push(b);
                nb[b as usize].push(a);
            }
        }
        for l in &mut nb {
            l.sort_unstable();
            l.dedup();
        }
        nb
    }

    /// Smooth replacement masks (nose, mouth, eyes) on the coarse head, from the
    /// support of each family's targets, mirror-symmetrised.
    pub fn replacement_masks(&self) -> ReplacementMasks {
        let nb = self.coarse_neighbours();
        let n = self.coarse_count();
        let mk = |family: &str| {
            let s = self.generator.family_support(family);
            let s = &s[..n];
            let max = s.iter().copied().fold(0.0, f64::max);
            let core: Vec<bool> = (0..n)
                .map(|i| {
                    let m = self.head.mirror[i] as usize;
                    s[i].max(s[m]) > 0.2 * max
                })
                .collect();
            soften_mask(&core, &nb, REPLACEMENT_BLEND_RINGS)
        };
        ReplacementMasks { nose: mk("nose"), mouth: mk("mouth"), eyes: mk("eyes") }
    }
}

/// The face mask (completion mask A, `mpfb_face.jpg` > 0.5) at each fine vertex,
/// looked up at one of its atlas corners.
fn face_vertices(paths: &AnnyPaths, sub: &Subdivision, n: usize) -> Result<Vec<bool>> {
    let p = paths.texture_mask("face");
    let img = hifihead_core::io::read_gray8(&p)
        .map_err(|e| hifihead_morph::MorphError::Corrupt { path: p.clone(), reason: e.to_string() })?;
    let mut uv = vec![[0.0f64; 2]; n];
    for (q, t) in sub.quads.iter().zip(&sub.quad_uvs) {
        for i in 0..4 {
            uv[q[i] as usize] = sub.uvs[t[i] as usize];
        }
    }
    Ok(uv.iter().map(|p| crate::albedo::sample_gray(&img, p[0], p[1]) > 0.5).collect())
}
