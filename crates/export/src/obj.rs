//! Wavefront OBJ (+MTL) reading and writing.
//!
//! Read: `v` (extra colour values ignored), `vt` (v flipped: OBJ's v = 0 is the bottom
//! row, ours the top), `vn`, `f` with `v`, `v/vt`, `v//vn`, `v/vt/vn` and negative
//! (relative) indices; polygons are fan-triangulated; `mtllib` is parsed when the file
//! exists (`newmtl`, `Kd`, `map_Kd`, `norm`/`map_Bump`/`bump`). OBJ normals are per
//! corner; a vertex gets the normalised sum of the normals its corners use. Faces
//! without `vt` in a file that has UVs get a UV at (0, 0). Other statements (`o`, `g`,
//! `s`, `usemtl`, `l`, ...) are ignored.
//!
//! Write: `v`, `vt` (flipped), `vn`, `f v/vt/vn`, numbers in Rust's shortest
//! round-trip form (so write → read is exact); a material goes to `<stem>.mtl` beside.

use std::path::{Path, PathBuf};

use hifihead_core::TriMesh;

use crate::error::{ExportError, Result};
use crate::util::{read_limited, write_atomic};
use crate::{Material, MAX_ELEMENTS};

/// A material of an MTL file (the part we use).
#[derive(Clone, Debug, PartialEq)]
pub struct ObjMaterial {
    pub name: String,
    /// `Kd`, linear RGB.
    pub diffuse: [f32; 3],
    /// `map_Kd`: on read resolved against the MTL's folder; on write written as given
    /// (normally a file name beside the OBJ).
    pub diffuse_map: Option<PathBuf>,
    /// `norm` (tangent-space normal map), also read from `map_Bump`/`bump`.
    pub normal_map: Option<PathBuf>,
}

impl Default for ObjMaterial {
    fn default() -> Self {
        ObjMaterial { name: "material".into(), diffuse: [1.0, 1.0, 1.0], diffuse_map: None, normal_map: None }
    }
}

impl ObjMaterial {
    /// The PBR material with the texture files loaded (sRGB base colour decoded to
    /// linear; normal map as stored values / 255).
    pub fn to_material(&self) -> Result<Material> {
        let mut m = Material {
            name: self.name.clone(),
            base_color_factor: [self.diffuse[0], self.diffuse[1], self.diffuse[2], 1.0],
            ..Default::default()
        };
        if let Some(p) = &self.diffuse_map {
            m.base_color_texture =
                Some(hifihead_core::io::read_rgb_linear(p).map_err(|e| ExportError::parse(p, None, e.to_string()))?);
            m.base_color_factor = [1.0, 1.0, 1.0, 1.0];
        }
        if let Some(p) = &self.normal_map {
            let img = hifihead_core::io::read_rgb8(p).map_err(|e| ExportError::parse(p, None, e.to_string()))?;
            m.normal_texture = Some(img.map(|c| c as f32 / 255.0));
        }
        Ok(m)
    }
}

/// An OBJ file: the mesh and the materials of its MTL library.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ObjFile {
    pub mesh: TriMesh,
    /// `mtllib` as written in the file.
    pub mtllib: Option<String>,
    /// Materials of the MTL file (empty when absent or unreadable).
    pub materials: Vec<ObjMaterial>,
}

fn parse_f32(path: &Path, line: usize, tok: Option<&str>, what: &str) -> Result<f32> {
    let tok = tok.ok_or_else(|| ExportError::parse(path, Some(line), format!("missing {what}")))?;
    let v: f32 = tok.parse().map_err(|_| ExportError::parse(path, Some(line), format!("bad {what} {tok:?}")))?;
    if !v.is_finite() {
        return Err(ExportError::parse(path, Some(line), format!("non-finite {what} {tok:?}")));
    }
    Ok(v)
}

/// Resolves a 1-based (or negative, relative) OBJ index against `count` items.
fn resolve(path: &Path, line: usize, tok: &str, count: usize, what: &str) -> Result<u32> {
    let i: i64 = tok.parse().map_err(|_| ExportError::parse(path, Some(line), format!("bad {what} index {tok:?}")))?;
    let idx = if i > 0 {
        i - 1
    } else if i < 0 {
        count as i64 + i
    } else {
        -1
    };
    if idx < 0 || idx >= count as i64 {
        return Err(ExportError::parse(
            path,
            Some(line),
            format!("{what} index {i} out of range (1..={count} defined so far)"),
        ));
    }
    Ok(idx as u32)
}

