//! The morphable model: topology, mean shape, shape and albedo bases, landmark
//! embedding, region masks, expression blendshapes and accessory anchors.
//!
//! # Conventions
//! * Positions are metres in the head frame of DESIGN §3: +Y up, +Z out of the
//!   face (the nose points to +Z), +X to the subject's left.
//! * The shape basis is a dense `3N × K` matrix stored **row-major** (`K` numbers
//!   of a row contiguous): row `3·i + a` is axis `a` (x, y, z) of vertex `i`, so
//!   one vertex's `3 × K` Jacobian block is one contiguous slice
//!   ([`ShapeBasis::vertex_rows`]). Columns have **unit Euclidean norm**; the
//!   per-component standard deviation (metres) is stored separately in `sigma`.
//! * Shape coefficients are in units of σ (a standard-normal prior):
//!   `x = μ + Σ_k u_k · σ_k · α_k` ([`MorphableModel::shape`]). Use
//!   [`MorphableModel::shape_unscaled`] for coefficients in metres along the unit
//!   columns (`x = μ + U β`, `β_k = σ_k α_k`).
//! * The albedo basis has the same layout over texels of a square UV map, 3 rows
//!   (R, G, B) per texel, values in [0, 1] in the colour encoding it names.
//! * UVs are wedge UVs like [`TriMesh`]: `uvs` with their own `uv_triangles`,
//!   v = 0 at the top row of the texture (glTF).

use std::ops::{Deref, Range};
use std::sync::Arc;

use hifihead_core::{Pose, TriMesh};
use serde::{Deserialize, Serialize};

use crate::error::{MorphError, Result};

/// The 52 ARKit blendshape names, in Apple's documented order.
pub const ARKIT_BLENDSHAPES: [&str; 52] = [
    "eyeBlinkLeft",
    "eyeLookDownLeft",
    "eyeLookInLeft",
    "eyeLookOutLeft",
    "eyeLookUpLeft",
    "eyeSquintLeft",
    "eyeWideLeft",
    "eyeBlinkRight",
    "eyeLookDownRight",
    "eyeLookInRight",
    "eyeLookOutRight",
    "eyeLookUpRight",
    "eyeSquintRight",
    "eyeWideRight",
    "jawForward",
    "jawLeft",
    "jawRight",
    "jawOpen",
    "mouthClose",
    "mouthFunnel",
    "mouthPucker",
    "mouthLeft",
    "mouthRight",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthFrownLeft",
    "mouthFrownRight",
    "mouthDimpleLeft",
    "mouthDimpleRight",
    "mouthStretchLeft",
    "mouthStretchRight",
    "mouthRollLower",
    "mouthRollUpper",
    "mouthShrugLower",
    "mouthShrugUpper",
    "mouthPressLeft",
    "mouthPressRight",
    "mouthLowerDownLeft",
    "mouthLowerDownRight",
    "mouthUpperUpLeft",
    "mouthUpperUpRight",
    "browDownLeft",
    "browDownRight",
    "browInnerUp",
    "browOuterUpLeft",
    "browOuterUpRight",
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "noseSneerLeft",
    "noseSneerRight",
    "tongueOut",
];

/// Names of the per-vertex region masks (see [`RegionMasks`]).
pub mod region {
    /// Face region A of head completion (DESIGN §7): kept from the fit.
    pub const FACE: &str = "face";
    /// Back-of-head region B: taken from the completion prior.
    pub const BACK_HEAD: &str = "back_head";
    /// Intermediate region C between A and B: blended.
    pub const INTERMEDIATE: &str = "intermediate";
    /// Overlap region D used to align the fitted face with the full head.
    pub const OVERLAP: &str = "overlap";
    /// Nose region of the augmentation (§5.3).
    pub const NOSE: &str = "nose";
    /// Mouth region of the augmentation (§5.3).
    pub const MOUTH: &str = "mouth";
    /// Eye region of the augmentation (§5.3).
    pub const EYES: &str = "eyes";
    /// All the names above, in the order `model info` lists them.
    pub const ALL: [&str; 7] = [FACE, BACK_HEAD, INTERMEDIATE, OVERLAP, NOSE, MOUTH, EYES];
}

/// Number of iBUG landmarks.
pub const LANDMARK_COUNT: usize = 68;
/// The jaw-contour landmarks 0–16 whose correspondence may slide with the pose.
pub const JAW_CONTOUR: Range<usize> = 0..17;

// ---------------------------------------------------------------------------
// Buffers: owned or memory-mapped
// ---------------------------------------------------------------------------

/// A read-only slice of plain numbers, either owned or borrowed from a
/// memory-mapped model file. Derefs to `[T]`; `From<Vec<T>>` builds an owned one,
/// [`Buffer::make_mut`] turns a mapped one into an owned copy for editing.
pub struct Buffer<T: bytemuck::Pod> {
    inner: BufInner<T>,
}

/// Bytes that a mapped [`Buffer`] borrows from (a memory map, or a byte vector).
pub(crate) type SharedBytes = Arc<dyn AsRef<[u8]> + Send + Sync>;

enum BufInner<T> {
    Owned(Vec<T>),
    Mapped { map: SharedBytes, range: Range<usize> },
}

impl<T: bytemuck::Pod> Buffer<T> {
    /// An owned buffer.
    pub fn owned(v: Vec<T>) -> Self {
        Buffer { inner: BufInner::Owned(v) }
    }

    /// A view of `map[range]`; `None` unless the range is in bounds, its length a
    /// multiple of `size_of::<T>()` and its start aligned for `T` (then callers copy).
    pub(crate) fn mapped(map: SharedBytes, range: Range<usize>) -> Option<Self> {
        let bytes = (*map).as_ref().get(range.clone())?;
        bytemuck::try_cast_slice::<u8, T>(bytes).ok()?;
        Some(Buffer { inner: BufInner::Mapped { map, range } })
    }

    /// Whether the data lives in a memory-mapped file.
    pub fn is_mapped(&self) -> bool {
        matches!(self.inner, BufInner::Mapped { .. })
    }

    /// A mutable slice, copying mapped data into an owned vector first.
    pub fn make_mut(&mut self) -> &mut Vec<T> {
        if let BufInner::Mapped { .. } = self.inner {
            let v = self.deref().to_vec();
            self.inner = BufInner::Owned(v);
        }
        match &mut self.inner {
            BufInner::Owned(v) => v,
            BufInner::Mapped { .. } => unreachable!("converted to owned above"),
        }
    }

    /// The data as an owned vector.
    pub fn into_vec(self) -> Vec<T> {
        match self.inner {
            BufInner::Owned(v) => v,
            BufInner::Mapped { .. } => self.deref().to_vec(),
        }
    }
}

impl<T: bytemuck::Pod> Deref for Buffer<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        match &self.inner {
            BufInner::Owned(v) => v,
            // Checked in `mapped`: in bounds, aligned and of whole elements.
            BufInner::Mapped { map, range } => bytemuck::cast_slice(&(**map).as_ref()[range.clone()]),
        }
    }
}

impl<T: bytemuck::Pod> From<Vec<T>> for Buffer<T> {
    fn from(v: Vec<T>) -> Self {
        Buffer::owned(v)
    }
}

impl<T: bytemuck::Pod> Default for Buffer<T> {
    fn default() -> Self {
        Buffer::owned(Vec::new())
    }
}

impl<T: bytemuck::Pod> Clone for Buffer<T> {
    fn clone(&self) -> Self {
        match &self.inner {
            BufInner::Owned(v) => Buffer::owned(v.clone()),
            BufInner::Mapped { map, range } => {
                Buffer { inner: BufInner::Mapped { map: map.clone(), range: range.clone() } }
            }
        }
    }
}

