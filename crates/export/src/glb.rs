//! glTF 2.0: GLB (and `.gltf` with embedded base64 buffers) writer on `gltf-json`,
//! reader on `gltf`.
//!
//! **Writer.** One buffer; per node one mesh with one triangle primitive: `POSITION`
//! (with min/max), `NORMAL` (computed when absent, normalised), `TEXCOORD_0` when the
//! mesh has UVs, `TANGENT` (see [`crate::tangent`]) when it also has a normal map, `u32`
//! indices; UV seams are
//! split with [`TriMesh::split_uv_seams`] and morph-target deltas follow the split.
//! Morph targets carry `POSITION` (and `NORMAL` when every target of the node has normal
//! deltas) and their names in `mesh.extras.targetNames`; `mesh.weights` are zeros. The
//! material is PBR metallic-roughness with the base colour as an sRGB PNG and the normal
//! map as a PNG of the stored values, embedded in the buffer. Output is deterministic.
//!
//! **Reader.** GLB or `.gltf` (buffers and images from the GLB chunk, `data:` URIs or
//! relative files beside it). Walks the default scene (else every scene) applying node
//! transforms, so meshes come back in world space (normals by the inverse transpose,
//! winding kept counter-clockwise under mirroring). Each triangle primitive becomes one
//! [`Node`] named after its node (`name#k` for the k-th primitive, k ≥ 1), with
//! per-vertex UVs, its material (base colour decoded to linear, normal map as stored
//! values / 255) and morph targets (names from `mesh.extras.targetNames`). Accessors
//! are read by our own bounds-checked code (any component type, normalised integers,
//! byte strides, sparse storage), so malformed files give errors, not panics.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use gltf_json as json;
use hifihead_core::{Image, TriMesh};
use json::validation::{Checked::Valid, USize64};

use crate::error::{ExportError, Result};
use crate::util::{base64_decode, base64_encode, read_limited, write_atomic};
use crate::{AlphaMode, Animation, Material, MorphTarget, Node, Scene, WeightsChannel, MAX_ELEMENTS};

/// Largest texture side we decode or write (DESIGN §10).
pub const MAX_IMAGE_SIDE: u32 = 8192;

// ---------------------------------------------------------------------------------
// Writer
// ---------------------------------------------------------------------------------

struct Builder {
    root: json::Root,
    bin: Vec<u8>,
    sampler: Option<json::Index<json::texture::Sampler>>,
}

fn f32_bytes(v: &[[f32; 3]]) -> Vec<u8> {
    v.iter().flatten().flat_map(|x| x.to_le_bytes()).collect()
}