/// Parses OBJ text; `path` is used in messages and to find the MTL file.
pub fn parse_obj(bytes: &[u8], path: &Path) -> Result<ObjFile> {
    let text = String::from_utf8_lossy(bytes);
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut tex: Vec<[f32; 2]> = Vec::new();
    let mut vn: Vec<[f32; 3]> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut uv_tris: Vec<[Option<u32>; 3]> = Vec::new();
    let mut corner_normals: Vec<(u32, u32)> = Vec::new();
    let mut mtllib = None;
    // Some exporters (e.g. the HiFi3D topology file) write `f v/vt/vn` corners but no
    // `vn` lines at all: such dangling normal indices are ignored (normals are then
    // computed from the geometry). With any `vn` line present they must resolve.
    let has_normals = text.lines().any(|l| l.trim_start().starts_with("vn"));
    for (ln, raw) in text.lines().enumerate() {
        let line = ln + 1;
        let l = raw.split('#').next().unwrap_or("").trim();
        let mut it = l.split_whitespace();
        let Some(key) = it.next() else { continue };
        match key {
            "v" => {
                let x = parse_f32(path, line, it.next(), "x")?;
                let y = parse_f32(path, line, it.next(), "y")?;
                let z = parse_f32(path, line, it.next(), "z")?;
                positions.push([x, y, z]);
            }
            "vt" => {
                let u = parse_f32(path, line, it.next(), "u")?;
                let v = match it.next() {
                    Some(t) => parse_f32(path, line, Some(t), "v")?,
                    None => 0.0,
                };
                tex.push([u, 1.0 - v]);
            }
            "vn" => {
                let x = parse_f32(path, line, it.next(), "nx")?;
                let y = parse_f32(path, line, it.next(), "ny")?;
                let z = parse_f32(path, line, it.next(), "nz")?;
                vn.push([x, y, z]);
            }
            "f" => {
                let mut corners: Vec<(u32, Option<u32>, Option<u32>)> = Vec::new();
                for tok in it {
                    let mut parts = tok.split('/');
                    let v = resolve(path, line, parts.next().unwrap_or(""), positions.len(), "vertex")?;
                    let t = match parts.next() {
                        Some(s) if !s.is_empty() => Some(resolve(path, line, s, tex.len(), "texture")?),
                        _ => None,
                    };
                    let n = match parts.next() {
                        Some(s) if !s.is_empty() && has_normals => Some(resolve(path, line, s, vn.len(), "normal")?),
                        _ => None,
                    };
                    corners.push((v, t, n));
                }
                if corners.len() < 3 {
                    return Err(ExportError::parse(path, Some(line), format!("face with {} vertices", corners.len())));
                }
                for (v, _, n) in &corners {
                    if let Some(n) = n {
                        corner_normals.push((*v, *n));
                    }
                }
                for k in 1..corners.len() - 1 {
                    let c = [corners[0], corners[k], corners[k + 1]];
                    triangles.push([c[0].0, c[1].0, c[2].0]);
                    uv_tris.push([c[0].1, c[1].1, c[2].1]);
                }
                if triangles.len() as u64 > MAX_ELEMENTS {
                    return Err(ExportError::limit(path, "triangle count", triangles.len() as u64, MAX_ELEMENTS));
                }
            }
            "mtllib" => {
                let rest = l["mtllib".len()..].trim();
                if !rest.is_empty() {
                    mtllib = Some(rest.to_string());
                }
            }
            _ => {}
        }
        if positions.len() as u64 > MAX_ELEMENTS {
            return Err(ExportError::limit(path, "vertex count", positions.len() as u64, MAX_ELEMENTS));
        }
    }
    let mut mesh = TriMesh::new(positions, triangles);
    if uv_tris.iter().flatten().any(|t| t.is_some()) {
        let fallback = tex.len() as u32;
        let mut need_fallback = false;
        mesh.uv_triangles = uv_tris
            .iter()
            .map(|t| {
                t.map(|c| {
                    c.unwrap_or_else(|| {
                        need_fallback = true;
                        fallback
                    })
                })
            })
            .collect();
        if need_fallback {
            tex.push([0.0, 0.0]);
        }
        mesh.uvs = tex;
    }
    if !corner_normals.is_empty() {
        let mut acc = vec![[0.0f64; 3]; mesh.positions.len()];
        for (v, n) in corner_normals {
            for k in 0..3 {
                acc[v as usize][k] += vn[n as usize][k] as f64;
            }
        }
        let computed = hifihead_core::mesh::vertex_normals(&mesh.positions, &mesh.triangles);
        mesh.normals = acc
            .iter()
            .zip(computed)
            .map(|(a, c)| {
                let l = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                if l > 0.0 {
                    [(a[0] / l) as f32, (a[1] / l) as f32, (a[2] / l) as f32]
                } else {
                    c
                }
            })
            .collect();
    }
    mesh.validate().map_err(|e| ExportError::parse(path, None, e))?;
    let materials = match &mtllib {
        Some(lib) => {
            let mtl = path.parent().unwrap_or(Path::new("")).join(lib);
            match read_limited(&mtl) {
                Ok(b) => parse_mtl(&b, &mtl)?,
                Err(_) => Vec::new(),
            }
        }
        None => Vec::new(),
    };
    Ok(ObjFile { mesh, mtllib, materials })
}

