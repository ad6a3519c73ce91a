//! PLY 1.0 reading (ascii, binary little- and big-endian) and writing (ascii, binary
//! little-endian).
//!
//! Vertex properties used: `x y z`, `nx ny nz`, UVs as `u v`, `s t`, `texture_u
//! texture_v` or `texture_s texture_t`; face lists `vertex_indices` (or
//! `vertex_index`) and an optional per-corner `texcoord` list (MeshLab's wedge UVs).
//! Other elements and properties are skipped. PLY UVs have v = 0 at the bottom, like
//! OBJ: v is flipped on read and write. Polygons are fan-triangulated.
//!
//! The writer stores UVs per vertex when they are per vertex (`uv_triangles ==
//! triangles`), else as per-face `texcoord` lists.

use std::path::Path;

use hifihead_core::TriMesh;

use crate::error::{ExportError, Result};
use crate::util::{read_limited, write_atomic};
use crate::MAX_ELEMENTS;

/// How a PLY body is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyFormat {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Clone, Debug)]
enum Property {
    Scalar { name: String, ty: Scalar },
    List { name: String, count: Scalar, item: Scalar },
}

impl Property {
    fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
    /// Smallest encoded size in bytes (binary) — used to bound element counts.
    fn min_size(&self) -> usize {
        match self {
            Property::Scalar { ty, .. } => ty.size(),
            Property::List { count, .. } => count.size(),
        }
    }
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
}

/// Longest polygon we accept in a face list.
const MAX_LIST: u64 = 1024;

/// Reads values one at a time from an ascii or binary body.
enum Body<'a> {
    Ascii { tokens: std::str::SplitAsciiWhitespace<'a>, len: usize },
    Binary { data: &'a [u8], pos: usize, big: bool },
}

impl Body<'_> {
    fn read(&mut self, ty: Scalar, path: &Path) -> Result<f64> {
        match self {
            Body::Ascii { tokens, .. } => {
                let t = tokens.next().ok_or_else(|| ExportError::parse(path, None, "unexpected end of data"))?;
                let v: f64 = t.parse().map_err(|_| ExportError::parse(path, None, format!("bad number {t:?}")))?;
                Ok(v)
            }
            Body::Binary { data, pos, big } => {
                let n = ty.size();
                let end = pos.checked_add(n).filter(|&e| e <= data.len()).ok_or_else(|| {
                    ExportError::parse(path, None, format!("truncated binary data at byte {pos} of {}", data.len()))
                })?;
                let b = &data[*pos..end];
                *pos = end;
                let mut a = [0u8; 8];
                a[..n].copy_from_slice(b);
                if *big {
                    a[..n].reverse();
                }
                Ok(match ty {
                    Scalar::I8 => a[0] as i8 as f64,
                    Scalar::U8 => a[0] as f64,
                    Scalar::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
                    Scalar::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
                    Scalar::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::F64 => f64::from_le_bytes(a),
                })
            }
        }
    }

    fn remaining(&self) -> u64 {
        match self {
            // Each ascii value takes at least one byte: a loose but safe bound.
            Body::Ascii { len, .. } => *len as u64,
            Body::Binary { data, pos, .. } => (data.len() - *pos) as u64,
        }
    }
}