fn bounds(v: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in v {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if v.is_empty() {
        ([0.0; 3], [0.0; 3])
    } else {
        (lo, hi)
    }
}

fn unit(n: [f32; 3]) -> [f32; 3] {
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if l > 1e-12 && l.is_finite() {
        [n[0] / l, n[1] / l, n[2] / l]
    } else {
        [0.0, 0.0, 1.0]
    }
}

impl Builder {
    fn new() -> Self {
        let root = json::Root {
            asset: json::Asset { generator: Some("hifihead".into()), ..Default::default() },
            ..Default::default()
        };
        Builder { root, bin: Vec::new(), sampler: None }
    }

    fn view(&mut self, bytes: &[u8], target: Option<json::buffer::Target>) -> json::Index<json::buffer::View> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64(bytes.len() as u64),
            byte_offset: Some(USize64(offset as u64)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: Default::default(),
        })
    }

    fn accessor(
        &mut self,
        bytes: &[u8],
        count: usize,
        component: json::accessor::ComponentType,
        ty: json::accessor::Type,
        target: json::buffer::Target,
        min_max: Option<([f32; 3], [f32; 3])>,
    ) -> json::Index<json::Accessor> {
        let bounds = min_max.map(|(lo, hi)| (json::Value::from(lo.to_vec()), json::Value::from(hi.to_vec())));
        self.accessor_on(bytes, count, component, ty, Some(target), bounds)
    }

    /// An accessor on a view without a buffer target (animation data), with JSON bounds.
    fn accessor_untargeted(
        &mut self,
        bytes: &[u8],
        count: usize,
        component: json::accessor::ComponentType,
        ty: json::accessor::Type,
        min_max: Option<(json::Value, json::Value)>,
    ) -> json::Index<json::Accessor> {
        self.accessor_on(bytes, count, component, ty, None, min_max)
    }

    fn accessor_on(
        &mut self,
        bytes: &[u8],
        count: usize,
        component: json::accessor::ComponentType,
        ty: json::accessor::Type,
        target: Option<json::buffer::Target>,
        min_max: Option<(json::Value, json::Value)>,
    ) -> json::Index<json::Accessor> {
        let view = self.view(bytes, target);
        let (min, max) = match min_max {
            Some((lo, hi)) => (Some(lo), Some(hi)),
            None => (None, None),
        };
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64(count as u64),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(ty),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    /// A VEC3 accessor of morph-target deltas: sparse (only the non-zero elements, a
    /// u32 index list and their values) when fewer than half are non-zero, else dense.
    fn delta_vec3(&mut self, v: &[[f32; 3]], with_bounds: bool) -> json::Index<json::Accessor> {
        use json::accessor::{sparse, ComponentType, IndexComponentType, Type};
        let nonzero: Vec<u32> = (0..v.len() as u32).filter(|&i| v[i as usize].iter().any(|&x| x != 0.0)).collect();
        if nonzero.is_empty() || nonzero.len() * 2 >= v.len() {
            return self.vec3(v, with_bounds);
        }
        let ib: Vec<u8> = nonzero.iter().flat_map(|i| i.to_le_bytes()).collect();
        let values: Vec<[f32; 3]> = nonzero.iter().map(|&i| v[i as usize]).collect();
        let iview = self.view(&ib, None);
        let vview = self.view(&f32_bytes(&values), None);
        let mm = with_bounds.then(|| bounds(v));
        self.root.push(json::Accessor {
            buffer_view: None,
            byte_offset: None,
            count: USize64(v.len() as u64),
            component_type: Valid(json::accessor::GenericComponentType(ComponentType::F32)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(Type::Vec3),
            min: mm.map(|(lo, _)| json::Value::from(lo.to_vec())),
            max: mm.map(|(_, hi)| json::Value::from(hi.to_vec())),
            name: None,
            normalized: false,
            sparse: Some(sparse::Sparse {
                count: USize64(nonzero.len() as u64),
                indices: sparse::Indices {
                    buffer_view: iview,
                    byte_offset: USize64(0),
                    component_type: Valid(IndexComponentType(ComponentType::U32)),
                    extensions: None,
                    extras: Default::default(),
                },
                values: sparse::Values {
                    buffer_view: vview,
                    byte_offset: USize64(0),
                    extensions: None,
                    extras: Default::default(),
                },
                extensions: None,
                extras: Default::default(),
            }),
        })
    }

    fn vec3(&mut self, v: &[[f32; 3]], with_bounds: bool) -> json::Index<json::Accessor> {
        use json::accessor::{ComponentType, Type};
        let mm = with_bounds.then(|| bounds(v));
        self.accessor(&f32_bytes(v), v.len(), ComponentType::F32, Type::Vec3, json::buffer::Target::ArrayBuffer, mm)
    }

    fn texture(&mut self, png: Vec<u8>, name: &str) -> json::Index<json::Texture> {
        let view = self.view(&png, None);
        let image = self.root.push(json::Image {
            buffer_view: Some(view),
            mime_type: Some(json::image::MimeType("image/png".into())),
            name: Some(name.into()),
            uri: None,
            extensions: None,
            extras: Default::default(),
        });
        let sampler = match self.sampler {
            Some(s) => s,
            None => {
                use json::texture::{MagFilter, MinFilter, WrappingMode};
                let s = self.root.push(json::texture::Sampler {
                    mag_filter: Some(Valid(MagFilter::Linear)),
                    min_filter: Some(Valid(MinFilter::LinearMipmapLinear)),
                    name: None,
                    wrap_s: Valid(WrappingMode::ClampToEdge),
                    wrap_t: Valid(WrappingMode::ClampToEdge),
                    extensions: None,
                    extras: Default::default(),
                });
                self.sampler = Some(s);
                s
            }
        };
        self.root.push(json::Texture {
            name: Some(name.into()),
            sampler: Some(sampler),
            source: image,
            extensions: None,
            extras: Default::default(),
        })
    }

    fn material(&mut self, m: &Material, has_uvs: bool, path: &Path) -> Result<json::Index<json::Material>> {
        let mut mat = json::Material { name: Some(m.name.clone()), double_sided: m.double_sided, ..Default::default() };
        mat.pbr_metallic_roughness.base_color_factor = json::material::PbrBaseColorFactor(m.base_color_factor);
        mat.pbr_metallic_roughness.metallic_factor = json::material::StrengthFactor(m.metallic.clamp(0.0, 1.0));
        mat.pbr_metallic_roughness.roughness_factor = json::material::StrengthFactor(m.roughness.clamp(0.0, 1.0));
        match m.alpha_mode {
            AlphaMode::Opaque => {}
            AlphaMode::Mask(cutoff) => {
                mat.alpha_mode = Valid(json::material::AlphaMode::Mask);
                mat.alpha_cutoff = Some(json::material::AlphaCutoff(cutoff.clamp(0.0, 1.0)));
            }
            AlphaMode::Blend => mat.alpha_mode = Valid(json::material::AlphaMode::Blend),
        }
        if has_uvs {
            if let Some(img) = &m.base_color_texture {
                let png = png_bytes(&hifihead_core::io::rgb8_from_linear(img), path)?;
                let t = self.texture(png, &format!("{}_baseColor", m.name));
                mat.pbr_metallic_roughness.base_color_texture =
                    Some(json::texture::Info { index: t, tex_coord: 0, extensions: None, extras: Default::default() });
            }
            if let Some(img) = &m.normal_texture {
                let bytes = img.map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
                let png = png_bytes(&bytes, path)?;
                let t = self.texture(png, &format!("{}_normal", m.name));
                mat.normal_texture = Some(json::material::NormalTexture {
                    index: t,
                    scale: 1.0,
                    tex_coord: 0,
                    extensions: None,
                    extras: Default::default(),
                });
            }
        }
        Ok(self.root.push(mat))
    }

    fn node(&mut self, node: &Node, path: &Path) -> Result<json::Index<json::Node>> {
        use json::accessor::{ComponentType, Type};
        use json::buffer::Target;
        let src_mesh = &node.mesh;
        src_mesh.validate().map_err(|e| ExportError::invalid(path, format!("node {:?}: {e}", node.name)))?;
        let nv = src_mesh.positions.len();
        for t in &node.morph_targets {
            if t.position_deltas.len() != nv || (!t.normal_deltas.is_empty() && t.normal_deltas.len() != nv) {
                return Err(ExportError::invalid(
                    path,
                    format!(
                        "node {:?}: morph target {:?} has {} position / {} normal deltas for {nv} vertices",
                        node.name,
                        t.name,
                        t.position_deltas.len(),
                        t.normal_deltas.len()
                    ),
                ));
            }
        }
        let mut with_normals = src_mesh.clone();
        if with_normals.normals.is_empty() {
            with_normals.compute_normals();
        }
        let (mesh, source) = with_normals.split_uv_seams();
        let normals: Vec<[f32; 3]> = mesh.normals.iter().map(|&n| unit(n)).collect();
        let mut attributes = BTreeMap::new();
        let pos = self.vec3(&mesh.positions, true);
        attributes.insert(Valid(json::mesh::Semantic::Positions), pos);
        let nrm = self.vec3(&normals, false);
        attributes.insert(Valid(json::mesh::Semantic::Normals), nrm);
        let has_uvs = mesh.has_uvs();
        if has_uvs {
            let uv_bytes: Vec<u8> = mesh.uvs.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
            let uv =
                self.accessor(&uv_bytes, mesh.uvs.len(), ComponentType::F32, Type::Vec2, Target::ArrayBuffer, None);
            attributes.insert(Valid(json::mesh::Semantic::TexCoords(0)), uv);
        }
        if has_uvs && node.material.normal_texture.is_some() {
            let tangents = crate::tangent::vertex_tangents(&mesh.positions, &normals, &mesh.uvs, &mesh.triangles);
            let tb: Vec<u8> = tangents.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
            let tan = self.accessor(&tb, tangents.len(), ComponentType::F32, Type::Vec4, Target::ArrayBuffer, None);
            attributes.insert(Valid(json::mesh::Semantic::Tangents), tan);
        }
        let ib: Vec<u8> = mesh.triangles.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
        let indices = self.accessor(
            &ib,
            mesh.triangles.len() * 3,
            ComponentType::U32,
            Type::Scalar,
            Target::ElementArrayBuffer,
            None,
        );
        let all_normal_deltas = node.morph_targets.iter().all(|t| !t.normal_deltas.is_empty());
        let mut targets = Vec::new();
        for t in &node.morph_targets {
            let dp: Vec<[f32; 3]> = source.iter().map(|&s| t.position_deltas[s as usize]).collect();
            let positions = Some(self.delta_vec3(&dp, true));
            let normals = if all_normal_deltas {
                let dn: Vec<[f32; 3]> = source.iter().map(|&s| t.normal_deltas[s as usize]).collect();
                Some(self.delta_vec3(&dn, false))
            } else {
                None
            };
            targets.push(json::mesh::MorphTarget { positions, normals, tangents: None });
        }
        let material = self.material(&node.material, has_uvs, path)?;
        let primitive = json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices: Some(indices),
            material: Some(material),
            mode: Valid(json::mesh::Mode::Triangles),
            targets: (!targets.is_empty()).then_some(targets),
        };
        let extras = if node.morph_targets.is_empty() {
            None
        } else {
            let names: Vec<&str> = node.morph_targets.iter().map(|t| t.name.as_str()).collect();
            let text = serde_json::json!({ "targetNames": names }).to_string();
            Some(json::extras::RawValue::from_string(text).map_err(|e| ExportError::invalid(path, e))?)
        };
        let n_targets = node.morph_targets.len();
        let mesh_index = self.root.push(json::Mesh {
            extensions: None,
            extras,
            name: Some(node.name.clone()),
            primitives: vec![primitive],
            weights: (n_targets > 0).then(|| vec![0.0; n_targets]),
        });
        Ok(self.root.push(json::Node { name: Some(node.name.clone()), mesh: Some(mesh_index), ..Default::default() }))
    }

    fn finish(mut self, nodes: Vec<json::Index<json::Node>>, uri: Option<String>) -> (json::Root, Vec<u8>) {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        if !self.bin.is_empty() {
            self.root.push(json::Buffer {
                byte_length: USize64(self.bin.len() as u64),
                name: None,
                uri,
                extensions: None,
                extras: Default::default(),
            });
        }
        let scene = self.root.push(json::Scene {
            extensions: None,
            extras: Default::default(),
            name: Some("scene".into()),
            nodes,
        });
        self.root.scene = Some(scene);
        (self.root, self.bin)
    }
}

