//! Regional pyramid bases (paper §6.1): per UV region, one linear model over the
//! concatenated triplet (albedo at the fitting resolution, albedo and tangent-space
//! normal at the output resolution) restricted to that region's texels.
//!
//! # The model
//! Region `k` has `K_k` components with standard deviations `σ_k` and three
//! [`BasisPart`]s ([`Part::AlbedoLo`], [`Part::AlbedoHi`], [`Part::NormalHi`]), each
//! with its own map side, texel indices (`y · size + x`, sorted, unique), optional
//! per-texel blend weights, a mean (3 numbers per texel) and a basis `3P × K_k`
//! (row-major, stored as bfloat16). For coefficients `x` in units of σ a part's
//! values are `mean + basis · (σ ⊙ x)`; the same `x` drives all three parts, so a fit
//! on the low-resolution albedo ([`Part::AlbedoLo`]) gives the high-resolution
//! albedo and normal map at once (§6.2).
//!
//! Regions may overlap: the map of a part is `Σ_k w_k · value_k` over the regions
//! that hold a texel, with `w_k` the part's weights (1 where absent), divided by
//! `Σ_k w_k` ([`RegionalBases::render`]). The default bases feather the 8 regions of
//! the model's UV label map into one another over a few texels, so the regions blend
//! smoothly at their borders; imported HiFi3D bases carry their own `weight`.
//!
//! Albedo values are in [`RegionalBases::encoding`] (linear for ours, sRGB for the
//! HiFi3D files); normals are unit tangent-space vectors (components in [−1, 1],
//! MikkTSpace convention: +X along +u, +Y to the top of the image), not the
//! `(n + 1)/2` of a PNG.
//!
//! # Columns and σ
//! A PCA over the concatenation would be ruled by its largest part (the
//! high-resolution maps hold 4–16× the texels of the low one). [`build_regional`]
//! weighs each part by `√(P_lo / P_part) · part_weight` before the PCA, so that each
//! counts by area; the stored columns are unit in that weighted metric
//! ([`RegionalBases::part_weights`] says which), and σ is the weighted PCA's. The
//! stored numbers reconstruct the samples in their own units either way.
//!
//! # File (format `hifihead-rpb`, version 1)
//! One safetensors file; `__metadata__["hifihead-rpb"]` holds the CRC-32 of a JSON
//! document ([`RpbHeader`]), a space and the document (region names, encoding, sizes,
//! description, free `metadata`, a CRC-32 per tensor). Tensors per region `i`:
//! `r<i>.sigma` (F32, K), and per part `p` ∈ {`albedo_lo`, `albedo_hi`, `normal_hi`}:
//! `r<i>.<p>.texels` (U32, P), `r<i>.<p>.mean` (F32, P × 3), `r<i>.<p>.basis` (BF16,
//! 3P × K), `r<i>.<p>.weight` (F32, P; optional). Written atomically.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use hifihead_core::dot::bf16_from_f32;
use hifihead_core::Image;
use rayon::prelude::*;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

use crate::error::{MorphError, Result};
use crate::model::{ColourEncoding, UvLabelMap};

/// The format name in the header.
pub const RPB_FORMAT: &str = "hifihead-rpb";
/// The format version this build reads and writes.
pub const RPB_VERSION: u32 = 1;
const META_KEY: &str = "hifihead-rpb";

/// The three maps of a triplet.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Part {
    /// Albedo at the fitting resolution (512² for ours and the paper's).
    AlbedoLo,
    /// Albedo at the output resolution.
    AlbedoHi,
    /// Tangent-space normal at the output resolution.
    NormalHi,
}

impl Part {
    pub const ALL: [Part; 3] = [Part::AlbedoLo, Part::AlbedoHi, Part::NormalHi];

    pub fn name(self) -> &'static str {
        match self {
            Part::AlbedoLo => "albedo_lo",
            Part::AlbedoHi => "albedo_hi",
            Part::NormalHi => "normal_hi",
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

/// One part of a region's model (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct BasisPart {
    /// Side of the square map the texel indices address.
    pub size: u32,
    /// Texels `y · size + x`, sorted and unique.
    pub texels: Vec<u32>,
    /// Per-texel blend weight (> 0); `None` = 1 everywhere.
    pub weight: Option<Vec<f32>>,
    /// 3 numbers per texel.
    pub mean: Vec<f32>,
    /// `3P × K` row-major, bfloat16 bits.
    pub basis: Vec<u16>,
}

impl BasisPart {
    pub fn texel_count(&self) -> usize {
        self.texels.len()
    }

    /// `mean + basis · scaled` (`scaled` = σ ⊙ x), 3 numbers per texel.
    pub fn values(&self, scaled: &[f32]) -> Vec<f32> {
        let k = scaled.len();
        let mut out = self.mean.clone();
        if k == 0 {
            return out;
        }
        out.par_iter_mut().enumerate().for_each(|(r, v)| {
            let row = &self.basis[r * k..(r + 1) * k];
            *v += hifihead_core::dot::dot_bf16(row, scaled);
        });
        out
    }

    /// Weight of texel `j` of this part.
    pub fn weight_at(&self, j: usize) -> f32 {
        self.weight.as_ref().map_or(1.0, |w| w[j])
    }

