//! The model file: one safetensors file, memory-mapped on load.
//!
//! # Layout (format `hifihead-morph`, version 1)
//! A standard safetensors file (8-byte little-endian header length, JSON header,
//! little-endian C-order tensor data). The header's `__metadata__` holds one key,
//! `hifihead`, whose value is the CRC-32 of a JSON document as 8 hex digits, a
//! space, and the JSON document ([`Header`]): format name and
//! version, model name, source, albedo description, names of regions,
//! expressions and accessories, eyeball anchors, free-form `metadata`, and a
//! CRC-32 of every tensor's bytes (checked on load, so a flipped byte in the
//! data is caught, not only a broken header).
//!
//! Tensors (absent when empty; `N` vertices, `T` triangles, `K` components):
//!
//! | name | dtype | shape |
//! |---|---|---|
//! | `mean` | F32 | N, 3 |
//! | `topology.triangles` | U32 | T, 3 |
//! | `topology.uvs`, `topology.uv_triangles` | F32, U32 | M, 2 and T, 3 |
//! | `shape.basis`, `shape.sigma` | F32 | 3N, K and K |
//! | `shape_plain.basis`, `shape_plain.sigma` | F32 | 3N, K' and K' |
//! | `albedo.mean`, `albedo.basis`, `albedo.sigma` | F32 | P, 3 and 3P, Ka and Ka |
//! | `albedo.texels` | U32 | P (only for a partial map) |
//! | `landmarks.vertices`, `landmarks.weights` | U32, F32 | 68, 3 |
//! | `landmarks.jaw_offsets`, `landmarks.jaw_vertices` | U32 | L+1 and Σ (CSR lines) |
//! | `regions.vertex` | F32 | R, N (names in the header) |
//! | `regions.uv_labels` | U8 | S, S |
//! | `expressions.offsets`, `expressions.indices`, `expressions.deltas` | U32, U32, F32 | E+1, nnz, (nnz, 3) (CSR) |
//! | `accessory.<i>.{positions,triangles,normals,uvs,uv_triangles}` | F32/U32 | per mesh |
//!
//! The large tensors (mean, bases, albedo mean) are borrowed from the memory map
//! ([`crate::Buffer`]); small ones are copied. Saving writes a temporary file
//! beside the target, syncs it and renames it over the target, so a reader never
//! sees a half-written file and a mapped old file stays valid.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub use safetensors::tensor::Dtype;
use safetensors::tensor::{SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

use crate::error::{MorphError, Result};
use crate::model::SharedBytes;
use crate::model::*;
use hifihead_core::TriMesh;

/// The format name in the header.
pub const FORMAT_NAME: &str = "hifihead-morph";
/// The format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// Key of our JSON document in the safetensors `__metadata__` map.
const META_KEY: &str = "hifihead";

/// Options for [`MorphableModel::load_with`].
#[derive(Clone, Copy, Debug)]
pub struct LoadOptions {
    /// Check the CRC-32 of every tensor (reads the whole file once; default true).
    pub verify_checksums: bool,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions { verify_checksums: true }
    }
}

/// The JSON document stored in the safetensors metadata.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Header {
    pub format: String,
    pub version: u32,
    pub name: String,
    pub source: ModelSource,
    #[serde(default)]
    pub albedo: Option<AlbedoHeader>,
    pub landmark_provenance: LandmarkProvenance,
    #[serde(default)]
    pub region_names: Vec<String>,
    #[serde(default)]
    pub uv_label_names: Vec<String>,
    #[serde(default)]
    pub expression_names: Vec<String>,
    #[serde(default)]
    pub accessory_names: Vec<String>,
    #[serde(default)]
    pub left_eye: Option<Eyeball>,
    #[serde(default)]
    pub right_eye: Option<Eyeball>,
    #[serde(default)]
    pub shape_plain: bool,
    #[serde(default)]
    pub metadata: serde_json::Value,
    /// CRC-32 (IEEE) of each tensor's bytes.
    pub crc32: BTreeMap<String, u32>,
}

/// Albedo fields that are not tensors.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AlbedoHeader {
    pub size: u32,
    pub encoding: ColourEncoding,
    pub synthetic: bool,
    pub description: String,
}

// ---------------------------------------------------------------------------
// Saving
// ---------------------------------------------------------------------------