fn png_bytes(img: &Image<u8>, path: &Path) -> Result<Vec<u8>> {
    use image::ImageEncoder;
    let colour = match img.channels() {
        1 => image::ExtendedColorType::L8,
        3 => image::ExtendedColorType::Rgb8,
        4 => image::ExtendedColorType::Rgba8,
        c => return Err(ExportError::invalid(path, format!("cannot store a {c}-channel texture"))),
    };
    if img.width() as u32 > MAX_IMAGE_SIDE
        || img.height() as u32 > MAX_IMAGE_SIDE
        || img.width() == 0
        || img.height() == 0
    {
        return Err(ExportError::invalid(path, format!("texture size {}×{}", img.width(), img.height())));
    }
    let mut out = Vec::new();
    // Fast deflate (see `hifihead_core::io::write_u8`).
    image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Adaptive,
    )
    .write_image(img.data(), img.width() as u32, img.height() as u32, colour)
    .map_err(|e| ExportError::invalid(path, e))?;
    Ok(out)
}

impl Builder {
    /// Adds `anim` (weights channels on `nodes`, which are in `scene.nodes` order).
    fn animation(
        &mut self,
        anim: &Animation,
        scene: &Scene,
        nodes: &[json::Index<json::Node>],
        path: &Path,
    ) -> Result<()> {
        use json::accessor::{ComponentType, Type};
        use json::animation::{Channel, Interpolation, Property, Sampler, Target};
        let mut samplers = Vec::new();
        let mut channels = Vec::new();
        for ch in &anim.channels {
            let k = scene.nodes.iter().position(|n| n.name == ch.node).ok_or_else(|| {
                ExportError::invalid(path, format!("animation {:?}: no node {:?}", anim.name, ch.node))
            })?;
            let targets = scene.nodes[k].morph_targets.len();
            let keys = ch.times_s.len();
            if targets == 0 || keys == 0 || ch.weights.len() != keys * targets {
                return Err(ExportError::invalid(
                    path,
                    format!(
                        "animation {:?}: node {:?} has {targets} morph targets; {keys} keys need {} weights, got {}",
                        anim.name,
                        ch.node,
                        keys * targets,
                        ch.weights.len()
                    ),
                ));
            }
            if ch.times_s.windows(2).any(|w| w[1] <= w[0]) || ch.times_s.iter().any(|t| !t.is_finite() || *t < 0.0) {
                return Err(ExportError::invalid(
                    path,
                    format!("animation {:?}: key times must be finite, ≥ 0 and increasing", anim.name),
                ));
            }
            let tb: Vec<u8> = ch.times_s.iter().flat_map(|x| x.to_le_bytes()).collect();
            let (lo, hi) = (ch.times_s[0], ch.times_s[keys - 1]);
            let bounds = Some((serde_json::json!([lo]), serde_json::json!([hi])));
            let input = self.accessor_untargeted(&tb, keys, ComponentType::F32, Type::Scalar, bounds);
            let wb: Vec<u8> = ch.weights.iter().flat_map(|x| x.to_le_bytes()).collect();
            let output = self.accessor_untargeted(&wb, ch.weights.len(), ComponentType::F32, Type::Scalar, None);
            samplers.push(Sampler {
                extensions: None,
                extras: Default::default(),
                input,
                interpolation: Valid(Interpolation::Linear),
                output,
            });
            channels.push(Channel {
                sampler: json::Index::new((samplers.len() - 1) as u32),
                target: Target {
                    extensions: None,
                    extras: Default::default(),
                    node: nodes[k],
                    path: Valid(Property::MorphTargetWeights),
                },
                extensions: None,
                extras: Default::default(),
            });
        }
        self.root.push(json::Animation {
            extensions: None,
            extras: Default::default(),
            channels,
            name: Some(anim.name.clone()),
            samplers,
        });
        Ok(())
    }
}

