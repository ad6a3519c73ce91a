//! The hm08 base mesh (`base.obj`): positions, UVs and quads with their group.

use std::path::Path;

use super::path_err;
use hifihead_morph::Result;

/// One polygon of the base mesh (quads in hm08; triangles are accepted).
#[derive(Clone, Debug, PartialEq)]
pub struct ObjFace {
    /// 0-based position indices.
    pub v: Vec<u32>,
    /// 0-based UV indices (same length as `v`; empty when the file has none).
    pub vt: Vec<u32>,
    /// Index into [`BaseMesh::groups`].
    pub group: u32,
}

/// The parsed base mesh, in MakeHuman units (decimetres) and axes.
#[derive(Clone, Debug, Default)]
pub struct BaseMesh {
    pub positions: Vec<[f64; 3]>,
    /// OBJ texture coordinates as stored (v = 0 at the bottom).
    pub uvs: Vec<[f64; 2]>,
    pub faces: Vec<ObjFace>,
    pub groups: Vec<String>,
}

impl BaseMesh {
    /// Index of a group name.
    pub fn group_index(&self, name: &str) -> Option<u32> {
        self.groups.iter().position(|g| g == name).map(|i| i as u32)
    }
    /// The distinct vertices used by the faces of a group, sorted.
    pub fn group_vertices(&self, name: &str) -> Vec<u32> {
        let Some(g) = self.group_index(name) else { return Vec::new() };
        let mut v: Vec<u32> = self.faces.iter().filter(|f| f.group == g).flat_map(|f| f.v.iter().copied()).collect();
        v.sort_unstable();
        v.dedup();
        v
    }
}

/// Parses an OBJ text (the subset MakeHuman writes: `v`, `vt`, `f`, `g`).
pub fn parse_base_obj(text: &str, path: &Path) -> Result<BaseMesh> {
    let mut m = BaseMesh::default();
    let mut group = 0u32;
    m.groups.push("default".into());
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        let mut it = line.split_ascii_whitespace();
        let Some(tag) = it.next() else { continue };
        let bad = |what: &str| path_err(path, format!("line {}: {what}", ln + 1));
        match tag {
            "v" => {
                let mut p = [0.0; 3];
                for c in &mut p {
                    *c = it
                        .next()
                        .and_then(|s| s.parse::<f64>().ok())
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| bad("bad vertex"))?;
                }
                m.positions.push(p);
            }
            "vt" => {
                let mut p = [0.0; 2];
                for c in &mut p {
                    *c = it
                        .next()
                        .and_then(|s| s.parse::<f64>().ok())
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| bad("bad texture coordinate"))?;
                }
                m.uvs.push(p);
            }
            "g" | "o" => {
                let name = it.next().unwrap_or("default").to_string();
                group = match m.groups.iter().position(|g| *g == name) {
                    Some(i) => i as u32,
                    None => {
                        m.groups.push(name);
                        (m.groups.len() - 1) as u32
                    }
                };
            }
            "f" => {
                let mut f = ObjFace { v: Vec::new(), vt: Vec::new(), group };
                for tok in it {
                    let mut parts = tok.split('/');
                    let vi: i64 = parts.next().and_then(|s| s.parse().ok()).ok_or_else(|| bad("bad face"))?;
                    if vi < 1 || vi as usize > m.positions.len() {
                        return Err(bad("face index out of range"));
                    }
                    f.v.push((vi - 1) as u32);
                    if let Some(t) = parts.next().filter(|s| !s.is_empty()) {
                        let ti: i64 = t.parse().map_err(|_| bad("bad face uv"))?;
                        if ti < 1 || ti as usize > m.uvs.len() {
                            return Err(bad("face uv index out of range"));
                        }
                        f.vt.push((ti - 1) as u32);
                    }
                }
                if f.v.len() < 3 || (!f.vt.is_empty() && f.vt.len() != f.v.len()) {
                    return Err(bad("face needs >= 3 corners with consistent uvs"));
                }
                m.faces.push(f);
            }
            _ => {}
        }
    }
    if m.positions.is_empty() || m.faces.is_empty() {
        return Err(path_err(path, "no vertices or faces"));
    }
    Ok(m)
}

/// Reads `base.obj`.
pub fn read_base_obj(path: &Path) -> Result<BaseMesh> {
    let text = std::fs::read_to_string(path).map_err(|e| hifihead_morph::MorphError::io(path, e))?;
    parse_base_obj(&text, path)
}