    fn validate(&self, what: &str, k: usize) -> Result<()> {
        let bad = |m: String| Err(MorphError::Invalid(format!("{what}: {m}")));
        if self.size == 0 || self.size > 8192 {
            return bad(format!("map size {} out of range 1..=8192", self.size));
        }
        let s2 = self.size as u64 * self.size as u64;
        if self.texels.windows(2).any(|w| w[0] >= w[1]) {
            return bad("texels not sorted and unique".into());
        }
        if self.texels.last().is_some_and(|&t| t as u64 >= s2) {
            return bad(format!("texel index outside the {0}×{0} map", self.size));
        }
        let p = self.texels.len();
        if self.mean.len() != 3 * p {
            return bad(format!("mean has {} numbers for {p} texels (3 each)", self.mean.len()));
        }
        if self.basis.len() != 3 * p * k {
            return bad(format!("basis has {} numbers, expected 3 × {p} × {k}", self.basis.len()));
        }
        if let Some(w) = &self.weight {
            if w.len() != p {
                return bad(format!("weight has {} numbers for {p} texels", w.len()));
            }
            if w.iter().any(|v| !v.is_finite() || *v < 0.0) {
                return bad("weight: negative or non-finite value".into());
            }
        }
        // A bfloat16 is non-finite when its 8 exponent bits are all set; the basis is
        // millions of values, so checked on the bits, in parallel chunks.
        let bad_bf16 = |b: &[u16]| b.iter().fold(false, |acc, &v| acc | (v & 0x7f80 == 0x7f80));
        if self.mean.iter().any(|v| !v.is_finite()) || self.basis.par_chunks(1 << 16).any(bad_bf16) {
            return bad("non-finite value".into());
        }
        Ok(())
    }
}

/// One region's model.
#[derive(Clone, Debug, PartialEq)]
pub struct RegionBasis {
    pub name: String,
    /// Standard deviation of each component (coefficients are in units of σ).
    pub sigma: Vec<f32>,
    /// [`Part::ALL`] order.
    pub parts: [BasisPart; 3],
}

impl RegionBasis {
    pub fn components(&self) -> usize {
        self.sigma.len()
    }

    pub fn part(&self, p: Part) -> &BasisPart {
        &self.parts[p.index()]
    }
}

/// Regional pyramid bases of a model's UV layout (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct RegionalBases {
    pub regions: Vec<RegionBasis>,
    /// Encoding of the albedo parts.
    pub encoding: ColourEncoding,
    /// Whether the population is procedural (synthetic), not measured.
    pub synthetic: bool,
    pub description: String,
    /// The PCA's weight of each part ([`Part::ALL`] order; module docs), for the record.
    pub part_weights: [f32; 3],
    pub metadata: serde_json::Value,
}

/// The JSON document of the file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RpbHeader {
    pub format: String,
    pub version: u32,
    pub regions: Vec<RegionHeader>,
    pub encoding: ColourEncoding,
    pub synthetic: bool,
    pub description: String,
    pub part_weights: [f32; 3],
    #[serde(default)]
    pub metadata: serde_json::Value,
    pub crc32: BTreeMap<String, u32>,
}

/// Per-region fields that are not tensors.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RegionHeader {
    pub name: String,
    /// Map side of each part ([`Part::ALL`] order).
    pub sizes: [u32; 3],
}

impl RegionalBases {
    /// Total number of coefficients (Σ_k K_k).
    pub fn components(&self) -> usize {
        self.regions.iter().map(|r| r.components()).sum()
    }

    /// The map side of `part` (the largest over the regions; they agree in a valid file).
    pub fn size(&self, part: Part) -> u32 {
        self.regions.iter().map(|r| r.part(part).size).max().unwrap_or(0)
    }

    /// Checks lengths, indices, sizes and values.
    pub fn validate(&self) -> Result<()> {
        if self.regions.is_empty() {
            return Err(MorphError::Invalid("regional bases: no region".into()));
        }
        for r in &self.regions {
            let k = r.components();
            if r.sigma.iter().any(|s| !s.is_finite() || *s < 0.0) {
                return Err(MorphError::Invalid(format!("region {}: σ negative or non-finite", r.name)));
            }
            for p in Part::ALL {
                r.part(p).validate(&format!("region {} {}", r.name, p.name()), k)?;
                if r.part(p).size != self.size(p) {
                    return Err(MorphError::Invalid(format!(
                        "region {} {}: map size {} differs from the other regions' {}",
                        r.name,
                        p.name(),
                        r.part(p).size,
                        self.size(p)
                    )));
                }
            }
        }
        Ok(())
    }

    /// Bytes of the tensors (what the file costs, less its header).
    pub fn tensor_bytes(&self) -> usize {
        self.regions
            .iter()
            .map(|r| {
                4 * r.sigma.len()
                    + r.parts
                        .iter()
                        .map(|p| {
                            4 * p.texels.len()
                                + 4 * p.mean.len()
                                + 2 * p.basis.len()
                                + 4 * p.weight.as_ref().map_or(0, |w| w.len())
                        })
                        .sum::<usize>()
            })
            .sum()
    }