fn build(scene: &Scene, path: &Path, uri_for_buffer: bool) -> Result<(json::Root, Vec<u8>)> {
    let mut b = Builder::new();
    let mut nodes = Vec::new();
    for n in &scene.nodes {
        nodes.push(b.node(n, path)?);
    }
    for a in &scene.animations {
        b.animation(a, scene, &nodes, path)?;
    }
    if !uri_for_buffer {
        return Ok(b.finish(nodes, None));
    }
    // The data URI is computed after the buffer is complete.
    let (mut root, bin) = b.finish(nodes, None);
    if let Some(buf) = root.buffers.first_mut() {
        buf.uri = Some(format!("data:application/octet-stream;base64,{}", base64_encode(&bin)));
    }
    Ok((root, bin))
}

/// The GLB encoding of `scene` (`path` only names the file in errors).
pub fn glb_bytes(scene: &Scene, path: &Path) -> Result<Vec<u8>> {
    let (root, bin) = build(scene, path, false)?;
    let mut js = root.to_vec().map_err(|e| ExportError::invalid(path, e))?;
    while !js.len().is_multiple_of(4) {
        js.push(b' ');
    }
    let total = 12 + 8 + js.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(js.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&js);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
    }
    Ok(out)
}

/// Writes `scene` as a binary glTF (`.glb`).
pub fn write_glb(path: impl AsRef<Path>, scene: &Scene) -> Result<()> {
    let path = path.as_ref();
    let bytes = glb_bytes(scene, path)?;
    write_atomic(path, &bytes)
}

/// Writes `scene` as a `.gltf` JSON file with the buffer embedded as a base64 data URI.
pub fn write_gltf_embedded(path: impl AsRef<Path>, scene: &Scene) -> Result<()> {
    let path = path.as_ref();
    let (root, _) = build(scene, path, true)?;
    let js = root.to_vec_pretty().map_err(|e| ExportError::invalid(path, e))?;
    write_atomic(path, &js)
}

// ---------------------------------------------------------------------------------
// Reader
// ---------------------------------------------------------------------------------

type Mat4 = [[f32; 4]; 4]; // column-major, as gltf returns it

fn mat_mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut r = [[0.0f32; 4]; 4];
    for c in 0..4 {
        for row in 0..4 {
            r[c][row] = (0..4).map(|k| a[k][row] * b[c][k]).sum();
        }
    }
    r
}

fn transform_point(m: &Mat4, p: [f32; 3]) -> [f32; 3] {
    let mut o = [0.0; 3];
    for r in 0..3 {
        o[r] = m[0][r] * p[0] + m[1][r] * p[1] + m[2][r] * p[2] + m[3][r];
    }
    o
}