fn parse_header(bytes: &[u8], path: &Path) -> Result<(PlyFormat, Vec<Element>, usize)> {
    if !bytes.starts_with(b"ply") {
        return Err(ExportError::parse(path, Some(1), "not a PLY file (no `ply` magic)"));
    }
    let limit = bytes.len().min(1 << 20);
    let end = bytes[..limit]
        .windows(10)
        .position(|w| w == b"end_header")
        .ok_or_else(|| ExportError::parse(path, None, "no end_header in the first MiB"))?;
    let mut body = end + 10;
    // The header ends with end_header and a newline (\n or \r\n).
    if bytes.get(body) == Some(&b'\r') {
        body += 1;
    }
    if bytes.get(body) == Some(&b'\n') {
        body += 1;
    }
    let header = String::from_utf8_lossy(&bytes[..end]);
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (ln, raw) in header.lines().enumerate().skip(1) {
        let line = ln + 1;
        let toks: Vec<&str> = raw.split_whitespace().collect();
        match toks.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                format = Some(match toks.get(1).copied() {
                    Some("ascii") => PlyFormat::Ascii,
                    Some("binary_little_endian") => PlyFormat::BinaryLittleEndian,
                    Some("binary_big_endian") => PlyFormat::BinaryBigEndian,
                    other => return Err(ExportError::parse(path, Some(line), format!("unknown format {other:?}"))),
                });
            }
            Some("element") => {
                let (Some(name), Some(count)) = (toks.get(1), toks.get(2)) else {
                    return Err(ExportError::parse(path, Some(line), "element needs a name and a count"));
                };
                let count: u64 =
                    count.parse().map_err(|_| ExportError::parse(path, Some(line), format!("bad count {count:?}")))?;
                if count > MAX_ELEMENTS {
                    return Err(ExportError::limit(path, format!("{name} count"), count, MAX_ELEMENTS));
                }
                elements.push(Element { name: name.to_string(), count, props: Vec::new() });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| ExportError::parse(path, Some(line), "property before any element"))?;
                let bad = || ExportError::parse(path, Some(line), format!("bad property line {raw:?}"));
                let prop = if toks.get(1) == Some(&"list") {
                    let count = toks.get(2).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    let item = toks.get(3).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    if matches!(count, Scalar::F32 | Scalar::F64) {
                        return Err(bad());
                    }
                    Property::List { name: toks.get(4).ok_or_else(bad)?.to_string(), count, item }
                } else {
                    let ty = toks.get(1).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    Property::Scalar { name: toks.get(2).ok_or_else(bad)?.to_string(), ty }
                };
                el.props.push(prop);
            }
            Some(other) => {
                return Err(ExportError::parse(path, Some(line), format!("unknown header keyword {other:?}")))
            }
        }
    }
    let format = format.ok_or_else(|| ExportError::parse(path, None, "header has no format line"))?;
    Ok((format, elements, body))
}

const UV_NAMES: [(&str, &str); 4] = [("u", "v"), ("s", "t"), ("texture_u", "texture_v"), ("texture_s", "texture_t")];