    /// Splits one flat coefficient vector (regions in order) into per-region slices.
    pub fn split<'a>(&self, flat: &'a [f32]) -> Result<Vec<&'a [f32]>> {
        if flat.len() != self.components() {
            return Err(MorphError::Invalid(format!(
                "regional coefficients: {} numbers for {} components",
                flat.len(),
                self.components()
            )));
        }
        let mut out = Vec::with_capacity(self.regions.len());
        let mut o = 0;
        for r in &self.regions {
            out.push(&flat[o..o + r.components()]);
            o += r.components();
        }
        Ok(out)
    }

    /// The map of `part` for per-region coefficients `coeffs` (σ units): the weighted
    /// mean of the regions' values at each texel (module docs), as a 3-channel image
    /// of the part's size, and the sum of the weights (0 where no region holds the
    /// texel; the image is 0 there).
    pub fn render(&self, part: Part, coeffs: &[&[f32]]) -> (Image<f32>, Image<f32>) {
        let s = self.size(part) as usize;
        let mut acc = Image::new(s, s, 3, 0.0f32);
        let mut wsum = Image::new(s, s, 1, 0.0f32);
        for (r, x) in self.regions.iter().zip(coeffs) {
            let bp = r.part(part);
            let scaled: Vec<f32> = r.sigma.iter().zip(x.iter()).map(|(s, x)| s * x).collect();
            let vals = bp.values(&scaled);
            for (j, &t) in bp.texels.iter().enumerate() {
                let w = bp.weight_at(j);
                let t = t as usize;
                wsum.data_mut()[t] += w;
                for c in 0..3 {
                    acc.data_mut()[3 * t + c] += w * vals[3 * j + c];
                }
            }
        }
        for (px, &w) in acc.data_mut().chunks_mut(3).zip(wsum.data()) {
            if w > 0.0 {
                px.iter_mut().for_each(|v| *v /= w);
            }
        }
        (acc, wsum)
    }

    /// A JSON summary for `model info`.
    pub fn info_json(&self) -> serde_json::Value {
        serde_json::json!({
            "synthetic": self.synthetic,
            "description": self.description,
            "encoding": self.encoding,
            "sizes": {"albedo_lo": self.size(Part::AlbedoLo), "albedo_hi": self.size(Part::AlbedoHi), "normal_hi": self.size(Part::NormalHi)},
            "components": self.components(),
            "tensor_bytes": self.tensor_bytes(),
            "regions": self.regions.iter().map(|r| serde_json::json!({
                "name": r.name,
                "components": r.components(),
                "texels": Part::ALL.map(|p| r.part(p).texel_count()),
            })).collect::<Vec<_>>(),
        })
    }

    /// A few lines for `model info`.
    pub fn info_text(&self) -> String {
        let regions =
            self.regions.iter().map(|r| format!("{} {}", r.name, r.components())).collect::<Vec<_>>().join(", ");
        format!(
            "regional pyramid bases{}: {} regions, {} components ({regions}); albedo {}² → {}², normal {}²; {:.1} MB\n    {}",
            if self.synthetic { " (SYNTHETIC)" } else { "" },
            self.regions.len(),
            self.components(),
            self.size(Part::AlbedoLo),
            self.size(Part::AlbedoHi),
            self.size(Part::NormalHi),
            self.tensor_bytes() as f64 / 1e6,
            self.description
        )
    }

    // -----------------------------------------------------------------------
    // File
    // -----------------------------------------------------------------------

    /// Writes the bases to `path` atomically (validated first).
    pub fn save(&self, path: &Path) -> Result<()> {
        self.validate()?;
        let mut tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
        fn le<T: bytemuck::Pod>(v: &[T]) -> Vec<u8> {
            let b: &[u8] = bytemuck::cast_slice(v);
            let w = std::mem::size_of::<T>();
            let mut out = b.to_vec();
            if cfg!(target_endian = "big") && w > 1 {
                out.chunks_exact_mut(w).for_each(|c| c.reverse());
            }
            out
        }
        for (i, r) in self.regions.iter().enumerate() {
            let k = r.components();
            tensors.push((format!("r{i}.sigma"), Dtype::F32, vec![k], le(&r.sigma)));
            for p in Part::ALL {
                let bp = r.part(p);
                let n = bp.texels.len();
                let pre = format!("r{i}.{}", p.name());
                tensors.push((format!("{pre}.texels"), Dtype::U32, vec![n], le(&bp.texels)));
                tensors.push((format!("{pre}.mean"), Dtype::F32, vec![n, 3], le(&bp.mean)));
                tensors.push((format!("{pre}.basis"), Dtype::BF16, vec![3 * n, k], le(&bp.basis)));
                if let Some(w) = &bp.weight {
                    tensors.push((format!("{pre}.weight"), Dtype::F32, vec![n], le(w)));
                }
            }
        }
        let header = RpbHeader {
            format: RPB_FORMAT.into(),
            version: RPB_VERSION,
            regions: self
                .regions
                .iter()
                .map(|r| RegionHeader { name: r.name.clone(), sizes: Part::ALL.map(|p| r.part(p).size) })
                .collect(),
            encoding: self.encoding,
            synthetic: self.synthetic,
            description: self.description.clone(),
            part_weights: self.part_weights,
            metadata: self.metadata.clone(),
            crc32: tensors.iter().map(|t| (t.0.clone(), crc32fast::hash(&t.3))).collect(),
        };
        let json = serde_json::to_string(&header).map_err(|e| MorphError::Invalid(format!("header: {e}")))?;
        let value = format!("{:08x} {json}", crc32fast::hash(json.as_bytes()));
        let meta = Some(HashMap::from([(META_KEY.to_string(), value)]));
        let mut views = Vec::with_capacity(tensors.len());
        for (name, dtype, shape, data) in &tensors {
            // Zero-sized tensors are legal in safetensors (a region of 0 components).
            let v = TensorView::new(*dtype, shape.clone(), data)
                .map_err(|e| MorphError::Invalid(format!("tensor {name}: {e:?}")))?;
            views.push((name.clone(), v));
        }
        crate::file::write_atomically(path, |tmp| {
            safetensors::serialize_to_file(views, &meta, tmp).map_err(|e| std::io::Error::other(format!("{e:?}")))
        })
    }

    /// The free `metadata` of a file written by [`RegionalBases::save`], from its
    /// header alone (a few kB read, no tensor decoded or checked): for cache checks.
    pub fn read_metadata(path: &Path) -> Result<serde_json::Value> {
        use std::io::Read;
        let corrupt = |m: String| MorphError::corrupt(path, m);
        let mut f = std::fs::File::open(path).map_err(|e| MorphError::io(path, e))?;
        let mut len = [0u8; 8];
        f.read_exact(&mut len).map_err(|e| MorphError::io(path, e))?;
        let n = u64::from_le_bytes(len);
        if n > 100_000_000 {
            return Err(corrupt(format!("header of {n} bytes")));
        }
        let mut head = vec![0u8; n as usize];
        f.read_exact(&mut head).map_err(|e| MorphError::io(path, e))?;
        let doc: serde_json::Value =
            serde_json::from_slice(&head).map_err(|e| corrupt(format!("safetensors header: {e}")))?;
        let value = doc["__metadata__"][META_KEY]
            .as_str()
            .ok_or_else(|| corrupt(format!("no '{META_KEY}' metadata: not a regional-bases file")))?;
        let (crc_hex, json) = value.split_once(' ').ok_or_else(|| corrupt("metadata without a checksum".into()))?;
        if u32::from_str_radix(crc_hex, 16).ok() != Some(crc32fast::hash(json.as_bytes())) {
            return Err(corrupt("header checksum mismatch".into()));
        }
        let header: RpbHeader = serde_json::from_str(json).map_err(|e| corrupt(format!("header JSON: {e}")))?;
        Ok(header.metadata)
    }

    /// Reads a file written by [`RegionalBases::save`]; every problem names the file.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| MorphError::io(path, e))?;
        Self::from_bytes(&bytes, path)
    }

    /// Decodes the bytes of a file (`label` names it in errors).
    pub fn from_bytes(bytes: &[u8], label: &Path) -> Result<Self> {
        let corrupt = |m: String| MorphError::corrupt(label, m);
        let (_, meta) = SafeTensors::read_metadata(bytes).map_err(|e| corrupt(format!("safetensors header: {e:?}")))?;
        let value = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get(META_KEY))
            .ok_or_else(|| corrupt(format!("no '{META_KEY}' metadata: not a regional-bases file")))?
            .clone();
        let (crc_hex, json) = value.split_once(' ').ok_or_else(|| corrupt("metadata without a checksum".into()))?;
        if u32::from_str_radix(crc_hex, 16).ok() != Some(crc32fast::hash(json.as_bytes())) {
            return Err(corrupt("header checksum mismatch".into()));
        }
        let header: RpbHeader = serde_json::from_str(json).map_err(|e| corrupt(format!("header JSON: {e}")))?;
        if header.format != RPB_FORMAT {
            return Err(corrupt(format!("format '{}', expected '{RPB_FORMAT}'", header.format)));
        }
        if header.version != RPB_VERSION {
            return Err(MorphError::Version {
                path: label.to_path_buf(),
                found: header.version,
                supported: RPB_VERSION,
            });
        }
        let st = SafeTensors::deserialize(bytes).map_err(|e| corrupt(format!("safetensors: {e:?}")))?;
        let get = |name: &str, dtype: Dtype, required: bool| -> Result<Option<(Vec<usize>, Vec<u8>)>> {
            let t = match st.tensor(name) {
                Ok(t) => t,
                Err(_) if !required => return Ok(None),
                Err(_) => return Err(corrupt(format!("missing tensor {name}"))),
            };
            if t.dtype() != dtype {
                return Err(corrupt(format!("tensor {name}: dtype {:?}, expected {dtype:?}", t.dtype())));
            }
            let data = t.data().to_vec();
            if header.crc32.get(name) != Some(&crc32fast::hash(&data)) {
                return Err(corrupt(format!("tensor {name}: checksum mismatch")));
            }
            Ok(Some((t.shape().to_vec(), data)))
        };
        fn f32s(b: &[u8]) -> Vec<f32> {
            b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
        }
        fn u32s(b: &[u8]) -> Vec<u32> {
            b.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
        }
        fn u16s(b: &[u8]) -> Vec<u16> {
            b.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect()
        }
        let mut regions = Vec::new();
        for (i, rh) in header.regions.iter().enumerate() {
            let (sh, sb) = get(&format!("r{i}.sigma"), Dtype::F32, true)?.unwrap_or_default();
            let k = sh.first().copied().unwrap_or(0);
            let sigma = f32s(&sb);
            let mut parts = Vec::new();
            for p in Part::ALL {
                let pre = format!("r{i}.{}", p.name());
                let (ts, tb) = get(&format!("{pre}.texels"), Dtype::U32, true)?.unwrap_or_default();
                let n = ts.first().copied().unwrap_or(0);
                let (ms, mb) = get(&format!("{pre}.mean"), Dtype::F32, true)?.unwrap_or_default();
                let (bs, bb) = get(&format!("{pre}.basis"), Dtype::BF16, true)?.unwrap_or_default();
                if ms != [n, 3] || bs != [3 * n, k] {
                    return Err(corrupt(format!(
                        "region {} {}: tensor shapes {ms:?} and {bs:?} do not fit {n} texels × {k} components",
                        rh.name,
                        p.name()
                    )));
                }
                let weight = get(&format!("{pre}.weight"), Dtype::F32, false)?.map(|(_, b)| f32s(&b));
                parts.push(BasisPart {
                    size: rh.sizes[p.index()],
                    texels: u32s(&tb),
                    weight,
                    mean: f32s(&mb),
                    basis: u16s(&bb),
                });
            }
            let [a, b, c]: [BasisPart; 3] = parts.try_into().map_err(|_| corrupt("parts".into()))?;
            regions.push(RegionBasis { name: rh.name.clone(), sigma, parts: [a, b, c] });
        }
        let rb = RegionalBases {
            regions,
            encoding: header.encoding,
            synthetic: header.synthetic,
            description: header.description,
            part_weights: header.part_weights,
            metadata: header.metadata,
        };
        rb.validate().map_err(|e| corrupt(e.to_string()))?;
        Ok(rb)
    }
}

