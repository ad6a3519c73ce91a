//! The UV segmentation label map `segmentation/body_parts_segmentation.{png,yaml}`.

use std::path::Path;

use super::path_err;
use hifihead_morph::Result;

/// A UV label image and its colour → name table.
#[derive(Clone, Debug)]
pub struct LabelMap {
    pub width: usize,
    pub height: usize,
    /// Label index per pixel (row 0 = top = v 1 in OBJ UVs); `u8::MAX` = unknown colour.
    pub labels: Vec<u8>,
    pub names: Vec<String>,
}

impl LabelMap {
    /// Label name at an OBJ UV (v = 0 at the bottom), nearest pixel.
    pub fn label_at(&self, u: f64, v: f64) -> Option<&str> {
        let x = ((u * self.width as f64).floor() as i64).clamp(0, self.width as i64 - 1) as usize;
        let y = (((1.0 - v) * self.height as f64).floor() as i64).clamp(0, self.height as i64 - 1) as usize;
        let l = self.labels[y * self.width + x];
        self.names.get(l as usize).map(String::as_str)
    }
}

/// Parses the YAML colour table (`colors:` then `  name: [r, g, b]` lines).
pub fn parse_label_yaml(text: &str, path: &Path) -> Result<Vec<(String, [u8; 3])>> {
    let mut out = Vec::new();
    for line in text.lines() {
        let t = line.trim();
        let Some((name, rest)) = t.split_once(':') else { continue };
        let rest = rest.trim();
        if !rest.starts_with('[') {
            continue;
        }
        let nums: Vec<u8> =
            rest.trim_matches(|c| c == '[' || c == ']').split(',').filter_map(|s| s.trim().parse().ok()).collect();
        if nums.len() != 3 {
            return Err(path_err(path, format!("bad colour for '{name}'")));
        }
        out.push((name.trim().to_string(), [nums[0], nums[1], nums[2]]));
    }
    if out.is_empty() {
        return Err(path_err(path, "no colours"));
    }
    Ok(out)
}

/// Reads the label PNG and YAML.
pub fn read_label_map(png: &Path, yaml: &Path) -> Result<LabelMap> {
    let text = std::fs::read_to_string(yaml).map_err(|e| hifihead_morph::MorphError::io(yaml, e))?;
    let table = parse_label_yaml(&text, yaml)?;
    let img = hifihead_core::io::read_rgb8(png).map_err(|e| path_err(png, e))?;
    let (w, h) = img.dims();
    let mut labels = vec![u8::MAX; w * h];
    for (i, px) in img.data().chunks_exact(3).enumerate() {
        if let Some(k) = table.iter().position(|(_, c)| c[0] == px[0] && c[1] == px[1] && c[2] == px[2]) {
            labels[i] = k as u8;
        }
    }
    Ok(LabelMap { width: w, height: h, labels, names: table.into_iter().map(|(n, _)| n).collect() })
}