fn transform_vector(m: &Mat4, v: [f32; 3]) -> [f32; 3] {
    let mut o = [0.0; 3];
    for r in 0..3 {
        o[r] = m[0][r] * v[0] + m[1][r] * v[1] + m[2][r] * v[2];
    }
    o
}

/// The cofactor matrix of the linear part (= det · inverse transpose) and det. Normals
/// map with `sign(det) · cofactor` (the inverse transpose up to a positive scale).
fn cofactor(m: &Mat4) -> ([[f32; 3]; 3], f32) {
    let a = |r: usize, c: usize| m[c][r];
    let mut cof = [[0.0f32; 3]; 3]; // cof[r][c]
    for r in 0..3 {
        for c in 0..3 {
            let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
            let (c1, c2) = ((c + 1) % 3, (c + 2) % 3);
            cof[r][c] = a(r1, c1) * a(r2, c2) - a(r1, c2) * a(r2, c1);
        }
    }
    let det = a(0, 0) * cof[0][0] + a(0, 1) * cof[0][1] + a(0, 2) * cof[0][2];
    (cof, det)
}

fn apply3(m: &[[f32; 3]; 3], v: [f32; 3]) -> [f32; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

struct Loaded<'a> {
    doc: &'a gltf::Document,
    buffers: Vec<Vec<u8>>,
    path: &'a Path,
}

fn resolve_uri(uri: &str, base: Option<&Path>, path: &Path) -> Result<Vec<u8>> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, data) = rest
            .split_once(";base64,")
            .ok_or_else(|| ExportError::Unsupported { path: path.into(), what: "non-base64 data URI".into() })?;
        return base64_decode(data).ok_or_else(|| ExportError::parse(path, None, "bad base64 in data URI"));
    }
    let rel = Path::new(uri);
    if rel.is_absolute()
        || rel.components().any(|c| !matches!(c, std::path::Component::Normal(_)))
        || uri.contains("://")
    {
        return Err(ExportError::Unsupported { path: path.into(), what: format!("external URI {uri:?}") });
    }
    let base =
        base.ok_or_else(|| ExportError::Unsupported { path: path.into(), what: format!("external URI {uri:?}") })?;
    read_limited(&base.join(rel))
}

