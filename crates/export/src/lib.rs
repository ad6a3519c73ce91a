//! # hifihead-export
//!
//! Mesh and scene files for hifihead: glTF 2.0 (GLB and `.gltf`) written with
//! `gltf-json` and read with `gltf`, OBJ (+MTL) and PLY (ASCII and binary) read and
//! written with UVs and normals.
//!
//! * [`Scene`] — named [`Node`]s, each a [`TriMesh`] (wedge UVs, per-vertex normals)
//!   with a PBR [`Material`] (base-colour and normal textures as `Image<f32>`) and
//!   [`MorphTarget`]s (position/normal deltas indexed like `TriMesh::positions`).
//! * [`glb`] — [`glb::write_glb`] / [`glb::read_gltf`]: the writer splits UV seams
//!   ([`TriMesh::split_uv_seams`]), computes tangents ([`tangent`]), embeds PNG
//!   textures and stores morph-target names in `mesh.extras.targetNames`. The reader
//!   returns meshes in world space (node transforms applied).
//! * [`obj`] — OBJ/MTL. OBJ's `vt` has v = 0 at the bottom; ours has v = 0 at the top
//!   row (glTF), so both reader and writer flip v.
//! * [`ply`] — PLY 1.0 ascii / binary little- and big-endian (read), ascii and binary
//!   little-endian (write); per-vertex `u v` or per-face `texcoord` lists, v flipped
//!   like OBJ.
//! * [`read_mesh`] / [`write_mesh`] / [`read_scene`] / [`write_scene`] dispatch on the
//!   extension (`.obj`, `.ply`, `.glb`, `.gltf`).
//!
//! Every reader returns a typed [`ExportError`] naming the file on bad input and never
//! panics; every writer writes to a temporary name and renames.
//!
//! ```no_run
//! use hifihead_core::TriMesh;
//! use hifihead_export::{write_mesh, read_mesh, Scene, Node};
//! let mut m = TriMesh::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]);
//! m.compute_normals();
//! write_mesh("tri.ply", &m)?;
//! let back = read_mesh("tri.ply")?;
//! let scene = Scene { nodes: vec![Node::new("head", back)], ..Default::default() };
//! hifihead_export::glb::write_glb("tri.glb", &scene)?;
//! # Ok::<(), hifihead_export::ExportError>(())
//! ```

pub mod error;
pub mod glb;
pub mod obj;
pub mod ply;
pub mod tangent;
mod util;

use std::path::Path;

pub use error::{ExportError, Result};
use hifihead_core::{Image, TriMesh};

/// Largest mesh or scene file we read (bytes).
pub const MAX_FILE_BYTES: u64 = 2 << 30;
/// Largest vertex or triangle count we accept.
pub const MAX_ELEMENTS: u64 = 50_000_000;

/// A PBR metallic-roughness material.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    /// Linear RGBA multiplier of the base colour.
    pub base_color_factor: [f32; 4],
    pub metallic: f32,
    pub roughness: f32,
    /// Base colour (albedo), linear values in [0, 1], 3 or 4 channels (alpha linear).
    /// Stored as an sRGB PNG.
    pub base_color_texture: Option<Image<f32>>,
    /// Tangent-space normal map, 3 channels, the stored values in [0, 1] (byte / 255,
    /// no sRGB curve): n = 2·value − 1, +X along +u, +Y towards the top of the image.
    pub normal_texture: Option<Image<f32>>,
    pub double_sided: bool,
    /// How the base colour's alpha is used (glTF `alphaMode`).
    pub alpha_mode: AlphaMode,
}

/// glTF's `alphaMode`: opaque, cut out below a threshold (hair cards), or blended
/// (the cornea).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum AlphaMode {
    #[default]
    Opaque,
    /// Alpha below the cutoff is transparent, above opaque.
    Mask(f32),
    Blend,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            name: "default".into(),
            base_color_factor: [1.0, 1.0, 1.0, 1.0],
            metallic: 0.0,
            roughness: 0.6,
            base_color_texture: None,
            normal_texture: None,
            double_sided: false,
            alpha_mode: AlphaMode::Opaque,
        }
    }
}

/// A morph target (blendshape): per-vertex deltas added with a weight.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct MorphTarget {
    pub name: String,
    /// Position deltas, one per vertex of the node's mesh (metres).
    pub position_deltas: Vec<[f32; 3]>,
    /// Normal deltas, one per vertex, or empty.
    pub normal_deltas: Vec<[f32; 3]>,
}

/// A named mesh with its material and morph targets.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Node {
    pub name: String,
    pub mesh: TriMesh,
    pub material: Material,
    pub morph_targets: Vec<MorphTarget>,
}

impl Node {
    /// A node with the default material and no morph targets.
    pub fn new(name: impl Into<String>, mesh: TriMesh) -> Self {
        Node { name: name.into(), mesh, ..Default::default() }
    }
}

/// A scene: named nodes, each with one mesh, in the head frame, and animations of
/// their morph-target weights.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Scene {
    pub nodes: Vec<Node>,
    pub animations: Vec<Animation>,
}

/// A glTF animation of morph-target weights (linear interpolation).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Animation {
    pub name: String,
    pub channels: Vec<WeightsChannel>,
}