/// Where the regional bases of the model file `model` live: beside it, the model's
/// file name with `.safetensors` replaced by `.rpb.safetensors`.
pub fn beside_model(model: &Path) -> PathBuf {
    let name = model.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let stem = name.strip_suffix(".safetensors").unwrap_or(&name);
    model.with_file_name(format!("{stem}.rpb.safetensors"))
}

// ---------------------------------------------------------------------------
// Region supports
// ---------------------------------------------------------------------------

/// The texels and blend weights of one part of one region, before the PCA.
#[derive(Clone, Debug, PartialEq)]
pub struct PartSupport {
    pub size: u32,
    pub texels: Vec<u32>,
    pub weight: Option<Vec<f32>>,
}

/// A region's three supports ([`Part::ALL`] order).
#[derive(Clone, Debug, PartialEq)]
pub struct RegionSupport {
    pub name: String,
    pub parts: [PartSupport; 3],
}

/// The regions of a UV label map, feathered into one another: at the label map's
/// resolution (the low part), region `k`'s weight is the mean of its indicator over a
/// `(2r + 1)²` box, among labelled texels, normalised so the weights of a texel sum to
/// 1; a region holds the texels where its weight exceeds 10⁻³. At `hi_size` (a
/// multiple of the label map's side) the weights are the low ones sampled bilinearly
/// at the texel centres and normalised again, on the texels whose nearest low texel
/// is labelled (and `hi_valid`, when given, says is covered by the UV layout).
pub fn supports_from_labels(
    labels: &UvLabelMap,
    hi_size: u32,
    feather_px: usize,
    hi_valid: Option<&[bool]>,
) -> Result<Vec<RegionSupport>> {
    let s = labels.size as usize;
    let hs = hi_size as usize;
    if s == 0 || labels.labels.len() != s * s {
        return Err(MorphError::Invalid("UV label map: size and labels disagree".into()));
    }
    if hs < s || !hs.is_multiple_of(s) {
        return Err(MorphError::Invalid(format!("high-resolution side {hs} is not a multiple of the label map's {s}")));
    }
    if hi_valid.is_some_and(|v| v.len() != hs * hs) {
        return Err(MorphError::Invalid("high-resolution coverage has the wrong size".into()));
    }
    let nreg = labels.names.len();
    let labelled: Vec<bool> = labels.labels.iter().map(|&l| (l as usize) < nreg).collect();
    // Box means of each indicator among labelled texels (summed-area tables).
    let sat = |f: &dyn Fn(usize) -> f32| -> Vec<f64> {
        let mut t = vec![0.0f64; (s + 1) * (s + 1)];
        for y in 0..s {
            let mut row = 0.0f64;
            for x in 0..s {
                row += f(y * s + x) as f64;
                t[(y + 1) * (s + 1) + x + 1] = t[y * (s + 1) + x + 1] + row;
            }
        }
        t
    };
    let boxsum = |t: &[f64], x: usize, y: usize| -> f64 {
        let r = feather_px;
        let (x0, y0, x1, y1) = (x.saturating_sub(r), y.saturating_sub(r), (x + r + 1).min(s), (y + r + 1).min(s));
        t[y1 * (s + 1) + x1] - t[y0 * (s + 1) + x1] - t[y1 * (s + 1) + x0] + t[y0 * (s + 1) + x0]
    };
    let count = sat(&|i| labelled[i] as u8 as f32);
    let mut w_lo = vec![vec![0.0f32; s * s]; nreg];
    for (k, wk) in w_lo.iter_mut().enumerate() {
        let t = sat(&|i| (labels.labels[i] as usize == k) as u8 as f32);
        for y in 0..s {
            for x in 0..s {
                let i = y * s + x;
                if labelled[i] {
                    wk[i] = (boxsum(&t, x, y) / boxsum(&count, x, y).max(1.0)) as f32;
                }
            }
        }
    }
    // Normalise (each labelled texel's own label has weight > 0, so the sum is > 0).
    for i in 0..s * s {
        let tot: f32 = w_lo.iter().map(|w| w[i]).sum();
        if tot > 0.0 {
            w_lo.iter_mut().for_each(|w| w[i] /= tot);
        }
    }
    let f = hs / s;
    let sample = |w: &[f32], x: usize, y: usize| -> f32 {
        // Bilinear at the hi texel centre, among labelled low texels only.
        let (fx, fy) = ((x as f32 + 0.5) / f as f32 - 0.5, (y as f32 + 0.5) / f as f32 - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (ax, ay) = (fx - x0, fy - y0);
        let mut acc = 0.0;
        let mut tw = 0.0;
        for (dx, wx) in [(0i64, 1.0 - ax), (1, ax)] {
            for (dy, wy) in [(0i64, 1.0 - ay), (1, ay)] {
                let (xx, yy) = (x0 as i64 + dx, y0 as i64 + dy);
                if xx < 0 || yy < 0 || xx >= s as i64 || yy >= s as i64 {
                    continue;
                }
                let i = yy as usize * s + xx as usize;
                if labelled[i] {
                    acc += wx * wy * w[i];
                    tw += wx * wy;
                }
            }
        }
        if tw > 0.0 {
            acc / tw
        } else {
            0.0
        }
    };
    let mut hi_w = vec![Vec::<(u32, f32)>::new(); nreg];
    for y in 0..hs {
        for x in 0..hs {
            let i = y * hs + x;
            if !labelled[(y / f) * s + x / f] || hi_valid.is_some_and(|v| !v[i]) {
                continue;
            }
            let ws: Vec<f32> = w_lo.iter().map(|w| sample(w, x, y)).collect();
            let tot: f32 = ws.iter().sum();
            if tot <= 0.0 {
                continue;
            }
            for (k, &wk) in ws.iter().enumerate() {
                let wk = wk / tot;
                if wk > 1e-3 {
                    hi_w[k].push((i as u32, wk));
                }
            }
        }
    }
    let mut out = Vec::new();
    for (k, name) in labels.names.iter().enumerate() {
        let lo: Vec<(u32, f32)> =
            w_lo[k].iter().enumerate().filter(|(_, &w)| w > 1e-3).map(|(i, &w)| (i as u32, w)).collect();
        let part = |v: &[(u32, f32)], size: u32| PartSupport {
            size,
            texels: v.iter().map(|p| p.0).collect(),
            weight: Some(v.iter().map(|p| p.1).collect()),
        };
        let (lo_p, hi_p) = (part(&lo, labels.size), part(&hi_w[k], hi_size));
        out.push(RegionSupport { name: name.clone(), parts: [lo_p, hi_p.clone(), hi_p] });
    }
    Ok(out)
}

// ---------------------------------------------------------------------------
// Construction
// ---------------------------------------------------------------------------

/// Options of [`build_regional`].
#[derive(Clone, Debug)]
pub struct RpbBuildOptions {
    /// At most this many components per region (and at most samples − 1).
    pub max_components: usize,
    /// Extra weight of each part in the PCA ([`Part::ALL`] order), on top of the
    /// area weighting (module docs).
    pub part_weights: [f32; 3],
    pub encoding: ColourEncoding,
    pub synthetic: bool,
    pub description: String,
}

impl Default for RpbBuildOptions {
    fn default() -> Self {
        RpbBuildOptions {
            max_components: 16,
            part_weights: [1.0, 1.0, 1.0],
            encoding: ColourEncoding::Linear,
            synthetic: false,
            description: String::new(),
        }
    }
}

/// One sample: albedo at the low size, albedo and normal at the high size (3
/// channels each; normals as unit vectors, not `(n + 1)/2`).
pub type Triplet = [Image<f32>; 3];

/// The regional PCA (§6.1) of `count` samples given by `sample(i)` over `supports`.
/// Samples are read once; each region's weighted vectors are held (f32) while the
/// PCA runs: `count × Σ 3·(P_lo + P_hi + P_n)` numbers. `progress(i)` is told after
/// each sample.
pub fn build_regional(
    supports: &[RegionSupport],
    count: usize,
    mut sample: impl FnMut(usize) -> Result<Triplet>,
    opts: &RpbBuildOptions,
    mut progress: impl FnMut(usize),
) -> Result<RegionalBases> {
    if count < 2 {
        return Err(MorphError::Invalid(format!("regional bases need at least 2 samples, got {count}")));
    }
    if supports.is_empty() {
        return Err(MorphError::Invalid("regional bases: no region".into()));
    }
    // Per region, the weighted length of each part: √(P_lo / P_p) · part_weight.
    let weights: Vec<[f32; 3]> = supports
        .iter()
        .map(|r| {
            let plo = r.parts[0].texels.len().max(1) as f32;
            Part::ALL.map(|p| {
                let pp = r.parts[p.index()].texels.len().max(1) as f32;
                (plo / pp).sqrt() * opts.part_weights[p.index()]
            })
        })
        .collect();
    let dims: Vec<usize> = supports.iter().map(|r| r.parts.iter().map(|p| 3 * p.texels.len()).sum()).collect();
    let mut data: Vec<Vec<f32>> = dims.iter().map(|&d| Vec::with_capacity(d * count)).collect();
    for i in 0..count {
        let tri = sample(i)?;
        for (k, r) in supports.iter().enumerate() {
            for p in Part::ALL {
                let ps = &r.parts[p.index()];
                let img = &tri[p.index()];
                if img.dims() != (ps.size as usize, ps.size as usize) || img.channels() != 3 {
                    return Err(MorphError::Invalid(format!(
                        "sample {i}: {} is {}×{}×{}, expected {}×{}×3",
                        p.name(),
                        img.width(),
                        img.height(),
                        img.channels(),
                        ps.size,
                        ps.size
                    )));
                }
                let w = weights[k][p.index()];
                let d = img.data();
                for &t in &ps.texels {
                    let t = t as usize;
                    data[k].extend_from_slice(&[w * d[3 * t], w * d[3 * t + 1], w * d[3 * t + 2]]);
                }
            }
        }
        progress(i);
    }
    let mut regions = Vec::new();
    for (k, r) in supports.iter().enumerate() {
        let d = dims[k];
        let x = &mut data[k];
        // Mean (f64 sums), then centre in place.
        let mut mean = vec![0.0f64; d];
        for s in x.chunks_exact(d) {
            for (m, &v) in mean.iter_mut().zip(s) {
                *m += v as f64;
            }
        }
        mean.iter_mut().for_each(|m| *m /= count as f64);
        x.par_chunks_exact_mut(d).for_each(|s| {
            for (v, &m) in s.iter_mut().zip(&mean) {
                *v -= m as f32;
            }
        });
        // Gram matrix of the centred samples, its eigenvectors, and the columns; a
        // component below 10⁻⁵ of the first variance is f32 rounding, not data.
        let x: &[f32] = x;
        let pairs: Vec<(usize, usize)> = (0..count).flat_map(|a| (a..count).map(move |b| (a, b))).collect();
        let dots: Vec<f64> = pairs
            .par_iter()
            .map(|&(a, b)| {
                let (sa, sb) = (&x[a * d..(a + 1) * d], &x[b * d..(b + 1) * d]);
                sa.chunks(4096).zip(sb.chunks(4096)).map(|(p, q)| hifihead_core::dot::dot_f32(p, q) as f64).sum()
            })
            .collect();
        let mut g = faer::Mat::<f64>::zeros(count, count);
        for (&(a, b), &v) in pairs.iter().zip(&dots) {
            g.write(a, b, v);
            g.write(b, a, v);
        }
        let (vals, vecs) = crate::pca::sym_eig_desc(&g);
        let top = vals.first().copied().unwrap_or(0.0).max(0.0);
        let kk =
            vals.iter().take(opts.max_components.min(count - 1)).take_while(|&&l| l > 1e-5 * top.max(1e-30)).count();
        let sigma: Vec<f32> = vals[..kk].iter().map(|&l| (l / (count as f64 - 1.0)).sqrt() as f32).collect();
        // Column c = X v_c / √λ_c (unit in the weighted metric).
        let cols: Vec<Vec<f32>> = (0..kk)
            .into_par_iter()
            .map(|c| {
                let inv = 1.0 / vals[c].sqrt();
                let mut col = vec![0.0f64; d];
                for i in 0..count {
                    let v = vecs.read(i, c) * inv;
                    for (o, &xv) in col.iter_mut().zip(&x[i * d..(i + 1) * d]) {
                        *o += v * xv as f64;
                    }
                }
                col.into_iter().map(|v| v as f32).collect()
            })
            .collect();
        // Split into parts, back in the samples' units (÷ the part weight).
        let mut parts = Vec::new();
        let mut off = 0;
        for p in Part::ALL {
            let ps = &r.parts[p.index()];
            let rows = 3 * ps.texels.len();
            let w = weights[k][p.index()];
            let pm: Vec<f32> = mean[off..off + rows].iter().map(|&m| (m / w as f64) as f32).collect();
            let mut basis = vec![0u16; rows * kk];
            for (c, col) in cols.iter().enumerate() {
                for rr in 0..rows {
                    basis[rr * kk + c] = bf16_from_f32(col[off + rr] / w);
                }
            }
            parts.push(BasisPart {
                size: ps.size,
                texels: ps.texels.clone(),
                weight: ps.weight.clone(),
                mean: pm,
                basis,
            });
            off += rows;
        }
        let [a, b, c]: [BasisPart; 3] =
            parts.try_into().map_err(|_| MorphError::Invalid("regional bases: parts".into()))?;
        regions.push(RegionBasis { name: r.name.clone(), sigma, parts: [a, b, c] });
        data[k] = Vec::new();
    }
    let rb = RegionalBases {
        regions,
        encoding: opts.encoding,
        synthetic: opts.synthetic,
        description: opts.description.clone(),
        part_weights: opts.part_weights,
        metadata: serde_json::json!({"samples": count, "max_components": opts.max_components}),
    };
    rb.validate()?;
    Ok(rb)
}

// ---------------------------------------------------------------------------
// A dataset folder
// ---------------------------------------------------------------------------

/// The file-name endings of a dataset triplet: `NAME.albedo512.png` (sRGB albedo at
/// the label map's size), `NAME.albedo2048.png` (sRGB albedo at the high size) and
/// `NAME.normal2048.png` (tangent-space normal stored `(n + 1)/2`, not sRGB).
pub const DATASET_SUFFIXES: [&str; 3] = [".albedo512.png", ".albedo2048.png", ".normal2048.png"];

/// The sample names of a dataset folder (sorted): every `NAME` with a file of one of
/// [`DATASET_SUFFIXES`]; a name lacking one of its three files is an error naming it.
pub fn dataset_names(dir: &Path) -> Result<Vec<String>> {
    let entries = std::fs::read_dir(dir).map_err(|e| MorphError::io(dir, e))?;
    let mut seen: BTreeMap<String, [bool; 3]> = BTreeMap::new();
    for e in entries {
        let e = e.map_err(|e| MorphError::io(dir, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        for (i, suf) in DATASET_SUFFIXES.iter().enumerate() {
            if let Some(stem) = name.strip_suffix(suf) {
                seen.entry(stem.to_string()).or_default()[i] = true;
            }
        }
    }
    if seen.is_empty() {
        return Err(MorphError::import(
            dir,
            format!(
                "no dataset maps (NAME{}, NAME{}, NAME{})",
                DATASET_SUFFIXES[0], DATASET_SUFFIXES[1], DATASET_SUFFIXES[2]
            ),
        ));
    }
    for (stem, has) in &seen {
        if let Some(i) = has.iter().position(|h| !h) {
            return Err(MorphError::import(
                dir.join(format!("{stem}{}", DATASET_SUFFIXES[i])),
                "missing: every sample needs all three maps",
            ));
        }
    }
    Ok(seen.into_keys().collect())
}

/// Reads sample `name` of a dataset folder as a [`Triplet`] (albedo in `encoding`,
/// normals as unit vectors), checking the sizes: `lo` for the first map, `hi` for
/// the other two. Errors name the file.
pub fn read_dataset_triplet(dir: &Path, name: &str, lo: u32, hi: u32, encoding: ColourEncoding) -> Result<Triplet> {
    let mut maps = Vec::new();
    for (i, suf) in DATASET_SUFFIXES.iter().enumerate() {
        let path = dir.join(format!("{name}{suf}"));
        let img = hifihead_core::io::read_rgb8(&path).map_err(|e| MorphError::import(&path, e))?;
        let want = if i == 0 { lo } else { hi } as usize;
        if img.dims() != (want, want) {
            return Err(MorphError::import(
                &path,
                format!("is {}×{}, expected {want}×{want}", img.width(), img.height()),
            ));
        }
        let lut = hifihead_core::colour::linear_from_srgb8_table();
        let data: Vec<f32> = img
            .data()
            .iter()
            .map(|&c| match (i, encoding) {
                (2, _) => c as f32 / 255.0 * 2.0 - 1.0,
                (_, ColourEncoding::Linear) => lut[c as usize],
                (_, ColourEncoding::Srgb) => c as f32 / 255.0,
            })
            .collect();
        let mut f = Image::from_vec(want, want, 3, data).map_err(|e| MorphError::import(&path, e))?;
        if i == 2 {
            for px in f.data_mut().chunks_mut(3) {
                let l = (px[0] * px[0] + px[1] * px[1] + px[2] * px[2]).sqrt();
                if l > 1e-6 {
                    px.iter_mut().for_each(|v| *v /= l);
                } else {
                    px.copy_from_slice(&[0.0, 0.0, 1.0]);
                }
            }
        }
        maps.push(f);
    }
    let [a, b, c]: [Image<f32>; 3] = maps.try_into().map_err(|_| MorphError::Invalid("triplet".into()))?;
    Ok([a, b, c])
}

#[cfg(test)]
mod tests {
    use super::*;
    use hifihead_core::dot::f32_from_bf16;

    fn labels(s: u32) -> UvLabelMap {
        // Left half region 0, right half region 1, bottom rows unlabelled.
        let s_ = s as usize;
        let labels = (0..s_ * s_)
            .map(|i| {
                let (x, y) = (i % s_, i / s_);
                if y >= s_ - 2 {
                    255
                } else if x < s_ / 2 {
                    0
                } else {
                    1
                }
            })
            .collect();
        UvLabelMap { size: s, labels, names: vec!["a".into(), "b".into()] }
    }

    /// Samples `mean + a·pattern_a + b·pattern_b` with known low/high structure.
    fn samples(n: usize, lo: usize, hi: usize) -> Vec<Triplet> {
        let mut rng = hifihead_core::SplitMix64::new(3);
        (0..n)
            .map(|_| {
                let mut u = || (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32 - 0.5;
                let (a, b) = (u(), u());
                let mk = |s: usize, normal: bool| {
                    let mut img = Image::new(s, s, 3, 0.0f32);
                    for y in 0..s {
                        for x in 0..s {
                            let u = (x as f32 + 0.5) / s as f32;
                            for c in 0..3 {
                                let v = if normal {
                                    [0.1 * a * u, 0.1 * b, 1.0][c]
                                } else {
                                    0.4 + 0.1 * c as f32 + a * u * 0.3 + b * 0.2 * (1.0 - u)
                                };
                                img.set(x, y, c, v);
                            }
                        }
                    }
                    img
                };
                [mk(lo, false), mk(hi, false), mk(hi, true)]
            })
            .collect()
    }

    #[test]
    fn supports_feather_and_sum_to_one() {
        let l = labels(16);
        let sup = supports_from_labels(&l, 32, 2, None).unwrap();
        assert_eq!(sup.len(), 2);
        // Weights of a labelled texel sum to 1 at both sizes; none on unlabelled ones.
        for p in [0usize, 1] {
            let size = sup[0].parts[p].size as usize;
            let mut tot = vec![0.0f32; size * size];
            for r in &sup {
                for (t, w) in r.parts[p].texels.iter().zip(r.parts[p].weight.as_ref().unwrap()) {
                    tot[*t as usize] += w;
                }
            }
            let f = size / 16;
            for (i, &t) in tot.iter().enumerate() {
                let lab = l.labels[(i / size / f) * 16 + (i % size) / f];
                if lab == 255 {
                    assert_eq!(t, 0.0, "texel {i}");
                } else {
                    assert!((t - 1.0).abs() < 1e-5, "texel {i}: {t}");
                }
            }
        }
        // Region a reaches 2 texels into b (feathered), and is full far from the border.
        let a = &sup[0].parts[0];
        assert!(a.texels.contains(&(16 * 5 + 9)));
        assert!(!a.texels.contains(&(16 * 5 + 11)));
        let w0 = a.weight.as_ref().unwrap()[a.texels.iter().position(|&t| t == 16 * 5 + 2).unwrap()];
        assert!((w0 - 1.0).abs() < 1e-6);
    }

    #[test]
    fn pca_reconstructs_the_samples_and_the_file_round_trips() {
        let l = labels(16);
        let sup = supports_from_labels(&l, 32, 1, None).unwrap();
        let data = samples(6, 16, 32);
        let opts =
            RpbBuildOptions { max_components: 4, synthetic: true, description: "test".into(), ..Default::default() };
        let mut seen = 0;
        let rb = build_regional(&sup, data.len(), |i| Ok(data[i].clone()), &opts, |_| seen += 1).unwrap();
        assert_eq!(seen, 6);
        // Two degrees of freedom per region (a, b): two components with σ > 0.
        for r in &rb.regions {
            assert_eq!(r.components(), 2, "region {}: σ {:?}", r.name, r.sigma);
        }
        // Sample 0 projected on each region's basis reconstructs every part.
        let mut coeffs = Vec::new();
        for r in &rb.regions {
            // Least squares through the low part (2 unknowns: normal equations).
            let bp = r.part(Part::AlbedoLo);
            let k = r.components();
            let mut ata = [[0.0f64; 2]; 2];
            let mut atb = [0.0f64; 2];
            for (j, &t) in bp.texels.iter().enumerate() {
                for c in 0..3 {
                    let row: Vec<f64> =
                        (0..k).map(|q| (f32_from_bf16(bp.basis[(3 * j + c) * k + q]) * r.sigma[q]) as f64).collect();
                    let y = (data[0][0].data()[3 * t as usize + c] - bp.mean[3 * j + c]) as f64;
                    for a in 0..2 {
                        atb[a] += row[a] * y;
                        for b in 0..2 {
                            ata[a][b] += row[a] * row[b];
                        }
                    }
                }
            }
            let det = ata[0][0] * ata[1][1] - ata[0][1] * ata[1][0];
            let x0 = (atb[0] * ata[1][1] - atb[1] * ata[0][1]) / det;
            let x1 = (ata[0][0] * atb[1] - ata[1][0] * atb[0]) / det;
            coeffs.push(vec![x0 as f32, x1 as f32]);
        }
        let refs: Vec<&[f32]> = coeffs.iter().map(|c| c.as_slice()).collect();
        for p in Part::ALL {
            let (img, w) = rb.render(p, &refs);
            let truth = &data[0][p.index()];
            let mut worst = 0.0f32;
            for (k, &wk) in w.data().iter().enumerate() {
                if wk > 0.0 {
                    for c in 0..3 {
                        worst = worst.max((img.data()[3 * k + c] - truth.data()[3 * k + c]).abs());
                    }
                }
            }
            // bf16 storage: within a few 10⁻³ of values ≤ 1.
            assert!(worst < 6e-3, "{}: worst {worst}", p.name());
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.rpb.safetensors");
        rb.save(&path).unwrap();
        let back = RegionalBases::load(&path).unwrap();
        assert_eq!(back, rb);
        assert_eq!(RegionalBases::read_metadata(&path).unwrap(), rb.metadata);
        // A flipped byte in the data is caught, naming the file.
        let mut bytes = std::fs::read(&path).unwrap();
        let n = bytes.len();
        bytes[n - 3] ^= 0x55;
        let e = RegionalBases::from_bytes(&bytes, &path).unwrap_err().to_string();
        assert!(e.contains("x.rpb.safetensors") && e.contains("checksum"), "{e}");
        assert_eq!(beside_model(Path::new("/m/default-ab.safetensors")), Path::new("/m/default-ab.rpb.safetensors"));
        // A non-finite basis value (bf16 ±∞ or NaN, anywhere in the basis) is refused.
        for bad in [0x7f80u16, 0xff80, 0x7fc1] {
            let mut broken = rb.clone();
            let basis = &mut broken.regions[1].parts[Part::AlbedoHi.index()].basis;
            let last = basis.len() - 1;
            basis[last] = bad;
            let e = broken.validate().unwrap_err().to_string();
            assert!(e.contains("non-finite") && e.contains(&broken.regions[1].name), "{bad:#x}: {e}");
        }
        // The largest finite bf16 is fine.
        let mut big = rb.clone();
        big.regions[0].parts[Part::NormalHi.index()].basis[0] = 0x7f7f;
        big.validate().unwrap();
    }

    #[test]
    fn dataset_folder_names_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let put = |name: &str, s: usize, v: u8| {
            let img = Image::new(s, s, 3, v);
            hifihead_core::io::write_u8(d.join(name), &img).unwrap();
        };
        put("s1.albedo512.png", 512, 128);
        put("s1.albedo2048.png", 2048, 128);
        put("s1.normal2048.png", 2048, 128);
        put("s2.albedo512.png", 512, 100);
        let e = dataset_names(d).unwrap_err().to_string();
        assert!(e.contains("s2.albedo2048.png") && e.contains("missing"), "{e}");
        put("s2.albedo2048.png", 2048, 100);
        put("s2.normal2048.png", 1024, 100);
        assert_eq!(dataset_names(d).unwrap(), vec!["s1".to_string(), "s2".to_string()]);
        let t = read_dataset_triplet(d, "s1", 512, 2048, ColourEncoding::Linear).unwrap();
        assert!((t[0].get(3, 3, 0) - hifihead_core::colour::linear_from_srgb(128.0 / 255.0)).abs() < 1e-3);
        // (128/255)·2 − 1 ≈ 0 on every axis: normalised to a unit vector.
        let n = t[2].pixel(5, 5);
        assert!(((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() < 1e-4);
        let e = read_dataset_triplet(d, "s2", 512, 2048, ColourEncoding::Linear).unwrap_err().to_string();
        assert!(e.contains("s2.normal2048.png") && e.contains("1024×1024, expected 2048×2048"), "{e}");
        std::fs::write(d.join("s1.albedo512.png"), b"not a png").unwrap();
        let e = read_dataset_triplet(d, "s1", 512, 2048, ColourEncoding::Linear).unwrap_err().to_string();
        assert!(e.contains("s1.albedo512.png"), "{e}");
    }
}