impl Loaded<'_> {
    fn err(&self, reason: impl std::fmt::Display) -> ExportError {
        ExportError::parse(self.path, None, reason)
    }

    /// Bytes of a buffer view, bounds-checked.
    fn view_bytes(&self, view: &gltf::buffer::View) -> Result<&[u8]> {
        let buf =
            self.buffers.get(view.buffer().index()).ok_or_else(|| self.err("buffer view names a missing buffer"))?;
        let (off, len) = (view.offset(), view.length());
        off.checked_add(len).and_then(|end| buf.get(off..end)).ok_or_else(|| {
            self.err(format!(
                "buffer view {} (bytes {off}+{len}) exceeds its buffer ({} bytes)",
                view.index(),
                buf.len()
            ))
        })
    }

    /// Reads `count × dims` numbers of an accessor as f32 (normalised integers mapped
    /// to [0, 1] / [−1, 1]).
    fn read_f32(&self, acc: &gltf::Accessor) -> Result<Vec<f32>> {
        use gltf::accessor::DataType;
        let count = acc.count();
        if count as u64 > MAX_ELEMENTS {
            return Err(ExportError::limit(self.path, "accessor count", count as u64, MAX_ELEMENTS));
        }
        let dims = acc.dimensions().multiplicity();
        let ty = acc.data_type();
        let csize = ty.size();
        let norm = acc.normalized();
        let decode = |b: &[u8]| -> f32 {
            match ty {
                DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
                DataType::U16 => {
                    let v = u16::from_le_bytes([b[0], b[1]]) as f32;
                    if norm {
                        v / 65535.0
                    } else {
                        v
                    }
                }
                DataType::I16 => {
                    let v = i16::from_le_bytes([b[0], b[1]]) as f32;
                    if norm {
                        (v / 32767.0).max(-1.0)
                    } else {
                        v
                    }
                }
                DataType::U8 => {
                    let v = b[0] as f32;
                    if norm {
                        v / 255.0
                    } else {
                        v
                    }
                }
                DataType::I8 => {
                    let v = b[0] as i8 as f32;
                    if norm {
                        (v / 127.0).max(-1.0)
                    } else {
                        v
                    }
                }
            }
        };
        let elem = dims * csize;
        // Without a view the values are zeros (plus sparse ones): nothing bounds the
        // count but this limit, so keep it well below memory.
        const MAX_VALUES_WITHOUT_VIEW: u64 = 1 << 26;
        if acc.view().is_none() && (count * dims) as u64 > MAX_VALUES_WITHOUT_VIEW {
            return Err(ExportError::limit(
                self.path,
                "values of an accessor without a buffer view",
                (count * dims) as u64,
                MAX_VALUES_WITHOUT_VIEW,
            ));
        }
        if let Some(view) = acc.view() {
            let bytes = self.view_bytes(&view)?;
            let stride = view.stride().unwrap_or(elem);
            if stride < elem {
                return Err(self.err(format!("accessor {}: byte stride {stride} < element size {elem}", acc.index())));
            }
            if count > 0 {
                let need = acc.offset() as u64 + stride as u64 * (count as u64 - 1) + elem as u64;
                if need > bytes.len() as u64 {
                    return Err(self.err(format!(
                        "accessor {}: {count} elements need {need} bytes, its view has {}",
                        acc.index(),
                        bytes.len()
                    )));
                }
            }
        }
        // Allocated only once the data is known to be there.
        let mut out = vec![0.0f32; count * dims];
        if let Some(view) = acc.view() {
            let bytes = self.view_bytes(&view)?;
            let stride = view.stride().unwrap_or(elem);
            for i in 0..count {
                let base = acc.offset() + i * stride;
                for d in 0..dims {
                    let s = base + d * csize;
                    out[i * dims + d] = decode(&bytes[s..s + csize]);
                }
            }
        }
        if let Some(sparse) = acc.sparse() {
            let n = sparse.count();
            if n > count {
                return Err(self.err(format!("accessor {}: {n} sparse values for {count} elements", acc.index())));
            }
            let iv = self.view_bytes(&sparse.indices().view())?;
            let isize = sparse.indices().index_type().size();
            let ioff = sparse.indices().offset();
            let vv = self.view_bytes(&sparse.values().view())?;
            let voff = sparse.values().offset();
            if ioff as u64 + (n * isize) as u64 > iv.len() as u64 || voff as u64 + (n * elem) as u64 > vv.len() as u64 {
                return Err(self.err(format!("accessor {}: sparse data exceeds its views", acc.index())));
            }
            for k in 0..n {
                let s = ioff + k * isize;
                let idx = match isize {
                    1 => iv[s] as usize,
                    2 => u16::from_le_bytes([iv[s], iv[s + 1]]) as usize,
                    _ => u32::from_le_bytes([iv[s], iv[s + 1], iv[s + 2], iv[s + 3]]) as usize,
                };
                if idx >= count {
                    return Err(self.err(format!("accessor {}: sparse index {idx} ≥ count {count}", acc.index())));
                }
                for d in 0..dims {
                    let s = voff + k * elem + d * csize;
                    out[idx * dims + d] = decode(&vv[s..s + csize]);
                }
            }
        }
        if out.iter().any(|v| !v.is_finite()) {
            return Err(self.err(format!("accessor {}: non-finite value", acc.index())));
        }
        Ok(out)
    }

    fn read_vec3(&self, acc: &gltf::Accessor, count: usize, what: &str) -> Result<Vec<[f32; 3]>> {
        if acc.dimensions().multiplicity() != 3 {
            return Err(self.err(format!("{what} accessor is not VEC3")));
        }
        if acc.count() != count {
            return Err(self.err(format!("{what} has {} elements for {count} vertices", acc.count())));
        }
        Ok(self.read_f32(acc)?.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
    }

    fn image(&self, tex: gltf::Texture, srgb: bool) -> Result<Image<f32>> {
        let img = tex.source();
        let bytes: Vec<u8> = match img.source() {
            gltf::image::Source::View { view, .. } => self.view_bytes(&view)?.to_vec(),
            gltf::image::Source::Uri { uri, .. } => resolve_uri(uri, self.path.parent(), self.path)?,
        };
        decode_image(&bytes, srgb, self.path)
    }

    fn material(&self, m: gltf::Material) -> Result<Material> {
        let pbr = m.pbr_metallic_roughness();
        Ok(Material {
            name: m.name().unwrap_or("material").to_string(),
            base_color_factor: pbr.base_color_factor(),
            metallic: pbr.metallic_factor(),
            roughness: pbr.roughness_factor(),
            base_color_texture: match pbr.base_color_texture() {
                Some(info) => Some(self.image(info.texture(), true)?),
                None => None,
            },
            normal_texture: match m.normal_texture() {
                Some(info) => Some(self.image(info.texture(), false)?),
                None => None,
            },
            double_sided: m.double_sided(),
            alpha_mode: match m.alpha_mode() {
                gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
                gltf::material::AlphaMode::Mask => AlphaMode::Mask(m.alpha_cutoff().unwrap_or(0.5)),
                gltf::material::AlphaMode::Blend => AlphaMode::Blend,
            },
        })
    }

    fn mesh_nodes(&self, node: &gltf::Node, world: &Mat4, out: &mut Vec<Node>) -> Result<()> {
        let Some(mesh) = node.mesh() else { return Ok(()) };
        let names: Vec<String> = mesh
            .extras()
            .as_ref()
            .and_then(|raw| serde_json::from_str::<serde_json::Value>(raw.get()).ok())
            .and_then(|v| v.get("targetNames").cloned())
            .and_then(|v| serde_json::from_value(v).ok())
            .unwrap_or_default();
        let (mut cof, det) = cofactor(world);
        if det < 0.0 {
            cof.iter_mut().flatten().for_each(|v| *v = -*v);
        }
        let base_name =
            node.name().or(mesh.name()).map(str::to_string).unwrap_or_else(|| format!("node{}", node.index()));
        for (k, prim) in mesh.primitives().enumerate() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                continue;
            }
            let pos_acc = prim
                .get(&gltf::Semantic::Positions)
                .ok_or_else(|| self.err(format!("mesh {:?} primitive without POSITION", base_name)))?;
            let n = pos_acc.count();
            let positions = self.read_vec3(&pos_acc, n, "POSITION")?;
            let normals = match prim.get(&gltf::Semantic::Normals) {
                Some(a) => self.read_vec3(&a, n, "NORMAL")?,
                None => Vec::new(),
            };
            let uvs: Vec<[f32; 2]> = match prim.get(&gltf::Semantic::TexCoords(0)) {
                Some(a) => {
                    if a.dimensions().multiplicity() != 2 || a.count() != n {
                        return Err(self.err("TEXCOORD_0 must be VEC2 with one value per vertex"));
                    }
                    self.read_f32(&a)?.chunks_exact(2).map(|c| [c[0], c[1]]).collect()
                }
                None => Vec::new(),
            };
            let indices: Vec<u32> = match prim.indices() {
                Some(a) => {
                    if a.dimensions().multiplicity() != 1 {
                        return Err(self.err("indices accessor is not SCALAR"));
                    }
                    self.read_f32(&a)?.iter().map(|&v| v as u32).collect()
                }
                None => (0..n as u32).collect(),
            };
            if !indices.len().is_multiple_of(3) {
                return Err(self.err(format!("{} indices is not a multiple of 3", indices.len())));
            }
            let mut triangles: Vec<[u32; 3]> = indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            if let Some(bad) = indices.iter().find(|&&i| i as usize >= n) {
                return Err(self.err(format!("index {bad} ≥ vertex count {n}")));
            }
            if det < 0.0 {
                for t in &mut triangles {
                    t.swap(1, 2);
                }
            }
            let mut tm = TriMesh::new(positions.iter().map(|&p| transform_point(world, p)).collect(), triangles);
            tm.normals = normals.iter().map(|&v| unit(apply3(&cof, v))).collect();
            if !uvs.is_empty() {
                tm.uvs = uvs;
                tm.uv_triangles = tm.triangles.clone();
            }
            let mut targets = Vec::new();
            for (ti, t) in prim.morph_targets().enumerate() {
                let position_deltas = match t.positions() {
                    Some(a) => {
                        self.read_vec3(&a, n, "morph POSITION")?.iter().map(|&d| transform_vector(world, d)).collect()
                    }
                    None => vec![[0.0; 3]; n],
                };
                let normal_deltas = match t.normals() {
                    Some(a) => {
                        self.read_vec3(&a, n, "morph NORMAL")?.iter().map(|&d| transform_vector(world, d)).collect()
                    }
                    None => Vec::new(),
                };
                let name = names.get(ti).cloned().unwrap_or_else(|| format!("target{ti}"));
                targets.push(MorphTarget { name, position_deltas, normal_deltas });
            }
            let material = self.material(prim.material())?;
            let name = if k == 0 { base_name.clone() } else { format!("{base_name}#{k}") };
            out.push(Node { name, mesh: tm, material, morph_targets: targets });
        }
        Ok(())
    }

    /// The morph-weight animations (other channels — translation, rotation, scale — are
    /// not part of our scenes and are skipped).
    fn animations(&self) -> Result<Vec<Animation>> {
        let mut out = Vec::new();
        for a in self.doc.animations() {
            let mut channels = Vec::new();
            for ch in a.channels() {
                if ch.target().property() != gltf::animation::Property::MorphTargetWeights {
                    continue;
                }
                let node = ch.target().node();
                let name = node.name().unwrap_or("node").to_string();
                let s = ch.sampler();
                let times_s = self.read_f32(&s.input())?;
                let weights = self.read_f32(&s.output())?;
                if times_s.is_empty() || weights.len() % times_s.len() != 0 {
                    return Err(self.err(format!(
                        "animation {}: {} weights for {} keys",
                        a.index(),
                        weights.len(),
                        times_s.len()
                    )));
                }
                channels.push(WeightsChannel { node: name, times_s, weights });
            }
            out.push(Animation { name: a.name().unwrap_or("animation").to_string(), channels });
        }
        Ok(out)
    }

    fn walk(&self, node: gltf::Node, parent: &Mat4, depth: usize, out: &mut Vec<Node>) -> Result<()> {
        if depth > 64 {
            return Err(self.err("node hierarchy deeper than 64 (cycle?)"));
        }
        let local = node.transform().matrix();
        let world = mat_mul(parent, &local);
        self.mesh_nodes(&node, &world, out)?;
        for child in node.children() {
            self.walk(child, &world, depth + 1, out)?;
        }
        Ok(())
    }
}