impl<T: bytemuck::Pod + PartialEq> PartialEq for Buffer<T> {
    fn eq(&self, other: &Self) -> bool {
        self.deref() == other.deref()
    }
}

impl<T: bytemuck::Pod> std::fmt::Debug for Buffer<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Buffer({} elements{})", self.len(), if self.is_mapped() { ", mapped" } else { "" })
    }
}

// ---------------------------------------------------------------------------
// Parts of the model
// ---------------------------------------------------------------------------

/// Where a model comes from. `model info` prints [`ModelSource::describe`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ModelSource {
    /// Built on this machine from the CC0 MakeHuman assets (synthetic identities,
    /// not scans of real people).
    MakeHumanSynthetic {
        /// The pinned package the assets came from, e.g. `anny==0.6.2`.
        package: String,
        /// Number of source identities before augmentation.
        identities: u32,
        /// Seed of the identity population.
        seed: u64,
        /// Whether the paper's augmentation (§5.3) was applied.
        augmented: bool,
    },
    /// Built from a user's registered scans (`model build --meshes`).
    Scans {
        /// Number of registered meshes.
        count: u32,
        /// Whether the paper's augmentation was applied.
        augmented: bool,
        /// Free text (the folder, the dataset name).
        description: String,
    },
    /// Imported from another model's files.
    Imported {
        /// `hifi3d` or `bfm2009`.
        format: String,
        /// File names that were imported (no directories).
        files: Vec<String>,
    },
}

impl ModelSource {
    /// One plain sentence saying where the model comes from.
    pub fn describe(&self) -> String {
        match self {
            ModelSource::MakeHumanSynthetic { package, identities, seed, augmented } => format!(
                "synthetic: built from MakeHuman assets ({package}), {identities} generated identities (seed {seed}){}, NOT from scans of real people",
                if *augmented { ", with the paper's augmentation" } else { "" }
            ),
            ModelSource::Scans { count, augmented, description } => format!(
                "scans: built from {count} registered meshes{}{}",
                if *augmented { " with the paper's augmentation" } else { "" },
                if description.is_empty() { String::new() } else { format!(" ({description})") }
            ),
            ModelSource::Imported { format, files } => {
                format!("imported: {format} model from {}", files.join(", "))
            }
        }
    }

    /// Short tag: `makehuman_synthetic`, `scans` or `imported`.
    pub fn kind(&self) -> &'static str {
        match self {
            ModelSource::MakeHumanSynthetic { .. } => "makehuman_synthetic",
            ModelSource::Scans { .. } => "scans",
            ModelSource::Imported { .. } => "imported",
        }
    }
}

/// A linear basis with unit-norm columns and per-component standard deviations.
/// `basis` is `rows × K`, row-major (see the module doc).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ShapeBasis {
    /// `rows × K`, row-major; columns of unit Euclidean norm.
    pub basis: Buffer<f32>,
    /// Standard deviation of each component (metres for shape), length `K`.
    pub sigma: Vec<f32>,
}

impl ShapeBasis {
    /// Number of components `K`.
    pub fn components(&self) -> usize {
        self.sigma.len()
    }

    /// Number of rows (`3N` for a shape basis), 0 when there are no components.
    pub fn rows(&self) -> usize {
        if self.sigma.is_empty() {
            0
        } else {
            self.basis.len() / self.sigma.len()
        }
    }

    /// The three rows (x, y, z) of vertex `i`: `3·K` numbers, row-major.
    pub fn vertex_rows(&self, i: usize) -> &[f32] {
        let k = self.components();
        &self.basis[3 * i * k..3 * (i + 1) * k]
    }

    /// From `K` component vectors (each `rows` long, e.g. PCA output rows) that are
    /// **already scaled** by their standard deviation: σ_k is each vector's norm and
    /// the stored column its normalised copy (a zero vector gets σ = 0).
    pub fn from_scaled_components(rows: usize, components: &[&[f32]]) -> Result<Self> {
        let k = components.len();
        let mut sigma = Vec::with_capacity(k);
        for (c, v) in components.iter().enumerate() {
            if v.len() != rows {
                return Err(MorphError::Invalid(format!("component {c} has {} rows, expected {rows}", v.len())));
            }
            sigma.push(v.iter().map(|&x| (x as f64) * (x as f64)).sum::<f64>().sqrt() as f32);
        }
        let mut basis = vec![0.0f32; rows * k];
        for (c, v) in components.iter().enumerate() {
            let inv = if sigma[c] > 0.0 { 1.0 / sigma[c] } else { 0.0 };
            for (r, &x) in v.iter().enumerate() {
                basis[r * k + c] = x * inv;
            }
        }
        Ok(ShapeBasis { basis: basis.into(), sigma })
    }

    /// From `K` unit-norm component vectors (each `rows` long) and their σ.
    pub fn from_unit_components(rows: usize, components: &[&[f32]], sigma: Vec<f32>) -> Result<Self> {
        if components.len() != sigma.len() {
            return Err(MorphError::Invalid(format!("{} components, {} sigmas", components.len(), sigma.len())));
        }
        let k = components.len();
        let mut basis = vec![0.0f32; rows * k];
        for (c, v) in components.iter().enumerate() {
            if v.len() != rows {
                return Err(MorphError::Invalid(format!("component {c} has {} rows, expected {rows}", v.len())));
            }
            for (r, &x) in v.iter().enumerate() {
                basis[r * k + c] = x;
            }
        }
        Ok(ShapeBasis { basis: basis.into(), sigma })
    }

    /// Component `c` as a vector of `rows` numbers (unit norm).
    pub fn column(&self, c: usize) -> Vec<f32> {
        let k = self.components();
        (0..self.rows()).map(|r| self.basis[r * k + c]).collect()
    }

    /// `out[r] += Σ_k basis[r,k] · scale_k · coeffs[k]` over the first
    /// `min(coeffs.len(), K)` components; `scale` = σ when `scaled`.
    fn accumulate(&self, coeffs: &[f32], scaled: bool, out: &mut [f32]) {
        let k = self.components();
        let m = coeffs.len().min(k);
        if m == 0 {
            return;
        }
        let w: Vec<f32> = (0..m).map(|c| if scaled { coeffs[c] * self.sigma[c] } else { coeffs[c] }).collect();
        for (r, o) in out.iter_mut().enumerate().take(self.rows()) {
            let row = &self.basis[r * k..r * k + m];
            let mut s = 0.0f32;
            for (a, b) in row.iter().zip(&w) {
                s += a * b;
            }
            *o += s;
        }
    }

    fn validate(&self, what: &str, rows: usize) -> Result<()> {
        if self.sigma.is_empty() {
            if !self.basis.is_empty() {
                return Err(MorphError::Invalid(format!("{what}: basis without sigma")));
            }
            return Ok(());
        }
        if self.basis.len() != rows * self.sigma.len() {
            return Err(MorphError::Invalid(format!(
                "{what}: basis has {} numbers, expected {rows} × {} = {}",
                self.basis.len(),
                self.sigma.len(),
                rows * self.sigma.len()
            )));
        }
        if self.sigma.iter().any(|s| !s.is_finite() || *s < 0.0) {
            return Err(MorphError::Invalid(format!("{what}: negative or non-finite sigma")));
        }
        if self.basis.iter().any(|v| !v.is_finite()) {
            return Err(MorphError::Invalid(format!("{what}: non-finite basis value")));
        }
        Ok(())
    }
}