/// Parses PLY bytes; `path` is used in messages.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<TriMesh> {
    let (format, elements, body_start) = parse_header(bytes, path)?;
    let data = &bytes[body_start.min(bytes.len())..];
    let mut body = match format {
        PlyFormat::Ascii => {
            let text =
                std::str::from_utf8(data).map_err(|_| ExportError::parse(path, None, "ascii body is not UTF-8"))?;
            Body::Ascii { tokens: text.split_ascii_whitespace(), len: text.len() }
        }
        PlyFormat::BinaryLittleEndian => Body::Binary { data, pos: 0, big: false },
        PlyFormat::BinaryBigEndian => Body::Binary { data, pos: 0, big: true },
    };
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut normals: Vec<[f32; 3]> = Vec::new();
    let mut vuvs: Vec<[f32; 2]> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut wedge_uvs: Vec<[f32; 2]> = Vec::new();
    let mut wedge_tris: Vec<[u32; 3]> = Vec::new();
    let mut saw_vertex = false;
    for el in &elements {
        let min_size: u64 = match format {
            PlyFormat::Ascii => el.props.len() as u64,
            _ => el.props.iter().map(|p| p.min_size() as u64).sum::<u64>(),
        }
        .max(1);
        // A binary body must hold at least count × smallest record size.
        if let Some(need) = el.count.checked_mul(min_size) {
            if need > body.remaining() {
                return Err(ExportError::limit(
                    path,
                    format!("{} data for {} records", el.name, el.count),
                    need,
                    body.remaining(),
                ));
            }
        }
        let idx = |n: &str| el.props.iter().position(|p| p.name() == n);
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        let (xi, yi, zi) = (idx("x"), idx("y"), idx("z"));
        let normal_idx = match (idx("nx"), idx("ny"), idx("nz")) {
            (Some(a), Some(b), Some(c)) => Some([a, b, c]),
            _ => None,
        };
        let uv_idx = UV_NAMES.iter().find_map(|(u, v)| Some([idx(u)?, idx(v)?]));
        let face_idx = idx("vertex_indices").or_else(|| idx("vertex_index"));
        let tc_idx = idx("texcoord");
        if is_vertex {
            if xi.is_none() || yi.is_none() || zi.is_none() {
                return Err(ExportError::parse(path, None, "vertex element lacks x, y or z"));
            }
            saw_vertex = true;
            let cap = el.count.min(1 << 20) as usize;
            positions.reserve(cap);
        }
        if is_face && face_idx.is_none() {
            return Err(ExportError::parse(path, None, "face element lacks vertex_indices"));
        }
        let mut scalars = vec![0.0f64; el.props.len()];
        let mut lists: Vec<Vec<f64>> = vec![Vec::new(); el.props.len()];
        for _ in 0..el.count {
            for (k, p) in el.props.iter().enumerate() {
                match p {
                    Property::Scalar { ty, .. } => scalars[k] = body.read(*ty, path)?,
                    Property::List { count, item, name } => {
                        let n = body.read(*count, path)?;
                        if !(0.0..=MAX_LIST as f64).contains(&n) || n.fract() != 0.0 {
                            return Err(ExportError::limit(
                                path,
                                format!("{name} list length"),
                                n.max(0.0) as u64,
                                MAX_LIST,
                            ));
                        }
                        lists[k].clear();
                        for _ in 0..n as usize {
                            lists[k].push(body.read(*item, path)?);
                        }
                    }
                }
            }
            if is_vertex {
                let (Some(x), Some(y), Some(z)) = (xi, yi, zi) else { continue };
                let p = [scalars[x] as f32, scalars[y] as f32, scalars[z] as f32];
                positions.push(p);
                if let Some([a, b, c]) = normal_idx {
                    normals.push([scalars[a] as f32, scalars[b] as f32, scalars[c] as f32]);
                }
                if let Some([u, v]) = uv_idx {
                    vuvs.push([scalars[u] as f32, 1.0 - scalars[v] as f32]);
                }
            } else if is_face {
                let Some(fi) = face_idx else { continue };
                let poly = &lists[fi];
                if poly.len() < 3 {
                    continue;
                }
                let tc = tc_idx.map(|t| &lists[t]).filter(|t| t.len() == 2 * poly.len());
                let mut ids = Vec::with_capacity(poly.len());
                for &v in poly {
                    if v < 0.0 || v.fract() != 0.0 || v > u32::MAX as f64 {
                        return Err(ExportError::parse(path, None, format!("bad vertex index {v}")));
                    }
                    ids.push(v as u32);
                }
                for k in 1..ids.len() - 1 {
                    triangles.push([ids[0], ids[k], ids[k + 1]]);
                    if let Some(tc) = tc {
                        let base = wedge_uvs.len() as u32;
                        for &c in &[0, k, k + 1] {
                            wedge_uvs.push([tc[2 * c] as f32, 1.0 - tc[2 * c + 1] as f32]);
                        }
                        wedge_tris.push([base, base + 1, base + 2]);
                    }
                }
                if triangles.len() as u64 > MAX_ELEMENTS {
                    return Err(ExportError::limit(path, "triangle count", triangles.len() as u64, MAX_ELEMENTS));
                }
            }
        }
    }
    if !saw_vertex {
        return Err(ExportError::parse(path, None, "no vertex element"));
    }
    let mut mesh = TriMesh::new(positions, triangles);
    mesh.normals = normals;
    if !wedge_tris.is_empty() && wedge_tris.len() == mesh.triangles.len() {
        mesh.uvs = wedge_uvs;
        mesh.uv_triangles = wedge_tris;
    } else if !vuvs.is_empty() {
        mesh.uvs = vuvs;
        mesh.uv_triangles = mesh.triangles.clone();
    }
    mesh.validate().map_err(|e| ExportError::parse(path, None, e))?;
    Ok(mesh)
}

/// Reads a PLY file.
pub fn read_ply(path: impl AsRef<Path>) -> Result<TriMesh> {
    let path = path.as_ref();
    let bytes = read_limited(path)?;
    parse_ply(&bytes, path)
}