/// Little-endian bytes of a plain-number slice (borrowed on little-endian hosts).
fn le_bytes<T: bytemuck::Pod>(v: &[T]) -> std::borrow::Cow<'_, [u8]> {
    let b: &[u8] = bytemuck::cast_slice(v);
    if cfg!(target_endian = "little") {
        std::borrow::Cow::Borrowed(b)
    } else {
        // Every element type we store is 4 bytes (f32/u32) or 1 byte (u8).
        let w = std::mem::size_of::<T>().min(4);
        let mut out = b.to_vec();
        if w == 4 {
            for c in out.chunks_exact_mut(4) {
                c.reverse();
            }
        }
        std::borrow::Cow::Owned(out)
    }
}

struct Out<'a> {
    tensors: Vec<(String, Dtype, Vec<usize>, std::borrow::Cow<'a, [u8]>)>,
}

impl<'a> Out<'a> {
    fn f32s(&mut self, name: &str, shape: Vec<usize>, v: &'a [f32]) {
        if !v.is_empty() {
            self.tensors.push((name.to_string(), Dtype::F32, shape, le_bytes(v)));
        }
    }
    fn u32s(&mut self, name: &str, shape: Vec<usize>, v: &'a [u32]) {
        if !v.is_empty() {
            self.tensors.push((name.to_string(), Dtype::U32, shape, le_bytes(v)));
        }
    }
    fn owned_f32(&mut self, name: &str, shape: Vec<usize>, v: Vec<f32>) {
        if !v.is_empty() {
            let b = le_bytes(&v).into_owned();
            self.tensors.push((name.to_string(), Dtype::F32, shape, std::borrow::Cow::Owned(b)));
        }
    }
    fn owned_u32(&mut self, name: &str, shape: Vec<usize>, v: Vec<u32>) {
        if !v.is_empty() {
            let b = le_bytes(&v).into_owned();
            self.tensors.push((name.to_string(), Dtype::U32, shape, std::borrow::Cow::Owned(b)));
        }
    }
}