/// Colour encoding of albedo values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ColourEncoding {
    /// Linear RGB in [0, 1] (DESIGN §3: shading and losses run in linear).
    Linear,
    /// sRGB-encoded values in [0, 1] (e.g. imported HiFi3D albedo, 0–255 / 255).
    Srgb,
}

/// A linear albedo model over a square UV map of `size × size` texels.
///
/// Texel `t = y·size + x` (row y from the top, v = 0 at the top). When `texels` is
/// `Some`, only those texels are modelled (mean and basis rows follow its order)
/// and the others are outside the model; when `None` every texel is, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct AlbedoModel {
    /// Side of the UV map (512 for the default model).
    pub size: u32,
    /// Modelled texels (sorted, unique) or `None` for all `size²`.
    pub texels: Option<Vec<u32>>,
    /// Mean albedo, 3 numbers (R, G, B) per modelled texel.
    pub mean: Buffer<f32>,
    /// Basis `3P × K`, row-major, unit-norm columns; σ in albedo units.
    pub basis: ShapeBasis,
    /// Colour encoding of `mean` and the basis.
    pub encoding: ColourEncoding,
    /// Whether the albedo population is procedural (synthetic), not measured.
    pub synthetic: bool,
    /// Free text on how it was made.
    pub description: String,
}

impl AlbedoModel {
    /// Number of modelled texels `P`.
    pub fn texel_count(&self) -> usize {
        self.mean.len() / 3
    }

    /// The albedo for coefficients in units of σ, as a dense `size²·3` row-major
    /// RGB image (texels outside the model are 0).
    pub fn image(&self, coeffs: &[f32]) -> Vec<f32> {
        let mut vals = self.mean.to_vec();
        self.basis.accumulate(coeffs, true, &mut vals);
        match &self.texels {
            None => vals,
            Some(t) => {
                let s = self.size as usize;
                let mut img = vec![0.0f32; s * s * 3];
                for (j, &ti) in t.iter().enumerate() {
                    let ti = ti as usize;
                    img[3 * ti..3 * ti + 3].copy_from_slice(&vals[3 * j..3 * j + 3]);
                }
                img
            }
        }
    }

    /// The albedo for coefficients in units of σ as a linear-RGB `size × size`
    /// image (sRGB models are decoded), clamped to [0, 1]; texels outside the
    /// model get the average modelled colour so that UV gutters do not bleed black.
    pub fn linear_image(&self, coeffs: &[f32]) -> hifihead_core::Image<f32> {
        let mut vals = self.mean.to_vec();
        self.basis.accumulate(coeffs, true, &mut vals);
        for v in &mut vals {
            *v = v.clamp(0.0, 1.0);
            if self.encoding == ColourEncoding::Srgb {
                *v = hifihead_core::colour::linear_from_srgb(*v);
            }
        }
        let s = self.size as usize;
        let p = vals.len() / 3;
        let data = match &self.texels {
            None => vals,
            Some(t) => {
                let mut avg = [0.0f64; 3];
                for j in 0..p {
                    for c in 0..3 {
                        avg[c] += vals[3 * j + c] as f64 / p.max(1) as f64;
                    }
                }
                let mut img: Vec<f32> = (0..s * s).flat_map(|_| avg.map(|x| x as f32)).collect();
                for (j, &ti) in t.iter().enumerate() {
                    let ti = ti as usize;
                    img[3 * ti..3 * ti + 3].copy_from_slice(&vals[3 * j..3 * j + 3]);
                }
                img
            }
        };
        hifihead_core::Image::from_vec(s, s, 3, data).unwrap_or_else(|_| hifihead_core::Image::new(s, s, 3, 0.5))
    }

    fn validate(&self) -> Result<()> {
        let s = self.size as u64;
        if self.size == 0 || self.size > 8192 {
            return Err(MorphError::Invalid(format!("albedo size {} out of range 1..=8192", self.size)));
        }
        let p = match &self.texels {
            None => (s * s) as usize,
            Some(t) => {
                if t.windows(2).any(|w| w[0] >= w[1]) {
                    return Err(MorphError::Invalid("albedo texels not sorted and unique".into()));
                }
                if t.last().is_some_and(|&x| x as u64 >= s * s) {
                    return Err(MorphError::Invalid("albedo texel index outside the map".into()));
                }
                t.len()
            }
        };
        if self.mean.len() != 3 * p {
            return Err(MorphError::Invalid(format!("albedo mean has {} numbers, expected 3 × {p}", self.mean.len())));
        }
        if self.mean.iter().any(|v| !v.is_finite()) {
            return Err(MorphError::Invalid("albedo mean: non-finite value".into()));
        }
        self.basis.validate("albedo basis", 3 * p)
    }
}

/// A point on the mesh surface: `Σ weights[j] · position[vertices[j]]`. A vertex
/// landmark has weights `[1, 0, 0]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurfacePoint {
    pub vertices: [u32; 3],
    pub weights: [f32; 3],
}

impl SurfacePoint {
    /// The point at vertex `v`.
    pub fn vertex(v: u32) -> Self {
        SurfacePoint { vertices: [v, v, v], weights: [1.0, 0.0, 0.0] }
    }

    /// Evaluates the point on `shape`. Indices are checked by `validate`.
    pub fn eval(&self, shape: &[[f32; 3]]) -> [f32; 3] {
        let mut p = [0.0f32; 3];
        for j in 0..3 {
            let q = shape[self.vertices[j] as usize];
            for a in 0..3 {
                p[a] += self.weights[j] * q[a];
            }
        }
        p
    }
}

/// How the landmark embedding was found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LandmarkProvenance {
    /// Picked by hand (a stand-in until the detector-based embedding exists).
    HandPicked,
    /// Found by rendering, detecting and voting (issue 4 item 5).
    DetectorVoted,
    /// Taken from an imported model's keypoints.
    Imported,
    /// No embedding (all points at vertex 0; do not use).
    None,
}

/// The 68-point iBUG landmark embedding.
#[derive(Clone, Debug, PartialEq)]
pub struct LandmarkEmbedding {
    /// 68 surface points; for the jaw contour (0–16) the frontal correspondence.
    pub points: Vec<SurfacePoint>,
    /// For each jaw-contour landmark 0–16, an ordered line of candidate vertices
    /// (inner to outer or any order) among which the silhouette point is chosen
    /// for a given pose; empty (or a 0-length line) where the point is fixed.
    pub jaw_candidates: Vec<Vec<u32>>,
    pub provenance: LandmarkProvenance,
}

impl Default for LandmarkEmbedding {
    fn default() -> Self {
        LandmarkEmbedding {
            points: vec![SurfacePoint::vertex(0); LANDMARK_COUNT],
            jaw_candidates: Vec::new(),
            provenance: LandmarkProvenance::None,
        }
    }
}

impl LandmarkEmbedding {
    /// Candidate lines for the jaw contour when a model has none (imported models):
    /// for each jaw landmark 0–16 except the chin (8), the vertices of `shape` in a
    /// horizontal slab `|y − y_l| ≤ slab_m` around its frontal point, on its side
    /// of the midline, from the face's front down to at most `depth_m` behind the
    /// point (keeping ears and the back of the head out), ordered by |x| and thinned
    /// to at most `max_len`. The silhouette point slides along these lines with the
    /// pose ([`MorphableModel::landmark_points`]): inwards on the side turning away
    /// from the camera, back towards the ear (by up to `depth_m`) on the other.
    pub fn horizontal_jaw_lines(&self, shape: &[[f32; 3]], slab_m: f32, depth_m: f32, max_len: usize) -> Vec<Vec<u32>> {
        (0..JAW_CONTOUR.end)
            .map(|l| {
                let Some(pt) = self.points.get(l) else { return Vec::new() };
                if l == 8 || pt.vertices.iter().any(|&v| v as usize >= shape.len()) {
                    return Vec::new();
                }
                let p = pt.eval(shape);
                let side = p[0].signum();
                let mut line: Vec<(f32, u32)> = shape
                    .iter()
                    .enumerate()
                    .filter(|(_, q)| (q[1] - p[1]).abs() <= slab_m && q[0] * side > 0.0 && q[2] >= p[2] - depth_m)
                    .map(|(i, q)| (q[0].abs(), i as u32))
                    .collect();
                line.sort_by(|a, b| a.0.total_cmp(&b.0));
                let step = line.len().div_ceil(max_len.max(1)).max(1);
                line.into_iter().step_by(step).map(|(_, v)| v).collect()
            })
            .collect()
    }
}