/// Decodes a PNG/JPEG texture to f32: sRGB → linear when `srgb`, else byte / 255.
fn decode_image(bytes: &[u8], srgb: bool, path: &Path) -> Result<Image<f32>> {
    let reader = image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| ExportError::parse(path, None, format!("texture: {e}")))?;
    let (w, h) = reader.into_dimensions().map_err(|e| ExportError::parse(path, None, format!("texture: {e}")))?;
    if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(ExportError::limit(path, "texture side", w.max(h) as u64, MAX_IMAGE_SIDE as u64));
    }
    let img = image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| ExportError::parse(path, None, format!("texture: {e}")))?
        .decode()
        .map_err(|e| ExportError::parse(path, None, format!("texture: {e}")))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let (channels, raw) =
        if img.color().has_alpha() { (4, img.to_rgba8().into_raw()) } else { (3, img.to_rgb8().into_raw()) };
    let table = hifihead_core::colour::linear_from_srgb8_table();
    let data: Vec<f32> = raw
        .iter()
        .enumerate()
        .map(|(i, &c)| if srgb && !(channels == 4 && i % 4 == 3) { table[c as usize] } else { c as f32 / 255.0 })
        .collect();
    Image::from_vec(w, h, channels, data).map_err(|e| ExportError::parse(path, None, e))
}