impl MorphableModel {
    /// Saves the model to `path` atomically (temporary file + rename). Validates first.
    pub fn save(&self, path: &Path) -> Result<()> {
        self.validate()?;
        let n = self.vertex_count();
        let mut out = Out { tensors: Vec::new() };
        out.f32s("mean", vec![n, 3], bytemuck::cast_slice(&self.mean));
        let t = &self.topology;
        out.u32s("topology.triangles", vec![t.triangles.len(), 3], bytemuck::cast_slice(&t.triangles));
        out.f32s("topology.uvs", vec![t.uvs.len(), 2], bytemuck::cast_slice(&t.uvs));
        out.u32s("topology.uv_triangles", vec![t.uv_triangles.len(), 3], bytemuck::cast_slice(&t.uv_triangles));
        let k = self.shape.components();
        out.f32s("shape.basis", vec![3 * n, k], &self.shape.basis);
        out.f32s("shape.sigma", vec![k], &self.shape.sigma);
        if let Some(p) = &self.shape_plain {
            out.f32s("shape_plain.basis", vec![3 * n, p.components()], &p.basis);
            out.f32s("shape_plain.sigma", vec![p.components()], &p.sigma);
        }
        if let Some(a) = &self.albedo {
            let p = a.texel_count();
            out.f32s("albedo.mean", vec![p, 3], &a.mean);
            out.f32s("albedo.basis", vec![3 * p, a.basis.components()], &a.basis.basis);
            out.f32s("albedo.sigma", vec![a.basis.components()], &a.basis.sigma);
            if let Some(tx) = &a.texels {
                out.u32s("albedo.texels", vec![tx.len()], tx);
            }
        }
        let lm = &self.landmarks;
        out.owned_u32(
            "landmarks.vertices",
            vec![lm.points.len(), 3],
            lm.points.iter().flat_map(|p| p.vertices).collect(),
        );
        out.owned_f32(
            "landmarks.weights",
            vec![lm.points.len(), 3],
            lm.points.iter().flat_map(|p| p.weights).collect(),
        );
        if !lm.jaw_candidates.is_empty() {
            let (offs, verts) = csr(lm.jaw_candidates.iter().map(|l| l.as_slice()));
            out.owned_u32("landmarks.jaw_offsets", vec![offs.len()], offs);
            out.owned_u32("landmarks.jaw_vertices", vec![verts.len()], verts);
        }
        let r = &self.regions;
        if !r.vertex.is_empty() {
            let w: Vec<f32> = r.vertex.iter().flat_map(|m| m.weights.iter().copied()).collect();
            out.owned_f32("regions.vertex", vec![r.vertex.len(), n], w);
        }
        if let Some(u) = &r.uv {
            let s = u.size as usize;
            out.tensors.push((
                "regions.uv_labels".into(),
                Dtype::U8,
                vec![s, s],
                std::borrow::Cow::Borrowed(&u.labels),
            ));
        }
        if !self.expressions.is_empty() {
            let (offs, idx) = csr(self.expressions.iter().map(|e| e.indices.as_slice()));
            let deltas: Vec<f32> = self.expressions.iter().flat_map(|e| e.deltas.iter().flatten().copied()).collect();
            let nnz = idx.len();
            out.owned_u32("expressions.offsets", vec![offs.len()], offs);
            out.owned_u32("expressions.indices", vec![nnz], idx);
            out.owned_f32("expressions.deltas", vec![nnz, 3], deltas);
        }
        for (i, a) in self.accessories.meshes.iter().enumerate() {
            let m = &a.mesh;
            let p = format!("accessory.{i}");
            out.f32s(&format!("{p}.positions"), vec![m.positions.len(), 3], bytemuck::cast_slice(&m.positions));
            out.u32s(&format!("{p}.triangles"), vec![m.triangles.len(), 3], bytemuck::cast_slice(&m.triangles));
            out.f32s(&format!("{p}.normals"), vec![m.normals.len(), 3], bytemuck::cast_slice(&m.normals));
            out.f32s(&format!("{p}.uvs"), vec![m.uvs.len(), 2], bytemuck::cast_slice(&m.uvs));
            out.u32s(
                &format!("{p}.uv_triangles"),
                vec![m.uv_triangles.len(), 3],
                bytemuck::cast_slice(&m.uv_triangles),
            );
        }

        let header = Header {
            format: FORMAT_NAME.into(),
            version: FORMAT_VERSION,
            name: self.name.clone(),
            source: self.source.clone(),
            albedo: self.albedo.as_ref().map(|a| AlbedoHeader {
                size: a.size,
                encoding: a.encoding,
                synthetic: a.synthetic,
                description: a.description.clone(),
            }),
            landmark_provenance: lm.provenance.clone(),
            region_names: r.vertex.iter().map(|m| m.name.clone()).collect(),
            uv_label_names: r.uv.as_ref().map(|u| u.names.clone()).unwrap_or_default(),
            expression_names: self.expressions.iter().map(|e| e.name.clone()).collect(),
            accessory_names: self.accessories.meshes.iter().map(|a| a.name.clone()).collect(),
            left_eye: self.accessories.left_eye,
            right_eye: self.accessories.right_eye,
            shape_plain: self.shape_plain.is_some(),
            metadata: self.metadata.clone(),
            crc32: BTreeMap::new(),
        };
        let raw: Vec<RawTensor<'_>> = out
            .tensors
            .iter()
            .map(|(name, dtype, shape, b)| RawTensor { name, dtype: *dtype, shape: shape.clone(), data: b })
            .collect();
        write_raw(path, header, &raw)
    }

    /// Loads a model file, memory-mapping its large tensors and checking checksums.
    pub fn load(path: &Path) -> Result<Self> {
        Self::load_with(path, LoadOptions::default())
    }

    /// Loads a model file with options.
    pub fn load_with(path: &Path, opts: LoadOptions) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(|e| MorphError::io(path, e))?;
        let len = file.metadata().map_err(|e| MorphError::io(path, e))?.len();
        if len < 16 {
            return Err(MorphError::corrupt(path, format!("file is {len} bytes, too short for a model file")));
        }
        // SAFETY: the map is read-only; model files are replaced by rename (never
        // modified in place) by `save`, so the mapped bytes do not change under us.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| MorphError::io(path, e))?;
        decode(path, Arc::new(map), opts)
    }

    /// Decodes a model file held in memory (`label` names it in errors). Large
    /// tensors borrow from `bytes` when aligned.
    pub fn from_bytes(bytes: Vec<u8>, label: &Path, opts: LoadOptions) -> Result<Self> {
        if bytes.len() < 16 {
            return Err(MorphError::corrupt(label, format!("{} bytes, too short for a model file", bytes.len())));
        }
        decode(label, Arc::new(bytes), opts)
    }
}

