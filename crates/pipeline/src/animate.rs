//! `hifihead animate`: an ARKit blendshape recording (CSV) becomes a glTF animation of
//! an avatar's morph-target weights, plus a preview strip.
//!
//! Every node of the avatar whose morph targets carry ARKit names (the head; the lower
//! teeth and tongue with their jaw targets) gets one weights channel: key `k` holds the
//! recording's row `k`, a target the recording lacks stays 0. Rows with the same time as
//! the row before are dropped (glTF needs increasing key times). The animation is added
//! to those already in the file. The strip renders the avatar, front view, at evenly
//! spaced moments of the recording.

use std::path::{Path, PathBuf};

use hifihead_export::{Animation, Node, WeightsChannel};
use hifihead_rig::arkit::{read_csv, ReadOptions, Recording};

use crate::{PipelineError, Result};

/// What `animate` needs.
#[derive(Clone, Debug)]
pub struct AnimateInputs<'a> {
    pub avatar: &'a Path,
    pub recording: &'a Path,
    pub out: &'a Path,
    pub force: bool,
    /// Frame rate of `HH:MM:SS:FF` timecodes.
    pub fps: f64,
    /// The preview strip (default: OUT with `.png`); `None` inside means the default.
    pub preview: Option<PathBuf>,
    /// Moments in the strip.
    pub preview_frames: usize,
}

/// The outcome: JSON for `--json`, text for people.
#[derive(Debug)]
pub struct AnimateReport {
    pub json: serde_json::Value,
    pub text: String,
}

/// The weights of `node`'s targets at every row of `rec` (key-major), and how many of
/// its targets the recording drives.
fn channel(node: &Node, rec: &Recording, rows: &[usize]) -> (Vec<f32>, usize) {
    let map: Vec<Option<usize>> =
        node.morph_targets.iter().map(|t| rec.names.iter().position(|n| n.eq_ignore_ascii_case(&t.name))).collect();
    let driven = map.iter().filter(|m| m.is_some()).count();
    let mut w = Vec::with_capacity(rows.len() * map.len());
    for &r in rows {
        for m in &map {
            w.push(m.map_or(0.0, |k| rec.weights[r][k]));
        }
    }
    (w, driven)
}

/// `node` with its morph targets applied at `weights`.
pub(crate) fn posed(node: &Node, weights: &[f32]) -> Node {
    let mut out = node.clone();
    for (t, &w) in node.morph_targets.iter().zip(weights) {
        if w == 0.0 {
            continue;
        }
        for (p, d) in out.mesh.positions.iter_mut().zip(&t.position_deltas) {
            for a in 0..3 {
                p[a] += w * d[a];
            }
        }
    }
    out.mesh.normals.clear();
    out.mesh.compute_normals();
    out.morph_targets.clear();
    out
}

/// Runs `animate`.
pub fn run_animate(inputs: &AnimateInputs) -> Result<AnimateReport> {
    if inputs.out.exists() && !inputs.force {
        return Err(PipelineError::OutputExists { path: inputs.out.to_path_buf() });
    }
    if !(inputs.fps > 0.0 && inputs.fps.is_finite()) {
        return Err(PipelineError::Options(format!("--fps must be positive, got {}", inputs.fps)));
    }
    let rec = read_csv(inputs.recording, &ReadOptions { fps: inputs.fps })?;
    let mut scene = hifihead_export::read_scene(inputs.avatar)
        .map_err(|e| PipelineError::Options(format!("reading the avatar: {e}")))?;
    // Increasing key times.
    let mut rows = Vec::new();
    let mut dropped = 0usize;
    for (i, &t) in rec.times_s.iter().enumerate() {
        match rows.last() {
            Some(&j) if t <= rec.times_s[j] => dropped += 1,
            _ => rows.push(i),
        }
    }
    let times: Vec<f32> = rows.iter().map(|&r| rec.times_s[r]).collect();
    let mut channels = Vec::new();
    let mut driven_nodes = Vec::new();
    for node in &scene.nodes {
        if node.morph_targets.is_empty() {
            continue;
        }
        let (weights, driven) = channel(node, &rec, &rows);
        if driven == 0 {
            continue;
        }
        driven_nodes
            .push(serde_json::json!({"node": node.name, "targets": node.morph_targets.len(), "driven": driven}));
        channels.push(WeightsChannel { node: node.name.clone(), times_s: times.clone(), weights });
    }
    if channels.is_empty() {
        return Err(PipelineError::Options(format!(
            "{}: no node has morph targets named like the recording's blendshapes ({} ...)",
            inputs.avatar.display(),
            rec.names.iter().take(3).cloned().collect::<Vec<_>>().join(", ")
        )));
    }
    let name = inputs.recording.file_stem().and_then(|s| s.to_str()).unwrap_or("arkit").to_string();
    scene.animations.push(Animation { name: name.clone(), channels: channels.clone() });
    hifihead_export::write_scene(inputs.out, &scene)?;

    // Preview strip.
    let preview = inputs.preview.clone().unwrap_or_else(|| inputs.out.with_extension("png"));
    let k = inputs.preview_frames.clamp(1, 16).min(rows.len());
    let picks: Vec<usize> = (0..k).map(|i| if k == 1 { 0 } else { i * (rows.len() - 1) / (k - 1) }).collect();
    let mut frames = Vec::new();
    for &key in &picks {
        let nodes: Vec<Node> = scene
            .nodes
            .iter()
            .map(|n| match channels.iter().find(|c| c.node == n.name) {
                Some(c) => {
                    let nt = n.morph_targets.len();
                    posed(n, &c.weights[key * nt..(key + 1) * nt])
                }
                None => n.clone(),
            })
            .collect();
        frames.push(crate::avatar::preview_sheet(&nodes, &[0.0], 256)?);
    }
    let strip = hifihead_render::preview::contact_sheet(&frames, frames.len(), [0.18, 0.19, 0.21]);
    hifihead_core::io::write_srgb(&preview, &strip).map_err(PipelineError::write("preview"))?;

    let mut warnings = rec.warnings.clone();
    if dropped > 0 {
        warnings.push(format!("{dropped} row(s) with a repeated time were dropped"));
    }
    let json = serde_json::json!({
        "avatar": inputs.avatar,
        "recording": inputs.recording,
        "out": inputs.out,
        "preview": preview,
        "animation": name,
        "keys": times.len(),
        "duration_s": times.last().copied().unwrap_or(0.0),
        "blendshapes_in_recording": rec.names.len(),
        "nodes": driven_nodes,
        "preview_keys": picks,
        "warnings": warnings,
    });
    let mut text = format!(
        "animation '{name}' written to {}: {} keys over {:.2} s on {} node(s); preview strip {}",
        inputs.out.display(),
        times.len(),
        times.last().copied().unwrap_or(0.0),
        channels.len(),
        preview.display()
    );
    for w in &warnings {
        text.push_str(&format!("\nwarning: {w}"));
    }
    Ok(AnimateReport { json, text })
}