/// Every accessor a mesh primitive names (attributes, indices, morph targets) must
/// exist. gltf-json 1.4's validation indexes `accessors` with a primitive's POSITION
/// before it checks the index's range, and panics on a file naming a missing one (found
/// by fuzzing, `fuzz/` target `export_gltf`), so the range is checked here first.
/// Anything else wrong with the bytes is left to the parser to report.
fn check_primitive_accessors(bytes: &[u8], path: &Path) -> Result<()> {
    let json: std::borrow::Cow<'_, [u8]> = if bytes.starts_with(b"glTF") {
        // gltf 1.4 computes `length − 12` from the header unchecked (an overflow panic
        // with overflow checks on; found by fuzzing): the declared length must cover
        // the 12-byte header and fit in the file.
        let declared = bytes.get(8..12).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
        match declared {
            Some(n) if (12..=bytes.len()).contains(&n) => {}
            Some(n) => {
                return Err(ExportError::parse(
                    path,
                    None,
                    format!("GLB header declares {n} bytes, the file has {} (and the header is 12)", bytes.len()),
                ))
            }
            None => return Err(ExportError::parse(path, None, "GLB header cut short (12 bytes needed)")),
        }
        match gltf::binary::Glb::from_slice(bytes) {
            Ok(glb) => glb.json,
            Err(_) => return Ok(()),
        }
    } else {
        std::borrow::Cow::Borrowed(bytes)
    };
    // gltf skips the strings of unknown fields without checking their UTF-8, so a file
    // serde_json's `Value` refuses may still reach its validation: read such a file
    // with the bad bytes replaced (they can only be inside strings).
    let root = match serde_json::from_slice::<serde_json::Value>(&json) {
        Ok(v) => v,
        Err(_) => match serde_json::from_str::<serde_json::Value>(&String::from_utf8_lossy(&json)) {
            Ok(v) => v,
            Err(_) => return Ok(()),
        },
    };
    let n = root.get("accessors").and_then(|a| a.as_array()).map_or(0, |a| a.len());
    let meshes = root.get("meshes").and_then(|m| m.as_array()).into_iter().flatten();
    for (mi, mesh) in meshes.enumerate() {
        let primitives = mesh.get("primitives").and_then(|p| p.as_array()).into_iter().flatten();
        for (pi, prim) in primitives.enumerate() {
            let maps = prim
                .get("attributes")
                .into_iter()
                .chain(prim.get("targets").and_then(|t| t.as_array()).into_iter().flatten());
            let named = maps.filter_map(|m| m.as_object()).flat_map(|m| m.values()).chain(prim.get("indices"));
            for index in named.filter_map(|v| v.as_u64()) {
                if index >= n as u64 {
                    return Err(ExportError::parse(
                        path,
                        None,
                        format!("mesh {mi} primitive {pi} names accessor {index}, the file has {n}"),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Parses GLB or glTF JSON bytes. `path` names the file in errors and locates
/// relative buffer/image files.
pub fn parse_gltf(bytes: &[u8], path: &Path) -> Result<Scene> {
    // `gltf` validates the JSON against the schema and index ranges; catch_unwind is a
    // second line of defence for a third-party parser fed untrusted bytes.
    check_primitive_accessors(bytes, path)?;
    let parsed = std::panic::catch_unwind(|| gltf::Gltf::from_slice(bytes))
        .map_err(|_| ExportError::parse(path, None, "glTF parser failed"))?;
    let gltf = parsed.map_err(|e| ExportError::parse(path, None, format!("not a valid GLB/glTF file: {e}")))?;
    let mut buffers = Vec::new();
    for b in gltf.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => {
                gltf.blob.clone().ok_or_else(|| ExportError::parse(path, None, "GLB has no BIN chunk"))?
            }
            gltf::buffer::Source::Uri(uri) => resolve_uri(uri, path.parent(), path)?,
        };
        if (data.len() as u64) < b.length() as u64 {
            return Err(ExportError::parse(
                path,
                None,
                format!("buffer {} declares {} bytes, has {}", b.index(), b.length(), data.len()),
            ));
        }
        buffers.push(data);
    }
    let loaded = Loaded { doc: &gltf.document, buffers, path };
    let mut nodes = Vec::new();
    let identity: Mat4 = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
    if let Some(scene) = loaded.doc.default_scene() {
        for n in scene.nodes() {
            loaded.walk(n, &identity, 0, &mut nodes)?;
        }
    }
    if nodes.is_empty() {
        for scene in loaded.doc.scenes() {
            for n in scene.nodes() {
                loaded.walk(n, &identity, 0, &mut nodes)?;
            }
        }
    }
    if nodes.is_empty() && loaded.doc.scenes().len() == 0 {
        // No scenes at all: take every mesh node as a root.
        for n in loaded.doc.nodes() {
            loaded.mesh_nodes(&n, &identity, &mut nodes)?;
        }
    }
    let animations = loaded.animations()?;
    Ok(Scene { nodes, animations })
}

/// Reads a `.glb` or `.gltf` file.
pub fn read_gltf(path: impl AsRef<Path>) -> Result<Scene> {
    let path = path.as_ref();
    let bytes = read_limited(path)?;
    parse_gltf(&bytes, path)
}

/// Same as [`read_gltf`] (the format is recognised from the bytes).
pub fn read_glb(path: impl AsRef<Path>) -> Result<Scene> {
    read_gltf(path)
}
