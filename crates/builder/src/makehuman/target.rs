//! Sparse morph targets, `hm08.mirror` and the target catalogue `target.json`.

use std::io::Read;
use std::path::Path;

use super::path_err;
use hifihead_morph::Result;

/// A sparse target: offsets (MakeHuman units) at some vertices of the base mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Target {
    pub indices: Vec<u32>,
    pub offsets: Vec<[f64; 3]>,
}

/// Parses target text: lines `vertex dx dy dz`; `#` comments and blank lines skipped.
pub fn parse_target(text: &str, n_vertices: usize, path: &Path) -> Result<Target> {
    let mut t = Target::default();
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split_ascii_whitespace();
        let bad = || path_err(path, format!("line {}: expected 'vertex dx dy dz'", ln + 1));
        let i: usize = it.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
        if i >= n_vertices {
            return Err(path_err(path, format!("line {}: vertex {i} >= {n_vertices}", ln + 1)));
        }
        let mut d = [0.0; 3];
        for c in &mut d {
            *c = it.next().and_then(|s| s.parse::<f64>().ok()).filter(|x| x.is_finite()).ok_or_else(bad)?;
        }
        t.indices.push(i as u32);
        t.offsets.push(d);
    }
    Ok(t)
}

/// Reads a `.target` or `.target.gz` file (gzip detected by its magic bytes).
pub fn read_target(path: &Path, n_vertices: usize) -> Result<Target> {
    let bytes = std::fs::read(path).map_err(|e| hifihead_morph::MorphError::io(path, e))?;
    let text = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut s = String::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .take(64 << 20)
            .read_to_string(&mut s)
            .map_err(|e| path_err(path, format!("bad gzip: {e}")))?;
        s
    } else {
        String::from_utf8(bytes).map_err(|_| path_err(path, "not UTF-8 text"))?
    };
    parse_target(&text, n_vertices, path)
}

/// Parses `hm08.mirror`: lines `index mirror side`; returns `mirror[i]` and side
/// (`b'l'`, `b'r'`, `b'm'`).
pub fn parse_mirror(text: &str, n_vertices: usize, path: &Path) -> Result<(Vec<u32>, Vec<u8>)> {
    let mut mirror = vec![u32::MAX; n_vertices];
    let mut side = vec![b'm'; n_vertices];
    for (ln, line) in text.lines().enumerate() {
        let mut it = line.split_ascii_whitespace();
        let Some(a) = it.next() else { continue };
        let bad = || path_err(path, format!("line {}: expected 'index mirror side'", ln + 1));
        let i: usize = a.parse().map_err(|_| bad())?;
        let j: usize = it.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
        let s = it.next().and_then(|s| s.bytes().next()).ok_or_else(bad)?;
        if i >= n_vertices || j >= n_vertices {
            return Err(path_err(path, format!("line {}: index out of range", ln + 1)));
        }
        mirror[i] = j as u32;
        side[i] = s;
    }
    if let Some(i) = mirror.iter().position(|&m| m == u32::MAX) {
        return Err(path_err(path, format!("vertex {i} has no mirror entry")));
    }
    Ok((mirror, side))
}

/// Reads `hm08.mirror`.
pub fn read_mirror(path: &Path, n_vertices: usize) -> Result<(Vec<u32>, Vec<u8>)> {
    let text = std::fs::read_to_string(path).map_err(|e| hifihead_morph::MorphError::io(path, e))?;
    parse_mirror(&text, n_vertices, path)
}

/// One modifier of `target.json`: a slider whose negative side blends `negative`
/// targets and whose positive side blends `positive` ones (left/right pairs for
/// sided modifiers: index 0 left, 1 right; unsided ones have one entry).
#[derive(Clone, Debug, PartialEq)]
pub struct TargetCategory {
    pub family: String,
    pub name: String,
    pub sided: bool,
    /// Target names (without extension), `None` when that side has no target.
    pub negative: Vec<Option<String>>,
    pub positive: Vec<Option<String>>,
}

/// Reads the categories of the given families from `target.json`.
pub fn read_target_json(path: &Path, families: &[&str]) -> Result<Vec<TargetCategory>> {
    let text = std::fs::read_to_string(path).map_err(|e| hifihead_morph::MorphError::io(path, e))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| path_err(path, format!("bad JSON: {e}")))?;
    let mut out = Vec::new();
    for fam in families {
        let Some(cats) = v.get(*fam).and_then(|f| f.get("categories")).and_then(|c| c.as_array()) else {
            return Err(path_err(path, format!("no family '{fam}'")));
        };
        for c in cats {
            let name = c.get("name").and_then(|n| n.as_str()).unwrap_or("").to_string();
            let sided = c.get("has_left_and_right").and_then(|b| b.as_bool()).unwrap_or(false);
            let opp = c.get("opposites");
            let get = |k: &str| -> Option<String> {
                opp.and_then(|o| o.get(k)).and_then(|s| s.as_str()).filter(|s| !s.is_empty()).map(str::to_string)
            };
            let (negative, positive) = if sided {
                (vec![get("negative-left"), get("negative-right")], vec![get("positive-left"), get("positive-right")])
            } else {
                (vec![get("negative-unsided")], vec![get("positive-unsided")])
            };
            let mut cat = TargetCategory { family: fam.to_string(), name, sided, negative, positive };
            // Categories without opposites (e.g. shape-round): a single target, positive only.
            if cat.negative.iter().all(Option::is_none) && cat.positive.iter().all(Option::is_none) {
                let ts: Vec<String> = c
                    .get("targets")
                    .and_then(|t| t.as_array())
                    .map(|a| a.iter().filter_map(|s| s.as_str().map(str::to_string)).collect())
                    .unwrap_or_default();
                if ts.is_empty() {
                    continue;
                }
                if sided && ts.len() == 2 {
                    let (l, r) = if ts[0].starts_with("l-") { (0, 1) } else { (1, 0) };
                    cat.positive = vec![Some(ts[l].clone()), Some(ts[r].clone())];
                    cat.negative = vec![None, None];
                } else {
                    cat.sided = false;
                    cat.positive = vec![Some(ts[0].clone())];
                    cat.negative = vec![None];
                }
            }
            out.push(cat);
        }
    }
    Ok(out)
}