/// One tensor for [`write_raw`]: little-endian bytes in C order.
#[derive(Clone, Debug)]
pub struct RawTensor<'a> {
    pub name: &'a str,
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub data: &'a [u8],
}

/// Low-level writer (used by `save`; tests use it to build inconsistent files):
/// fills `header.crc32` from the tensors, adds the header checksum and writes the
/// safetensors file atomically. Does not check that the tensors make a model.
pub fn write_raw(path: &Path, mut header: Header, tensors: &[RawTensor<'_>]) -> Result<()> {
    header.crc32 = tensors.iter().map(|t| (t.name.to_string(), crc32fast::hash(t.data))).collect();
    let json = serde_json::to_string(&header).map_err(|e| MorphError::Invalid(format!("header: {e}")))?;
    // One key only (a HashMap's order would make the file bytes vary): the value is
    // the CRC-32 of the JSON as 8 hex digits, a space, then the JSON.
    let value = format!("{:08x} {json}", crc32fast::hash(json.as_bytes()));
    let meta = Some(HashMap::from([(META_KEY.to_string(), value)]));
    let mut views = Vec::with_capacity(tensors.len());
    for t in tensors {
        let v = TensorView::new(t.dtype, t.shape.clone(), t.data)
            .map_err(|e| MorphError::Invalid(format!("tensor {}: {e:?}", t.name)))?;
        views.push((t.name.to_string(), v));
    }
    write_atomically(path, |tmp| {
        safetensors::serialize_to_file(views, &meta, tmp).map_err(|e| std::io::Error::other(format!("{e:?}")))
    })
}

/// Writes through `write` into a temporary file beside `path`, syncs it, then
/// renames it over `path`. The temporary file is removed on failure.
pub fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> std::io::Result<()>) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let fname = path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_else(|| "model".into());
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let tmp = dir.join(format!(".{fname}.tmp-{}-{nanos}", std::process::id()));
    let result =
        write(&tmp).and_then(|()| std::fs::File::open(&tmp)?.sync_all()).and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(MorphError::io(path, e));
    }
    Ok(())
}

fn csr<'a>(lines: impl Iterator<Item = &'a [u32]>) -> (Vec<u32>, Vec<u32>) {
    let mut offs = vec![0u32];
    let mut all = Vec::new();
    for l in lines {
        all.extend_from_slice(l);
        offs.push(all.len() as u32);
    }
    (offs, all)
}

// ---------------------------------------------------------------------------
// Loading
// ---------------------------------------------------------------------------

struct In<'a> {
    path: &'a Path,
    st: SafeTensors<'a>,
    base: usize,
    map: &'a SharedBytes,
}

impl<'a> In<'a> {
    fn view(&self, name: &str, dtype: Dtype, shape: &[Option<usize>]) -> Result<Option<TensorView<'a>>> {
        let v = match self.st.tensor(name) {
            Ok(v) => v,
            Err(safetensors::SafeTensorError::TensorNotFound(_)) => return Ok(None),
            Err(e) => return Err(MorphError::corrupt(self.path, format!("tensor {name}: {e:?}"))),
        };
        if v.dtype() != dtype {
            return Err(MorphError::corrupt(
                self.path,
                format!("tensor {name} has dtype {:?}, expected {dtype:?}", v.dtype()),
            ));
        }
        let got = v.shape().to_vec();
        let ok = got.len() == shape.len() && got.iter().zip(shape).all(|(g, s)| s.is_none_or(|s| s == *g));
        if !ok {
            return Err(MorphError::corrupt(self.path, format!("tensor {name} has shape {got:?}, expected {shape:?}")));
        }
        Ok(Some(v))
    }

    fn require(&self, name: &str, dtype: Dtype, shape: &[Option<usize>]) -> Result<TensorView<'a>> {
        self.view(name, dtype, shape)?.ok_or_else(|| MorphError::corrupt(self.path, format!("missing tensor {name}")))
    }

    /// A buffer borrowing the map when aligned and little-endian, else a copy.
    fn buffer<T: bytemuck::Pod>(&self, v: &TensorView<'a>) -> Buffer<T> {
        let data = v.data();
        let start = data.as_ptr() as usize - (**self.map).as_ref().as_ptr() as usize;
        debug_assert!(start >= self.base);
        if cfg!(target_endian = "little") {
            if let Some(b) = Buffer::mapped(self.map.clone(), start..start + data.len()) {
                return b;
            }
        }
        Buffer::owned(copy_le(data))
    }
}