/// The weights of one node's morph targets over time.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct WeightsChannel {
    /// The animated node (by name; it must have morph targets).
    pub node: String,
    /// Key times in seconds, increasing.
    pub times_s: Vec<f32>,
    /// `times_s.len() × targets` weights, key-major.
    pub weights: Vec<f32>,
}

impl Scene {
    /// The node called `name`.
    pub fn node(&self, name: &str) -> Option<&Node> {
        self.nodes.iter().find(|n| n.name == name)
    }

    /// All node meshes concatenated into one (normals and UVs kept when every node has
    /// them).
    pub fn merged_mesh(&self) -> TriMesh {
        let mut out = TriMesh::default();
        let all_normals = self.nodes.iter().all(|n| !n.mesh.normals.is_empty());
        let all_uvs = self.nodes.iter().all(|n| n.mesh.has_uvs());
        for n in &self.nodes {
            let m = &n.mesh;
            let base = out.positions.len() as u32;
            let ubase = out.uvs.len() as u32;
            out.positions.extend_from_slice(&m.positions);
            out.triangles.extend(m.triangles.iter().map(|t| [t[0] + base, t[1] + base, t[2] + base]));
            if all_normals {
                out.normals.extend_from_slice(&m.normals);
            }
            if all_uvs {
                out.uvs.extend_from_slice(&m.uvs);
                out.uv_triangles.extend(m.uv_triangles.iter().map(|t| [t[0] + ubase, t[1] + ubase, t[2] + ubase]));
            }
        }
        out
    }
}

/// The file kinds [`read_mesh`] and friends understand.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    Obj,
    Ply,
    Glb,
    Gltf,
}

impl MeshFormat {
    /// The format of `path` by its extension (case-insensitive).
    pub fn from_path(path: &Path) -> Result<MeshFormat> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        match ext.as_str() {
            "obj" => Ok(MeshFormat::Obj),
            "ply" => Ok(MeshFormat::Ply),
            "glb" => Ok(MeshFormat::Glb),
            "gltf" => Ok(MeshFormat::Gltf),
            _ => Err(ExportError::Unsupported {
                path: path.to_path_buf(),
                what: format!("mesh file extension {ext:?} (use .obj, .ply, .glb or .gltf)"),
            }),
        }
    }
}

/// Reads a mesh from OBJ, PLY, GLB or glTF (all nodes merged, in world space).
pub fn read_mesh(path: impl AsRef<Path>) -> Result<TriMesh> {
    let path = path.as_ref();
    match MeshFormat::from_path(path)? {
        MeshFormat::Obj => Ok(obj::read_obj(path)?.mesh),
        MeshFormat::Ply => ply::read_ply(path),
        MeshFormat::Glb | MeshFormat::Gltf => Ok(glb::read_gltf(path)?.merged_mesh()),
    }
}

/// Writes a mesh as OBJ (no material), binary PLY, GLB or glTF (one node "mesh").
pub fn write_mesh(path: impl AsRef<Path>, mesh: &TriMesh) -> Result<()> {
    let path = path.as_ref();
    match MeshFormat::from_path(path)? {
        MeshFormat::Obj => obj::write_obj(path, mesh, None),
        MeshFormat::Ply => ply::write_ply(path, mesh, ply::PlyFormat::BinaryLittleEndian),
        MeshFormat::Glb | MeshFormat::Gltf => {
            write_scene(path, &Scene { nodes: vec![Node::new("mesh", mesh.clone())], ..Default::default() })
        }
    }
}

/// Reads a scene: GLB/glTF as is; OBJ as one node whose material comes from the MTL
/// (`Kd`, `map_Kd`, `norm`/`map_Bump` textures loaded when present); PLY as one node.
pub fn read_scene(path: impl AsRef<Path>) -> Result<Scene> {
    let path = path.as_ref();
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "mesh".into());
    match MeshFormat::from_path(path)? {
        MeshFormat::Glb | MeshFormat::Gltf => glb::read_gltf(path),
        MeshFormat::Ply => Ok(Scene { nodes: vec![Node::new(name, ply::read_ply(path)?)], ..Default::default() }),
        MeshFormat::Obj => {
            let f = obj::read_obj(path)?;
            let mut node = Node::new(name, f.mesh);
            if let Some(m) = f.materials.first() {
                node.material = m.to_material()?;
            }
            Ok(Scene { nodes: vec![node], ..Default::default() })
        }
    }
}

/// Writes a scene as GLB or glTF (embedded buffers); OBJ/PLY get the merged mesh.
pub fn write_scene(path: impl AsRef<Path>, scene: &Scene) -> Result<()> {
    let path = path.as_ref();
    match MeshFormat::from_path(path)? {
        MeshFormat::Glb => glb::write_glb(path, scene),
        MeshFormat::Gltf => glb::write_gltf_embedded(path, scene),
        MeshFormat::Obj => obj::write_obj(path, &scene.merged_mesh(), None),
        MeshFormat::Ply => ply::write_ply(path, &scene.merged_mesh(), ply::PlyFormat::BinaryLittleEndian),
    }
}