/// A per-vertex mask with weights in [0, 1] (1 = inside; soft edges allowed).
#[derive(Clone, Debug, PartialEq)]
pub struct VertexMask {
    pub name: String,
    pub weights: Vec<f32>,
}

/// A label map over the UV square: `labels[y·size + x]` indexes `names`
/// (255 = unlabelled).
#[derive(Clone, Debug, PartialEq)]
pub struct UvLabelMap {
    pub size: u32,
    pub labels: Vec<u8>,
    /// Region names; the 8 texture regions of §6.1 for a built model.
    pub names: Vec<String>,
}

/// Region masks: per-vertex masks (names in [`region`]) and the UV texture regions.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RegionMasks {
    pub vertex: Vec<VertexMask>,
    pub uv: Option<UvLabelMap>,
}

impl RegionMasks {
    /// The per-vertex mask called `name`.
    pub fn get(&self, name: &str) -> Option<&VertexMask> {
        self.vertex.iter().find(|m| m.name == name)
    }

    /// Vertices whose weight in mask `name` exceeds 0.5.
    pub fn vertices(&self, name: &str) -> Option<Vec<u32>> {
        let m = self.get(name)?;
        Some(m.weights.iter().enumerate().filter(|(_, &w)| w > 0.5).map(|(i, _)| i as u32).collect())
    }
}

/// One expression blendshape as sparse per-vertex offsets (metres, head frame).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Expression {
    pub name: String,
    /// Affected vertices (unique).
    pub indices: Vec<u32>,
    /// Offset of each affected vertex at weight 1.
    pub deltas: Vec<[f32; 3]>,
}

impl Expression {
    /// From a dense offset field, keeping vertices whose offset exceeds `eps` metres.
    pub fn from_dense(name: impl Into<String>, offsets: &[[f32; 3]], eps: f32) -> Self {
        let mut e = Expression { name: name.into(), ..Default::default() };
        for (i, d) in offsets.iter().enumerate() {
            if d.iter().any(|v| v.abs() > eps) {
                e.indices.push(i as u32);
                e.deltas.push(*d);
            }
        }
        e
    }
}

/// An eyeball anchor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Eyeball {
    /// Centre in the head frame of the mean shape (metres).
    pub centre: [f32; 3],
    /// Radius in metres.
    pub radius: f32,
}

/// A helper mesh carried by the model (teeth, tongue, scalp shell), in the head
/// frame of the mean shape.
#[derive(Clone, Debug, PartialEq)]
pub struct AccessoryMesh {
    /// `teeth_upper`, `teeth_lower`, `tongue`, `scalp`, ...
    pub name: String,
    pub mesh: TriMesh,
}

/// Accessory anchors for the rig.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Accessories {
    /// The subject's left eye (+X side).
    pub left_eye: Option<Eyeball>,
    /// The subject's right eye (−X side).
    pub right_eye: Option<Eyeball>,
    pub meshes: Vec<AccessoryMesh>,
}

impl Accessories {
    /// The helper mesh called `name`.
    pub fn mesh(&self, name: &str) -> Option<&AccessoryMesh> {
        self.meshes.iter().find(|m| m.name == name)
    }
}

/// Head mesh topology: triangles (counter-clockwise from outside) and wedge UVs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Topology {
    pub triangles: Vec<[u32; 3]>,
    /// UV coordinates (v = 0 at the top); empty when the model has none.
    pub uvs: Vec<[f32; 2]>,
    /// UV indices per triangle corner (same length as `triangles` when `uvs` is set).
    pub uv_triangles: Vec<[u32; 3]>,
}

// ---------------------------------------------------------------------------
// The model
// ---------------------------------------------------------------------------

/// A morphable head model. Build one with [`MorphableModel::new`] and set the
/// fields, then [`MorphableModel::validate`] (also run by `save` and `load`).
#[derive(Clone, Debug, PartialEq)]
pub struct MorphableModel {
    pub name: String,
    pub source: ModelSource,
    pub topology: Topology,
    /// Mean shape, one position per vertex (metres, head frame).
    pub mean: Buffer<[f32; 3]>,
    /// The shape basis used for fitting (augmented for a built model).
    pub shape: ShapeBasis,
    /// The non-augmented basis, for comparison (paper Fig. 6); `None` when absent.
    pub shape_plain: Option<ShapeBasis>,
    pub albedo: Option<AlbedoModel>,
    pub landmarks: LandmarkEmbedding,
    pub regions: RegionMasks,
    /// Expression blendshapes (the 52 ARKit ones for a built model).
    pub expressions: Vec<Expression>,
    pub accessories: Accessories,
    /// Free-form metadata: build parameters, seed, component counts, timings, units.
    pub metadata: serde_json::Value,
}

impl MorphableModel {
    /// A model with a mean shape and triangles and nothing else (no components, no
    /// UVs, an empty landmark embedding); set the other fields afterwards.
    pub fn new(name: impl Into<String>, source: ModelSource, mean: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>) -> Self {
        MorphableModel {
            name: name.into(),
            source,
            topology: Topology { triangles, ..Default::default() },
            mean: mean.into(),
            shape: ShapeBasis::default(),
            shape_plain: None,
            albedo: None,
            landmarks: LandmarkEmbedding::default(),
            regions: RegionMasks::default(),
            expressions: Vec::new(),
            accessories: Accessories::default(),
            metadata: serde_json::Value::Object(Default::default()),
        }
    }

    /// Number of vertices `N`.
    pub fn vertex_count(&self) -> usize {
        self.mean.len()
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.topology.triangles.len()
    }

    /// Number of shape components `K`.
    pub fn shape_components(&self) -> usize {
        self.shape.components()
    }

    /// Side of the UV maps (albedo, else the UV label map), if any.
    pub fn uv_size(&self) -> Option<u32> {
        self.albedo.as_ref().map(|a| a.size).or(self.regions.uv.as_ref().map(|u| u.size))
    }

    /// The shape for coefficients in units of σ: `μ + Σ_k u_k σ_k α_k`. Only the
    /// first `min(coeffs.len(), K)` components are used (fewer means the rest are 0).
    pub fn shape(&self, coeffs: &[f32]) -> Vec<[f32; 3]> {
        let mut out = self.mean.to_vec();
        self.shape_into(coeffs, true, &mut out);
        out
    }

    /// The shape for coefficients in metres along the unit columns: `μ + U β`.
    pub fn shape_unscaled(&self, coeffs: &[f32]) -> Vec<[f32; 3]> {
        let mut out = self.mean.to_vec();
        self.shape_into(coeffs, false, &mut out);
        out
    }