/// Decodes little-endian bytes into a vector of 4- or 1-byte plain numbers.
fn copy_le<T: bytemuck::Pod>(data: &[u8]) -> Vec<T> {
    let n = data.len() / std::mem::size_of::<T>();
    let mut out = vec![T::zeroed(); n];
    let dst: &mut [u8] = bytemuck::cast_slice_mut(&mut out);
    dst.copy_from_slice(&data[..n * std::mem::size_of::<T>()]);
    if cfg!(target_endian = "big") && std::mem::size_of::<T>() == 4 {
        for c in dst.chunks_exact_mut(4) {
            c.reverse();
        }
    }
    out
}

fn vec_of<T: bytemuck::Pod>(v: Option<&TensorView<'_>>) -> Vec<T> {
    v.map(|v| copy_le(v.data())).unwrap_or_default()
}

fn decode(path: &Path, map: SharedBytes, opts: LoadOptions) -> Result<MorphableModel> {
    let bytes: &[u8] = (*map).as_ref();
    let (hlen, meta) = SafeTensors::read_metadata(bytes)
        .map_err(|e| MorphError::corrupt(path, format!("safetensors header: {e:?}")))?;
    let st = SafeTensors::deserialize(bytes).map_err(|e| MorphError::corrupt(path, format!("safetensors: {e:?}")))?;
    let json = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get(META_KEY))
        .ok_or_else(|| MorphError::corrupt(path, "no hifihead metadata in the safetensors header"))?;
    let h = parse_meta(path, json)?;
    if h.format != FORMAT_NAME {
        return Err(MorphError::corrupt(path, format!("format is '{}', expected '{FORMAT_NAME}'", h.format)));
    }
    if h.version != FORMAT_VERSION {
        return Err(MorphError::Version { path: path.into(), found: h.version, supported: FORMAT_VERSION });
    }
    // Every tensor must have a checksum and no checksum may lack its tensor.
    let names: Vec<String> = st.names().into_iter().cloned().collect();
    for name in &names {
        let Some(&want) = h.crc32.get(name) else {
            return Err(MorphError::corrupt(path, format!("tensor {name} has no checksum")));
        };
        if opts.verify_checksums {
            let v = st.tensor(name).map_err(|e| MorphError::corrupt(path, format!("tensor {name}: {e:?}")))?;
            let got = crc32fast::hash(v.data());
            if got != want {
                return Err(MorphError::corrupt(path, format!("tensor {name}: checksum mismatch (data corrupted)")));
            }
        }
    }
    if let Some(missing) = h.crc32.keys().find(|k| !names.contains(k)) {
        return Err(MorphError::corrupt(path, format!("missing tensor {missing}")));
    }
    let inp = In { path, st, base: 8 + hlen, map: &map };

    let mean_v = inp.require("mean", Dtype::F32, &[None, Some(3)])?;
    let n = mean_v.shape()[0];
    let mean: Buffer<[f32; 3]> = inp.buffer(&mean_v);
    let tri: Vec<[u32; 3]> = vec_of(inp.view("topology.triangles", Dtype::U32, &[None, Some(3)])?.as_ref());
    let t = tri.len();
    let uvs: Vec<[f32; 2]> = vec_of(inp.view("topology.uvs", Dtype::F32, &[None, Some(2)])?.as_ref());
    let uv_tri: Vec<[u32; 3]> = vec_of(inp.view("topology.uv_triangles", Dtype::U32, &[Some(t), Some(3)])?.as_ref());

    let basis = |prefix: &str, rows: usize| -> Result<Option<ShapeBasis>> {
        let sig = inp.view(&format!("{prefix}.sigma"), Dtype::F32, &[None])?;
        let Some(sig) = sig else {
            if inp.view(&format!("{prefix}.basis"), Dtype::F32, &[None, None])?.is_some() {
                return Err(MorphError::corrupt(path, format!("{prefix}.basis without {prefix}.sigma")));
            }
            return Ok(None);
        };
        let k = sig.shape()[0];
        let b = inp.require(&format!("{prefix}.basis"), Dtype::F32, &[Some(rows), Some(k)])?;
        Ok(Some(ShapeBasis { basis: inp.buffer(&b), sigma: copy_le(sig.data()) }))
    };
    let shape = basis("shape", 3 * n)?.unwrap_or_default();
    let shape_plain = if h.shape_plain { Some(basis("shape_plain", 3 * n)?.unwrap_or_default()) } else { None };

    let albedo = match &h.albedo {
        None => None,
        Some(ah) => {
            let mv = inp.require("albedo.mean", Dtype::F32, &[None, Some(3)])?;
            let p = mv.shape()[0];
            let texels = inp.view("albedo.texels", Dtype::U32, &[Some(p)])?.map(|v| copy_le::<u32>(v.data()));
            Some(AlbedoModel {
                size: ah.size,
                texels,
                mean: inp.buffer(&mv),
                basis: basis("albedo", 3 * p)?.unwrap_or_default(),
                encoding: ah.encoding,
                synthetic: ah.synthetic,
                description: ah.description.clone(),
            })
        }
    };

    let lv: Vec<[u32; 3]> =
        vec_of(Some(&inp.require("landmarks.vertices", Dtype::U32, &[Some(LANDMARK_COUNT), Some(3)])?));
    let lw: Vec<[f32; 3]> =
        vec_of(Some(&inp.require("landmarks.weights", Dtype::F32, &[Some(LANDMARK_COUNT), Some(3)])?));
    let points = lv.into_iter().zip(lw).map(|(vertices, weights)| SurfacePoint { vertices, weights }).collect();
    let jaw_candidates = match inp.view("landmarks.jaw_offsets", Dtype::U32, &[None])? {
        None => Vec::new(),
        Some(o) => {
            let offs: Vec<u32> = copy_le(o.data());
            let verts: Vec<u32> = vec_of(inp.view("landmarks.jaw_vertices", Dtype::U32, &[None])?.as_ref());
            split_csr(path, "landmarks.jaw", &offs, &verts)?
        }
    };

    let mut regions = RegionMasks::default();
    if let Some(rv) = inp.view("regions.vertex", Dtype::F32, &[Some(h.region_names.len()), Some(n)])? {
        let w: Vec<f32> = copy_le(rv.data());
        for (i, name) in h.region_names.iter().enumerate() {
            regions.vertex.push(VertexMask { name: name.clone(), weights: w[i * n..(i + 1) * n].to_vec() });
        }
    } else if !h.region_names.is_empty() {
        return Err(MorphError::corrupt(path, "region names without regions.vertex"));
    }
    if let Some(uv) = inp.view("regions.uv_labels", Dtype::U8, &[None, None])? {
        let s = uv.shape()[0];
        if uv.shape()[1] != s {
            return Err(MorphError::corrupt(path, "regions.uv_labels is not square"));
        }
        regions.uv = Some(UvLabelMap { size: s as u32, labels: uv.data().to_vec(), names: h.uv_label_names.clone() });
    }

    let mut expressions = Vec::new();
    if let Some(o) = inp.view("expressions.offsets", Dtype::U32, &[Some(h.expression_names.len() + 1)])? {
        let offs: Vec<u32> = copy_le(o.data());
        let idx: Vec<u32> = vec_of(inp.view("expressions.indices", Dtype::U32, &[None])?.as_ref());
        let deltas: Vec<[f32; 3]> =
            vec_of(inp.view("expressions.deltas", Dtype::F32, &[Some(idx.len()), Some(3)])?.as_ref());
        if deltas.len() != idx.len() {
            return Err(MorphError::corrupt(path, "expressions.deltas does not match expressions.indices"));
        }
        let lines = split_csr(path, "expressions", &offs, &idx)?;
        let mut at = 0;
        for (name, line) in h.expression_names.iter().zip(lines) {
            let d = deltas[at..at + line.len()].to_vec();
            at += line.len();
            expressions.push(Expression { name: name.clone(), indices: line, deltas: d });
        }
    } else if !h.expression_names.is_empty() {
        return Err(MorphError::corrupt(path, "expression names without expression tensors"));
    }

    let mut accessories = Accessories { left_eye: h.left_eye, right_eye: h.right_eye, meshes: Vec::new() };
    for (i, name) in h.accessory_names.iter().enumerate() {
        let p = format!("accessory.{i}");
        let positions: Vec<[f32; 3]> =
            vec_of(inp.view(&format!("{p}.positions"), Dtype::F32, &[None, Some(3)])?.as_ref());
        let mut mesh = TriMesh::new(
            positions,
            vec_of(inp.view(&format!("{p}.triangles"), Dtype::U32, &[None, Some(3)])?.as_ref()),
        );
        mesh.normals = vec_of(inp.view(&format!("{p}.normals"), Dtype::F32, &[None, Some(3)])?.as_ref());
        mesh.uvs = vec_of(inp.view(&format!("{p}.uvs"), Dtype::F32, &[None, Some(2)])?.as_ref());
        mesh.uv_triangles = vec_of(inp.view(&format!("{p}.uv_triangles"), Dtype::U32, &[None, Some(3)])?.as_ref());
        accessories.meshes.push(AccessoryMesh { name: name.clone(), mesh });
    }

    let model = MorphableModel {
        name: h.name,
        source: h.source,
        topology: Topology { triangles: tri, uvs, uv_triangles: uv_tri },
        mean,
        shape,
        shape_plain,
        albedo,
        landmarks: LandmarkEmbedding { points, jaw_candidates, provenance: h.landmark_provenance },
        regions,
        expressions,
        accessories,
        metadata: h.metadata,
    };
    model.validate().map_err(|e| MorphError::corrupt(path, e))?;
    Ok(model)
}