/// Parses MTL text; texture paths are resolved against `path`'s folder.
pub fn parse_mtl(bytes: &[u8], path: &Path) -> Result<Vec<ObjMaterial>> {
    let text = String::from_utf8_lossy(bytes);
    let dir = path.parent().unwrap_or(Path::new(""));
    let mut out: Vec<ObjMaterial> = Vec::new();
    for (ln, raw) in text.lines().enumerate() {
        let line = ln + 1;
        let l = raw.split('#').next().unwrap_or("").trim();
        let mut it = l.split_whitespace();
        let Some(key) = it.next() else { continue };
        // The file name is the last token (options such as `-bm 1.0` come before it).
        let last = l.split_whitespace().last().filter(|_| l.split_whitespace().count() > 1);
        match key {
            "newmtl" => out.push(ObjMaterial { name: l["newmtl".len()..].trim().to_string(), ..Default::default() }),
            "Kd" => {
                let r = parse_f32(path, line, it.next(), "Kd red")?;
                let g = parse_f32(path, line, it.next(), "Kd green")?;
                let b = parse_f32(path, line, it.next(), "Kd blue")?;
                if let Some(m) = out.last_mut() {
                    m.diffuse = [r, g, b];
                }
            }
            "map_Kd" => {
                if let (Some(m), Some(f)) = (out.last_mut(), last) {
                    m.diffuse_map = Some(dir.join(f));
                }
            }
            "norm" | "map_Bump" | "map_bump" | "bump" => {
                if let (Some(m), Some(f)) = (out.last_mut(), last) {
                    m.normal_map = Some(dir.join(f));
                }
            }
            _ => {}
        }
    }
    Ok(out)
}

/// Reads an OBJ file (and its MTL when present).
pub fn read_obj(path: impl AsRef<Path>) -> Result<ObjFile> {
    let path = path.as_ref();
    let bytes = read_limited(path)?;
    parse_obj(&bytes, path)
}

/// The OBJ text of `mesh`; `mtl` = (MTL file name, material name) to reference.
pub fn obj_string(mesh: &TriMesh, mtl: Option<(&str, &str)>) -> String {
    use std::fmt::Write;
    let mut s = String::with_capacity(mesh.positions.len() * 40 + mesh.triangles.len() * 30);
    s.push_str("# hifihead\n");
    if let Some((lib, name)) = mtl {
        let _ = writeln!(s, "mtllib {lib}");
        let _ = writeln!(s, "usemtl {name}");
    }
    for p in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p[0], p[1], p[2]);
    }
    for t in &mesh.uvs {
        let _ = writeln!(s, "vt {} {}", t[0], 1.0 - t[1]);
    }
    for n in &mesh.normals {
        let _ = writeln!(s, "vn {} {} {}", n[0], n[1], n[2]);
    }
    let has_uv = mesh.has_uvs();
    let has_n = !mesh.normals.is_empty();
    for (i, t) in mesh.triangles.iter().enumerate() {
        s.push('f');
        for k in 0..3 {
            let v = t[k] + 1;
            match (has_uv, has_n) {
                (true, true) => {
                    let _ = write!(s, " {v}/{}/{v}", mesh.uv_triangles[i][k] + 1);
                }
                (true, false) => {
                    let _ = write!(s, " {v}/{}", mesh.uv_triangles[i][k] + 1);
                }
                (false, true) => {
                    let _ = write!(s, " {v}//{v}");
                }
                (false, false) => {
                    let _ = write!(s, " {v}");
                }
            }
        }
        s.push('\n');
    }
    s
}

/// The MTL text of one material.
pub fn mtl_string(m: &ObjMaterial) -> String {
    let mut s = format!(
        "# hifihead\nnewmtl {}\nKa 0 0 0\nKd {} {} {}\nKs 0 0 0\nd 1\nillum 1\n",
        m.name, m.diffuse[0], m.diffuse[1], m.diffuse[2]
    );
    if let Some(p) = &m.diffuse_map {
        s.push_str(&format!("map_Kd {}\n", p.display()));
    }
    if let Some(p) = &m.normal_map {
        s.push_str(&format!("norm {}\nmap_Bump {}\n", p.display(), p.display()));
    }
    s
}

/// Writes `mesh` as OBJ; with a material, also `<stem>.mtl` beside it (texture paths
/// written as given, normally file names in the same folder).
pub fn write_obj(path: impl AsRef<Path>, mesh: &TriMesh, material: Option<&ObjMaterial>) -> Result<()> {
    let path = path.as_ref();
    mesh.validate().map_err(|e| ExportError::invalid(path, e))?;
    let mtl_name = format!("{}.mtl", path.file_stem().map(|s| s.to_string_lossy()).unwrap_or_default());
    if let Some(m) = material {
        write_atomic(&path.with_file_name(&mtl_name), mtl_string(m).as_bytes())?;
    }
    let text = obj_string(mesh, material.map(|m| (mtl_name.as_str(), m.name.as_str())));
    write_atomic(path, text.as_bytes())
}