    /// Adds the basis part to `out` (which normally holds the mean), without
    /// allocating: `out += U diag(σ)α` (`scaled`) or `out += U β`.
    pub fn shape_into(&self, coeffs: &[f32], scaled: bool, out: &mut [[f32; 3]]) {
        let flat: &mut [f32] = bytemuck::cast_slice_mut(out);
        self.shape.accumulate(coeffs, scaled, flat);
    }

    /// One vertex of the shape for coefficients in units of σ (cheap: 3·K products),
    /// e.g. for landmarks inside an optimisation loop.
    pub fn shape_at(&self, vertex: usize, coeffs: &[f32]) -> [f32; 3] {
        let mut p = self.mean.get(vertex).copied().unwrap_or([0.0; 3]);
        let k = self.shape_components();
        if vertex >= self.vertex_count() || k == 0 {
            return p;
        }
        let rows = self.shape.vertex_rows(vertex);
        for c in 0..coeffs.len().min(k) {
            let w = coeffs[c] * self.shape.sigma[c];
            for a in 0..3 {
                p[a] += rows[a * k + c] * w;
            }
        }
        p
    }

    /// Index of the expression called `name`.
    pub fn expression_index(&self, name: &str) -> Option<usize> {
        self.expressions.iter().position(|e| e.name == name)
    }

    /// Adds expression `index` with `weight` to `shape` in place.
    pub fn add_expression(&self, shape: &mut [[f32; 3]], index: usize, weight: f32) {
        let Some(e) = self.expressions.get(index) else { return };
        for (&i, d) in e.indices.iter().zip(&e.deltas) {
            if let Some(p) = shape.get_mut(i as usize) {
                for a in 0..3 {
                    p[a] += weight * d[a];
                }
            }
        }
    }

    /// `shape` with the named expressions added (`(name, weight)` pairs).
    pub fn with_expression(&self, shape: &[[f32; 3]], weights: &[(&str, f32)]) -> Result<Vec<[f32; 3]>> {
        let mut out = shape.to_vec();
        for &(name, w) in weights {
            let i = self
                .expression_index(name)
                .ok_or_else(|| MorphError::UnknownName { kind: "expression", name: name.to_string() })?;
            self.add_expression(&mut out, i, w);
        }
        Ok(out)
    }

    /// A mesh of `shape` with the model's triangles, UVs and vertex normals.
    pub fn to_trimesh(&self, shape: &[[f32; 3]]) -> TriMesh {
        let mut m = TriMesh::new(shape.to_vec(), self.topology.triangles.clone());
        m.uvs = self.topology.uvs.clone();
        m.uv_triangles = self.topology.uv_triangles.clone();
        m.compute_normals();
        m
    }

    /// The 68 landmark surface points for a pose. With `camera_from_head`, each
    /// jaw-contour point that has candidates slides to the candidate that lies on
    /// the silhouette: the one with the smallest camera x on the subject's right
    /// side (head x < 0, the image's left) and the largest on the left side.
    /// Without a pose (or candidates) the stored frontal points are used.
    pub fn landmark_points(&self, shape: &[[f32; 3]], camera_from_head: Option<&Pose>) -> Vec<SurfacePoint> {
        let mut pts = self.landmarks.points.clone();
        let Some(pose) = camera_from_head else { return pts };
        let r = pose.rotation_matrix();
        for (l, line) in self.landmarks.jaw_candidates.iter().enumerate().take(JAW_CONTOUR.end) {
            if line.is_empty() || l >= pts.len() {
                continue;
            }
            let mean_x: f32 =
                line.iter().filter_map(|&v| shape.get(v as usize)).map(|p| p[0]).sum::<f32>() / line.len() as f32;
            let side = if mean_x < 0.0 { -1.0 } else { 1.0 };
            let mut best: Option<(f64, u32)> = None;
            for &v in line {
                let Some(p) = shape.get(v as usize) else { continue };
                let cx = r[(0, 0)] * p[0] as f64 + r[(0, 1)] * p[1] as f64 + r[(0, 2)] * p[2] as f64;
                let score = side * cx;
                if best.is_none_or(|(b, _)| score > b) {
                    best = Some((score, v));
                }
            }
            if let Some((_, v)) = best {
                pts[l] = SurfacePoint::vertex(v);
            }
        }
        pts
    }

    /// The 68 landmarks in the head frame for `shape` (see [`Self::landmark_points`]).
    pub fn landmarks_3d(&self, shape: &[[f32; 3]], camera_from_head: Option<&Pose>) -> Vec<[f32; 3]> {
        self.landmark_points(shape, camera_from_head).iter().map(|p| p.eval(shape)).collect()
    }

    /// Seeded standard-normal coefficients (`K` of them) times `sigma_scale`
    /// (ChaCha8 + Box–Muller: the same seed gives the same face on every machine).
    pub fn sample_coefficients(&self, seed: u64, sigma_scale: f32) -> Vec<f32> {
        standard_normals(seed, self.shape_components()).into_iter().map(|z| z * sigma_scale).collect()
    }

    /// Checks every length, index and value. `save` and `load` call it.
    pub fn validate(&self) -> Result<()> {
        let n = self.vertex_count();
        let n64 = n as u64;
        if n == 0 {
            return Err(MorphError::Invalid("no vertices".into()));
        }
        if self.mean.iter().flatten().any(|v| !v.is_finite()) {
            return Err(MorphError::Invalid("non-finite mean position".into()));
        }
        let t = &self.topology;
        if let Some(i) = t.triangles.iter().flatten().find(|&&i| i as u64 >= n64) {
            return Err(MorphError::Invalid(format!("triangle index {i} ≥ vertex count {n}")));
        }
        if !t.uvs.is_empty() || !t.uv_triangles.is_empty() {
            if t.uv_triangles.len() != t.triangles.len() {
                return Err(MorphError::Invalid(format!(
                    "{} UV triangles for {} triangles",
                    t.uv_triangles.len(),
                    t.triangles.len()
                )));
            }
            let m = t.uvs.len() as u64;
            if let Some(i) = t.uv_triangles.iter().flatten().find(|&&i| i as u64 >= m) {
                return Err(MorphError::Invalid(format!("UV index {i} ≥ UV count {m}")));
            }
            if t.uvs.iter().flatten().any(|v| !v.is_finite()) {
                return Err(MorphError::Invalid("non-finite UV".into()));
            }
        }
        self.shape.validate("shape basis", 3 * n)?;
        if let Some(p) = &self.shape_plain {
            p.validate("non-augmented shape basis", 3 * n)?;
        }
        if let Some(a) = &self.albedo {
            a.validate()?;
        }
        let lm = &self.landmarks;
        if lm.points.len() != LANDMARK_COUNT {
            return Err(MorphError::Invalid(format!("{} landmarks, expected {LANDMARK_COUNT}", lm.points.len())));
        }
        for (l, p) in lm.points.iter().enumerate() {
            if p.vertices.iter().any(|&v| v as u64 >= n64) || p.weights.iter().any(|w| !w.is_finite()) {
                return Err(MorphError::Invalid(format!("landmark {l}: vertex out of range or bad weight")));
            }
        }
        if lm.jaw_candidates.len() > JAW_CONTOUR.end {
            return Err(MorphError::Invalid(format!("{} jaw candidate lines, at most 17", lm.jaw_candidates.len())));
        }
        if lm.jaw_candidates.iter().flatten().any(|&v| v as u64 >= n64) {
            return Err(MorphError::Invalid("jaw candidate vertex out of range".into()));
        }
        for m in &self.regions.vertex {
            if m.weights.len() != n {
                return Err(MorphError::Invalid(format!(
                    "region '{}' has {} weights for {n} vertices",
                    m.name,
                    m.weights.len()
                )));
            }
            if m.weights.iter().any(|w| !w.is_finite()) {
                return Err(MorphError::Invalid(format!("region '{}': non-finite weight", m.name)));
            }
        }
        if let Some(u) = &self.regions.uv {
            if u.size == 0 || u.size > 8192 || u.labels.len() != (u.size as usize).pow(2) {
                return Err(MorphError::Invalid(format!(
                    "UV label map: {} labels for size {}",
                    u.labels.len(),
                    u.size
                )));
            }
            if u.labels.iter().any(|&l| l != 255 && l as usize >= u.names.len()) {
                return Err(MorphError::Invalid("UV label map: label without a name".into()));
            }
        }
        for e in &self.expressions {
            if e.indices.len() != e.deltas.len() {
                return Err(MorphError::Invalid(format!(
                    "expression '{}': {} indices, {} deltas",
                    e.name,
                    e.indices.len(),
                    e.deltas.len()
                )));
            }
            if e.indices.iter().any(|&v| v as u64 >= n64) {
                return Err(MorphError::Invalid(format!("expression '{}': vertex out of range", e.name)));
            }
            if e.deltas.iter().flatten().any(|v| !v.is_finite()) {
                return Err(MorphError::Invalid(format!("expression '{}': non-finite offset", e.name)));
            }
        }
        for eye in [self.accessories.left_eye, self.accessories.right_eye].into_iter().flatten() {
            if eye.centre.iter().any(|v| !v.is_finite()) || !(eye.radius.is_finite() && eye.radius > 0.0) {
                return Err(MorphError::Invalid("eyeball with a non-finite centre or a bad radius".into()));
            }
        }
        for a in &self.accessories.meshes {
            a.mesh.validate().map_err(|e| MorphError::Invalid(format!("accessory '{}': {e}", a.name)))?;
        }
        Ok(())
    }
}