fn split_csr(path: &Path, what: &str, offs: &[u32], all: &[u32]) -> Result<Vec<Vec<u32>>> {
    let bad = || MorphError::corrupt(path, format!("{what}: inconsistent offsets"));
    if offs.first() != Some(&0) || offs.last().map(|&l| l as usize) != Some(all.len()) {
        return Err(bad());
    }
    let mut lines = Vec::with_capacity(offs.len().saturating_sub(1));
    for w in offs.windows(2) {
        if w[1] < w[0] || w[1] as usize > all.len() {
            return Err(bad());
        }
        lines.push(all[w[0] as usize..w[1] as usize].to_vec());
    }
    Ok(lines)
}

/// Reads only the header of a model file (cheap: no tensor data is touched).
pub fn read_header(path: &Path) -> Result<Header> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| MorphError::io(path, e))?;
    let mut n = [0u8; 8];
    f.read_exact(&mut n).map_err(|_| MorphError::corrupt(path, "file too short"))?;
    let n = u64::from_le_bytes(n);
    if n > 100_000_000 {
        return Err(MorphError::corrupt(path, format!("header length {n} is absurd")));
    }
    let mut buf = vec![0u8; n as usize];
    f.read_exact(&mut buf).map_err(|_| MorphError::corrupt(path, "file ends inside the header"))?;
    let v: serde_json::Value =
        serde_json::from_slice(&buf).map_err(|e| MorphError::corrupt(path, format!("header JSON: {e}")))?;
    let json = v
        .get("__metadata__")
        .and_then(|m| m.get(META_KEY))
        .and_then(|s| s.as_str())
        .ok_or_else(|| MorphError::corrupt(path, "no hifihead metadata in the safetensors header"))?;
    parse_meta(path, json)
}

/// Checks the `"<crc32 hex> <json>"` metadata value and parses the JSON.
fn parse_meta(path: &Path, value: &str) -> Result<Header> {
    let (crc, json) =
        value.split_once(' ').ok_or_else(|| MorphError::corrupt(path, "metadata value lacks its checksum"))?;
    if crc != format!("{:08x}", crc32fast::hash(json.as_bytes())) {
        return Err(MorphError::corrupt(path, "metadata checksum mismatch (header corrupted)"));
    }
    serde_json::from_str(json).map_err(|e| MorphError::corrupt(path, format!("metadata JSON: {e}")))
}