/// The PLY encoding of `mesh` (ascii or binary little-endian).
pub fn ply_bytes(mesh: &TriMesh, format: PlyFormat) -> Vec<u8> {
    use std::fmt::Write;
    let per_vertex_uv = mesh.has_uvs() && mesh.uv_triangles == mesh.triangles && mesh.uvs.len() == mesh.positions.len();
    let wedge_uv = mesh.has_uvs() && !per_vertex_uv;
    let has_n = mesh.normals.len() == mesh.positions.len() && !mesh.normals.is_empty();
    let fmt_name = match format {
        PlyFormat::Ascii => "ascii",
        PlyFormat::BinaryLittleEndian => "binary_little_endian",
        PlyFormat::BinaryBigEndian => "binary_big_endian",
    };
    let mut h = format!("ply\nformat {fmt_name} 1.0\ncomment hifihead\nelement vertex {}\n", mesh.positions.len());
    h.push_str("property float x\nproperty float y\nproperty float z\n");
    if has_n {
        h.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if per_vertex_uv {
        h.push_str("property float u\nproperty float v\n");
    }
    let _ = writeln!(h, "element face {}", mesh.triangles.len());
    h.push_str("property list uchar uint vertex_indices\n");
    if wedge_uv {
        h.push_str("property list uchar float texcoord\n");
    }
    h.push_str("end_header\n");
    let mut out = h.into_bytes();
    let uv_of = |i: usize, k: usize| -> [f32; 2] {
        let uv = mesh.uvs[mesh.uv_triangles[i][k] as usize];
        [uv[0], 1.0 - uv[1]]
    };
    match format {
        PlyFormat::Ascii => {
            let mut s = String::new();
            for (i, p) in mesh.positions.iter().enumerate() {
                let _ = write!(s, "{} {} {}", p[0], p[1], p[2]);
                if has_n {
                    let n = mesh.normals[i];
                    let _ = write!(s, " {} {} {}", n[0], n[1], n[2]);
                }
                if per_vertex_uv {
                    let t = mesh.uvs[i];
                    let _ = write!(s, " {} {}", t[0], 1.0 - t[1]);
                }
                s.push('\n');
            }
            for (i, t) in mesh.triangles.iter().enumerate() {
                let _ = write!(s, "3 {} {} {}", t[0], t[1], t[2]);
                if wedge_uv {
                    s.push_str(" 6");
                    for k in 0..3 {
                        let uv = uv_of(i, k);
                        let _ = write!(s, " {} {}", uv[0], uv[1]);
                    }
                }
                s.push('\n');
            }
            out.extend_from_slice(s.as_bytes());
        }
        PlyFormat::BinaryLittleEndian | PlyFormat::BinaryBigEndian => {
            let big = format == PlyFormat::BinaryBigEndian;
            let f =
                |out: &mut Vec<u8>, v: f32| out.extend_from_slice(&if big { v.to_be_bytes() } else { v.to_le_bytes() });
            let u =
                |out: &mut Vec<u8>, v: u32| out.extend_from_slice(&if big { v.to_be_bytes() } else { v.to_le_bytes() });
            for (i, p) in mesh.positions.iter().enumerate() {
                p.iter().for_each(|&c| f(&mut out, c));
                if has_n {
                    mesh.normals[i].iter().for_each(|&c| f(&mut out, c));
                }
                if per_vertex_uv {
                    let t = mesh.uvs[i];
                    f(&mut out, t[0]);
                    f(&mut out, 1.0 - t[1]);
                }
            }
            for (i, t) in mesh.triangles.iter().enumerate() {
                out.push(3);
                t.iter().for_each(|&c| u(&mut out, c));
                if wedge_uv {
                    out.push(6);
                    for k in 0..3 {
                        let uv = uv_of(i, k);
                        f(&mut out, uv[0]);
                        f(&mut out, uv[1]);
                    }
                }
            }
        }
    }
    out
}

/// Writes `mesh` as PLY.
pub fn write_ply(path: impl AsRef<Path>, mesh: &TriMesh, format: PlyFormat) -> Result<()> {
    let path = path.as_ref();
    mesh.validate().map_err(|e| ExportError::invalid(path, e))?;
    write_atomic(path, &ply_bytes(mesh, format))
}