impl MorphableModel {
    /// A small synthetic model with every part filled (an ellipsoidal "head" of
    /// 210 vertices, 5 shape components, a 16² albedo, landmarks with jaw lines,
    /// all regions, the 52 ARKit names, eyes and one accessory mesh), for tests of
    /// code that consumes models. Deterministic.
    pub fn toy() -> MorphableModel {
        let (rings, segs) = (14usize, 16usize);
        let (rx, ry, rz) = (0.075f32, 0.11f32, 0.09f32);
        let mut mean = vec![[0.0, ry, 0.0]];
        for i in 1..rings {
            let th = std::f32::consts::PI * i as f32 / rings as f32;
            for j in 0..segs {
                let ph = std::f32::consts::TAU * j as f32 / segs as f32;
                // φ = 0 points to +Z (the face), increasing towards +X (subject's left).
                mean.push([rx * th.sin() * ph.sin(), ry * th.cos(), rz * th.sin() * ph.cos()]);
            }
        }
        mean.push([0.0, -ry, 0.0]);
        let n = mean.len();
        let ring = |i: usize, j: usize| (1 + (i - 1) * segs + j % segs) as u32;
        let mut tri = Vec::new();
        let mut uvt = Vec::new();
        let mut uvs = Vec::new();
        // UVs: one per (ring, segment) corner with a seam column at j = segs.
        let uv_index = |i: usize, j: usize| (i * (segs + 1) + j) as u32;
        for i in 0..=rings {
            for j in 0..=segs {
                uvs.push([j as f32 / segs as f32, i as f32 / rings as f32]);
            }
        }
        for j in 0..segs {
            // Counter-clockwise seen from outside: top cap, bands, bottom cap.
            tri.push([0, ring(1, j), ring(1, j + 1)]);
            uvt.push([uv_index(0, j), uv_index(1, j), uv_index(1, j + 1)]);
            for i in 1..rings - 1 {
                let (a, b, c, d) = (ring(i, j), ring(i + 1, j), ring(i + 1, j + 1), ring(i, j + 1));
                tri.push([a, b, c]);
                tri.push([a, c, d]);
                let (ua, ub, uc, ud) = (uv_index(i, j), uv_index(i + 1, j), uv_index(i + 1, j + 1), uv_index(i, j + 1));
                uvt.push([ua, ub, uc]);
                uvt.push([ua, uc, ud]);
            }
            tri.push([ring(rings - 1, j), (n - 1) as u32, ring(rings - 1, j + 1)]);
            uvt.push([uv_index(rings - 1, j), uv_index(rings, j), uv_index(rings - 1, j + 1)]);
        }
        let src = ModelSource::MakeHumanSynthetic { package: "toy".into(), identities: 0, seed: 0, augmented: false };
        let mut m = MorphableModel::new("toy", src, mean.clone(), tri);
        m.topology.uvs = uvs;
        m.topology.uv_triangles = uvt;
        // Smooth shape fields: scale per axis, a nose bump, asymmetry.
        let fields: Vec<Vec<f32>> = (0..5)
            .map(|c| {
                let mut f = vec![0.0f32; 3 * n];
                for (i, p) in mean.iter().enumerate() {
                    let nose = (-((p[0] / 0.02).powi(2) + (p[1] / 0.02).powi(2))).exp() * (p[2] > 0.0) as i32 as f32;
                    let d = match c {
                        0 => [p[0], 0.0, 0.0],
                        1 => [0.0, p[1], 0.0],
                        2 => [0.0, 0.0, p[2]],
                        3 => [0.0, 0.0, nose * 0.1],
                        _ => [p[1] * 0.3, 0.0, p[0] * 0.3],
                    };
                    f[3 * i..3 * i + 3].copy_from_slice(&d);
                }
                let norm = f.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
                let target = [0.008, 0.006, 0.005, 0.003, 0.002][c];
                f.iter().map(|x| x / norm * target).collect()
            })
            .collect();
        let refs: Vec<&[f32]> = fields.iter().map(|f| f.as_slice()).collect();
        m.shape = ShapeBasis::from_scaled_components(3 * n, &refs).unwrap_or_default();
        m.shape_plain = ShapeBasis::from_scaled_components(3 * n, &refs[..3]).ok();
        let size = 16u32;
        let p = (size * size) as usize;
        let mean_rgb: Vec<f32> = (0..p).flat_map(|t| [0.6 + 0.001 * (t % 7) as f32, 0.45, 0.38]).collect();
        let alb: Vec<Vec<f32>> =
            (0..3).map(|c| (0..3 * p).map(|r| if r % 3 == c { 0.05 } else { 0.0 }).collect()).collect();
        let arefs: Vec<&[f32]> = alb.iter().map(|f| f.as_slice()).collect();
        m.albedo = Some(AlbedoModel {
            size,
            texels: None,
            mean: mean_rgb.into(),
            basis: ShapeBasis::from_scaled_components(3 * p, &arefs).unwrap_or_default(),
            encoding: ColourEncoding::Linear,
            synthetic: true,
            description: "toy".into(),
        });
        // Landmarks: spread over the front (z > 0) of the ellipsoid; jaw lines on ring 10.
        let front: Vec<u32> = (0..n as u32).filter(|&v| mean[v as usize][2] > 0.03).collect();
        m.landmarks.points = (0..LANDMARK_COUNT).map(|l| SurfacePoint::vertex(front[l % front.len()])).collect();
        m.landmarks.points[30] =
            SurfacePoint { vertices: [ring(7, 0), ring(7, 1), ring(8, 0)], weights: [0.5, 0.25, 0.25] };
        m.landmarks.jaw_candidates = (0..17usize)
            .map(|l| {
                let j = (segs * 3 / 4 + l * segs / 32) % segs;
                (9..12).map(|i| ring(i, j)).collect()
            })
            .collect();
        m.landmarks.provenance = LandmarkProvenance::HandPicked;
        for name in region::ALL {
            let weights = mean
                .iter()
                .map(|p| {
                    let inside = match name {
                        region::FACE => p[2] > 0.02,
                        region::BACK_HEAD => p[2] < -0.02,
                        region::INTERMEDIATE => p[2].abs() <= 0.02,
                        region::OVERLAP => p[2] > 0.0 && p[2] < 0.04,
                        region::NOSE => p[2] > 0.07 && p[1].abs() < 0.03,
                        region::MOUTH => p[2] > 0.05 && p[1] < -0.03 && p[1] > -0.07,
                        _ => p[2] > 0.05 && p[1] > 0.0 && p[1] < 0.04,
                    };
                    inside as i32 as f32
                })
                .collect();
            m.regions.vertex.push(VertexMask { name: name.into(), weights });
        }
        let names: Vec<String> =
            ["eyebrows", "eyes", "nose", "mouth", "cheeks", "forehead", "chin", "rest"].map(String::from).into();
        m.regions.uv = Some(UvLabelMap { size, labels: (0..p).map(|t| ((t / 32) % 8) as u8).collect(), names });
        m.expressions = ARKIT_BLENDSHAPES
            .iter()
            .enumerate()
            .map(|(e, name)| {
                let v = front[e % front.len()];
                Expression { name: (*name).into(), indices: vec![v], deltas: vec![[0.0, -0.002, 0.001]] }
            })
            .collect();
        m.accessories.left_eye = Some(Eyeball { centre: [0.03, 0.02, 0.06], radius: 0.012 });
        m.accessories.right_eye = Some(Eyeball { centre: [-0.03, 0.02, 0.06], radius: 0.012 });
        let teeth = TriMesh::new(
            vec![[0.0, -0.04, 0.06], [0.01, -0.04, 0.05], [-0.01, -0.04, 0.05], [0.0, -0.035, 0.055]],
            vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
        );
        m.accessories.meshes.push(AccessoryMesh { name: "teeth_upper".into(), mesh: teeth });
        m.metadata = serde_json::json!({"toy": true, "rings": rings, "segments": segs});
        m
    }
}

/// What to sample with [`MorphableModel::sample`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SampleOptions {
    /// Seed of the standard-normal coefficients.
    pub seed: u64,
    /// The mean face (all coefficients 0) instead of a random one.
    pub mean: bool,
    /// Scale of the coefficients in standard deviations (1 = a typical face).
    pub sigma: f32,
    /// Expressions to add, `(name, weight)`.
    pub expressions: Vec<(String, f32)>,
}

impl MorphableModel {
    /// A face to look at: seeded coefficients (or the mean) plus expressions, as a
    /// mesh with UVs and normals. Returns the mesh and the coefficients used.
    pub fn sample(&self, opts: &SampleOptions) -> Result<(TriMesh, Vec<f32>)> {
        let coeffs = if opts.mean {
            vec![0.0; self.shape_components()]
        } else {
            self.sample_coefficients(opts.seed, opts.sigma)
        };
        let shape = self.shape(&coeffs);
        let w: Vec<(&str, f32)> = opts.expressions.iter().map(|(n, w)| (n.as_str(), *w)).collect();
        let shape = self.with_expression(&shape, &w)?;
        Ok((self.to_trimesh(&shape), coeffs))
    }

    /// The albedo to go with [`Self::sample`] (linear RGB), or `None` without an
    /// albedo model: the mean for `opts.mean`, else coefficients from a seed stream
    /// separate from the shape's, scaled by `opts.sigma`.
    pub fn sample_albedo(&self, opts: &SampleOptions) -> Option<hifihead_core::Image<f32>> {
        let a = self.albedo.as_ref()?;
        let k = a.basis.components();
        let coeffs: Vec<f32> = if opts.mean {
            vec![0.0; k]
        } else {
            standard_normals(opts.seed ^ 0xA1BE_D0A1_BED0_0001, k).into_iter().map(|z| z * opts.sigma).collect()
        };
        Some(a.linear_image(&coeffs))
    }

    /// The summary that `hifihead model info --json` prints.
    pub fn info_json(&self) -> serde_json::Value {
        let eyes = |e: &Option<Eyeball>| e.map(|e| serde_json::json!({"centre": e.centre, "radius": e.radius}));
        serde_json::json!({
            "name": self.name,
            "source": self.source.describe(),
            "source_kind": self.source.kind(),
            "source_detail": self.source,
            "vertices": self.vertex_count(),
            "triangles": self.triangle_count(),
            "uvs": self.topology.uvs.len(),
            "shape_components": self.shape_components(),
            "shape_components_plain": self.shape_plain.as_ref().map(|p| p.components()),
            "shape_sigma_mm": {
                "first": self.shape.sigma.first().map(|s| s * 1000.0),
                "last": self.shape.sigma.last().map(|s| s * 1000.0),
            },
            "albedo_components": self.albedo.as_ref().map_or(0, |a| a.basis.components()),
            "albedo": self.albedo.as_ref().map(|a| serde_json::json!({
                "size": a.size,
                "texels": a.texel_count(),
                "encoding": a.encoding,
                "synthetic": a.synthetic,
                "description": a.description,
            })),
            "landmarks": self.landmarks.points.len(),
            "landmark_provenance": self.landmarks.provenance,
            "jaw_candidate_lines": self.landmarks.jaw_candidates.iter().filter(|l| !l.is_empty()).count(),
            "expressions": self.expressions.iter().map(|e| e.name.as_str()).collect::<Vec<_>>(),
            "regions": self.regions.vertex.iter().map(|m| m.name.as_str()).collect::<Vec<_>>(),
            "uv_regions": self.regions.uv.as_ref().map(|u| u.names.clone()).unwrap_or_default(),
            "uv_size": self.uv_size(),
            "accessories": {
                "left_eye": eyes(&self.accessories.left_eye),
                "right_eye": eyes(&self.accessories.right_eye),
                "meshes": self.accessories.meshes.iter().map(|m| serde_json::json!({
                    "name": m.name, "vertices": m.mesh.vertex_count(), "triangles": m.mesh.triangle_count()
                })).collect::<Vec<_>>(),
            },
            "metadata": self.metadata,
        })
    }

    /// A few human-readable lines for `model info` without `--json`.
    pub fn info_text(&self) -> String {
        let mut s = format!("{} — {}\n", self.name, self.source.describe());
        s += &format!(
            "  mesh: {} vertices, {} triangles, {} UVs\n",
            self.vertex_count(),
            self.triangle_count(),
            self.topology.uvs.len()
        );
        s += &format!(
            "  shape: {} components{}\n",
            self.shape_components(),
            self.shape_plain.as_ref().map(|p| format!(" ({} non-augmented)", p.components())).unwrap_or_default()
        );
        match &self.albedo {
            Some(a) => {
                s += &format!(
                    "  albedo: {} components at {}² ({}{})\n",
                    a.basis.components(),
                    a.size,
                    if a.synthetic { "synthetic, " } else { "" },
                    a.description
                )
            }
            None => s += "  albedo: none\n",
        }
        s += &format!(
            "  landmarks: {} ({:?}), {} sliding jaw lines\n",
            self.landmarks.points.len(),
            self.landmarks.provenance,
            self.landmarks.jaw_candidates.iter().filter(|l| !l.is_empty()).count()
        );
        s += &format!("  expressions: {}\n", self.expressions.len());
        let regions: Vec<&str> = self.regions.vertex.iter().map(|m| m.name.as_str()).collect();
        s += &format!("  regions: {}\n", if regions.is_empty() { "none".into() } else { regions.join(", ") });
        if let Some(u) = &self.regions.uv {
            s += &format!("  UV regions ({}²): {}\n", u.size, u.names.join(", "));
        }
        s
    }
}

/// `n` seeded standard-normal numbers (ChaCha8 stream, Box–Muller).
pub fn standard_normals(seed: u64, n: usize) -> Vec<f32> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n + 1);
    while out.len() < n {
        // u1 in (0, 1] so that ln(u1) is finite.
        let u1: f64 = 1.0 - rng.gen::<f64>();
        let u2: f64 = rng.gen::<f64>();
        let r = (-2.0 * u1.ln()).sqrt();
        let th = std::f64::consts::TAU * u2;
        out.push((r * th.cos()) as f32);
        out.push((r * th.sin()) as f32);
    }
    out.truncate(n);
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A tetrahedron-ish model with two components and one expression.
    pub(crate) fn tiny() -> MorphableModel {
        let mean = vec![[0.0, 0.0, 0.1], [0.1, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.0, 0.1, 0.0]];
        let mut m = MorphableModel::new(
            "tiny",
            ModelSource::Scans { count: 1, augmented: false, description: String::new() },
            mean,
            vec![[0, 1, 3], [0, 3, 2], [0, 2, 1]],
        );
        let c0: Vec<f32> = (0..12).map(|r| if r == 2 { 0.02 } else { 0.0 }).collect();
        let c1: Vec<f32> = (0..12).map(|r| if r == 3 { -0.01 } else { 0.0 }).collect();
        m.shape = ShapeBasis::from_scaled_components(12, &[&c0, &c1]).unwrap();
        m.expressions.push(Expression { name: "jawOpen".into(), indices: vec![0], deltas: vec![[0.0, -0.01, 0.0]] });
        m
    }

    #[test]
    fn shape_uses_sigma_units() {
        let m = tiny();
        m.validate().unwrap();
        assert_eq!(m.shape.sigma, vec![0.02, 0.01]);
        let s = m.shape(&[1.0, 2.0]);
        assert!((s[0][2] - 0.12).abs() < 1e-7);
        assert!((s[1][0] - (0.1 - 0.02)).abs() < 1e-7);
        let u = m.shape_unscaled(&[0.02]);
        assert!((u[0][2] - 0.12).abs() < 1e-7);
        assert_eq!(m.shape(&[]), m.mean.to_vec());
        let col = m.shape.column(0);
        assert_eq!(col[2], 1.0);
        assert_eq!(m.shape.vertex_rows(0), &[0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    }

    #[test]
    fn shape_at_matches_shape_and_model_is_shareable() {
        let m = MorphableModel::toy();
        let c = [0.5, -1.0, 2.0];
        let full = m.shape(&c);
        for v in [0, 17, 209] {
            let p = m.shape_at(v, &c);
            assert!((0..3).all(|a| (p[a] - full[v][a]).abs() < 1e-7));
        }
        fn shareable<T: Send + Sync>() {}
        shareable::<MorphableModel>();
    }

    #[test]
    fn expressions_and_mesh() {
        let m = tiny();
        let s = m.with_expression(&m.mean, &[("jawOpen", 0.5)]).unwrap();
        assert!((s[0][1] + 0.005).abs() < 1e-7);
        assert!(m.with_expression(&m.mean, &[("nope", 1.0)]).is_err());
        let t = m.to_trimesh(&s);
        assert_eq!(t.normals.len(), 4);
        t.validate().unwrap();
    }

    #[test]
    fn jaw_points_slide_to_the_silhouette() {
        let mut m = tiny();
        m.landmarks.jaw_candidates = vec![vec![]; 17];
        // Landmark 0 (subject's right): candidates 0 (x=0, z=0.1) and 2 (x=-0.1).
        m.landmarks.jaw_candidates[0] = vec![0, 2];
        m.landmarks.points[0] = SurfacePoint::vertex(0);
        let frontal = Pose::head_from_yaw_pitch_roll_deg(0.0, 0.0, 0.0, [0.0, 0.0, 0.5]);
        let pts = m.landmark_points(&m.mean, Some(&frontal));
        assert_eq!(pts[0], SurfacePoint::vertex(2));
        let l = m.landmarks_3d(&m.mean, None);
        assert_eq!(l.len(), 68);
        assert_eq!(l[0], [0.0, 0.0, 0.1]);
    }

    #[test]
    fn validation_catches_bad_models() {
        let mut m = tiny();
        m.topology.triangles[0][1] = 99;
        assert!(m.validate().is_err());
        let mut m = tiny();
        m.shape.sigma.push(1.0);
        assert!(m.validate().is_err());
        let mut m = tiny();
        m.landmarks.points.pop();
        assert!(m.validate().is_err());
        let mut m = tiny();
        m.expressions[0].indices[0] = 4;
        assert!(m.validate().is_err());
    }

    #[test]
    fn toy_is_valid_and_faces_outwards() {
        let m = MorphableModel::toy();
        m.validate().unwrap();
        let mesh = m.to_trimesh(&m.shape(&[1.0, -1.0, 2.0]));
        // The vertex at the front (+Z) has a normal pointing to +Z.
        let front =
            (0..mesh.positions.len()).max_by(|&a, &b| mesh.positions[a][2].total_cmp(&mesh.positions[b][2])).unwrap();
        assert!(mesh.normals[front][2] > 0.9, "{:?}", mesh.normals[front]);
        assert_eq!(m.expressions.len(), 52);
        assert!(m.landmarks_3d(&m.mean, None).iter().all(|p| p[2] > 0.0));
    }

    #[test]
    fn sample_and_info() {
        let m = MorphableModel::toy();
        let opts =
            SampleOptions { seed: 3, sigma: 2.0, expressions: vec![("jawOpen".into(), 1.0)], ..Default::default() };
        let (mesh, c) = m.sample(&opts).unwrap();
        assert_eq!(c, m.sample_coefficients(3, 2.0));
        assert_eq!(mesh.vertex_count(), m.vertex_count());
        let (mean, c0) = m.sample(&SampleOptions { mean: true, ..Default::default() }).unwrap();
        assert!(c0.iter().all(|&x| x == 0.0));
        assert_eq!(mean.positions, m.mean.to_vec());
        let bad = SampleOptions { expressions: vec![("smile".into(), 1.0)], ..Default::default() };
        assert!(m.sample(&bad).is_err());
        let info = m.info_json();
        for key in [
            "name",
            "source",
            "vertices",
            "triangles",
            "shape_components",
            "albedo_components",
            "landmarks",
            "expressions",
            "regions",
            "uv_size",
        ] {
            assert!(info.get(key).is_some(), "{key}");
        }
        assert_eq!(info["expressions"].as_array().unwrap().len(), 52);
        assert!(info["source"].as_str().unwrap().contains("MakeHuman"));
        assert!(m.info_text().contains("210 vertices"));
        let img = m.sample_albedo(&SampleOptions { seed: 1, sigma: 1.0, ..Default::default() }).unwrap();
        assert_eq!((img.width(), img.height(), img.channels()), (16, 16, 3));
    }

    #[test]
    fn normals_are_seeded_and_standard() {
        let a = standard_normals(7, 10_001);
        assert_eq!(a, standard_normals(7, 10_001));
        let mean = a.iter().map(|&x| x as f64).sum::<f64>() / a.len() as f64;
        let var = a.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / a.len() as f64;
        assert!(mean.abs() < 0.05 && (var - 1.0).abs() < 0.05, "{mean} {var}");
        assert_eq!(ARKIT_BLENDSHAPES.len(), 52);
    }
}
