//! `report.html`: the build's report for people — one self-contained page beside the
//! avatar that shows the pictures the build wrote (by relative path, so the folder can
//! be moved) and the numbers of `report.json`: timings, selected views, losses, the
//! refinement, the rig, warnings.

use std::fmt::Write as _;
use std::path::Path;

use serde_json::Value;

use crate::{PipelineError, Result};

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn num(v: &Value, digits: usize) -> String {
    match v {
        Value::Number(n) => n.as_f64().map_or_else(|| n.to_string(), |x| format!("{x:.digits$}")),
        Value::Null => "—".into(),
        Value::String(s) => esc(s),
        other => esc(&other.to_string()),
    }
}

/// The peak resident memory of this process (MiB), where the OS tells it (Linux).
pub fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some((kib / 1024.0 * 10.0).round() / 10.0)
}

/// Resets the peak resident memory that [`peak_memory_mib`] reads (Linux: `5` into
/// `/proc/self/clear_refs`), so that a later reading is the peak since now; returns
/// whether it could (elsewhere the peak stays the whole process's).
pub fn reset_peak_memory() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// Writes `dir/report.html` from `report` (the JSON of `report.json`); pictures are
/// shown when they exist in `dir`.
pub fn write_report_html(dir: &Path, report: &Value) -> Result<()> {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>hifihead build report</title>\
         <style>body{{font-family:system-ui,sans-serif;margin:2em;max-width:1200px;color:#222}}\
         table{{border-collapse:collapse;margin:.5em 0 1.5em}}td,th{{border:1px solid #ccc;padding:.25em .6em;text-align:left}}\
         th{{background:#f3f3f3}}img{{max-width:100%;border:1px solid #ddd;margin:.3em 0}}\
         .warn{{color:#8a4b00}}</style></head><body>"
    );
    let _ = write!(
        h,
        "<h1>hifihead build</h1><p>capture <code>{}</code>, model <code>{}</code></p>",
        num(&report["capture"], 0),
        num(&report["model"]["name"], 0)
    );
    // Pictures.
    let pictures = [
        ("preview.png", "The avatar: front, three-quarter, profile"),
        ("debug/rig_expressions.png", "Expressions: neutral, jawOpen, eyeBlink, mouthSmile, browInnerUp"),
        ("debug/select_sheet.png", "Frame selection"),
        ("debug/view_front.png", "Front view: photo | render over photo | depth residual (±5 mm)"),
        ("debug/view_left.png", "Left view"),
        ("debug/view_right.png", "Right view"),
        ("debug/view_up.png", "Up view"),
        ("debug/texture_unwrap.png", "Delit unwrap"),
        ("debug/texture_confidence.png", "Texture confidence"),
        ("albedo.png", "Albedo map"),
        ("normal.png", "Normal map"),
        ("debug/loss_curves.png", "Loss curves"),
    ];
    for (file, caption) in pictures {
        if dir.join(file).is_file() {
            let _ = write!(h, "<h3>{}</h3><img src=\"{}\" alt=\"{}\">", esc(caption), esc(file), esc(caption));
        }
    }
    // Timings.
    if let Some(t) = report["timings_s"].as_object() {
        h.push_str("<h2>Timings (s)</h2><table><tr>");
        for k in t.keys() {
            let _ = write!(h, "<th>{}</th>", esc(k));
        }
        h.push_str("</tr><tr>");
        for v in t.values() {
            let _ = write!(h, "<td>{}</td>", num(v, 2));
        }
        h.push_str("</tr></table>");
    }
    if let Some(m) = report.get("peak_memory_mib") {
        let _ = write!(h, "<p>Peak memory: {} MiB</p>", num(m, 0));
    }
    // Selected views.
    if let Some(views) = report["selected_frames"].as_array() {
        h.push_str("<h2>Selected views</h2><table><tr><th>group</th><th>frame</th><th>yaw°</th><th>pitch°</th><th>blur</th></tr>");
        for v in views {
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                num(&v["group"], 0),
                num(&v["frame"], 0),
                num(&v["yaw_deg"], 1),
                num(&v["pitch_deg"], 1),
                num(&v["blur"], 1)
            );
        }
        h.push_str("</table>");
    }
    // Optimisation and refinement.
    let o = &report["optimize"];
    let _ = write!(
        h,
        "<h2>Fit</h2><table><tr><th>iterations</th><th>loss initial</th><th>loss final</th><th>depth MAE initial (mm)</th><th>depth MAE final (mm)</th></tr>\
         <tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr></table>",
        num(&o["iterations"], 0),
        num(&o["loss_initial"], 4),
        num(&o["loss_final"], 4),
        num(&o["terms_initial"]["depth_mae_mm"], 2),
        num(&o["terms_final"]["depth_mae_mm"], 2)
    );
    let r = &report["fit"]["refine"];
    if r.is_object() {
        let _ = write!(
            h,
            "<p>Refinement: {} face vertices moved (rms {} mm, max {} mm)</p>",
            num(&r["free_vertices"], 0),
            num(&r["displacement_rms_mm"], 2),
            num(&r["displacement_max_mm"], 2)
        );
    }
    // Rig.
    let rig = &report["rig"];
    if rig.is_object() {
        let _ = write!(
            h,
            "<h2>Rig</h2><table><tr><th>blendshapes</th><th>hair</th><th>seam angle (°)</th><th>face angle (°)</th><th>iris from photo</th><th>time (s)</th></tr>\
             <tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr></table>",
            num(&rig["blendshapes"], 0),
            num(&rig["hair"], 0),
            num(&rig["completion"]["seam"]["seam_dihedral_deg"], 2),
            num(&rig["completion"]["seam"]["face_dihedral_deg"], 2),
            num(&rig["iris_estimated"], 0),
            num(&rig["timings_s"]["total"], 3)
        );
    }
    if let Some(w) = report["warnings"].as_array() {
        if !w.is_empty() {
            h.push_str("<h2>Warnings</h2><ul>");
            for x in w {
                let _ = write!(h, "<li class=\"warn\">{}</li>", esc(x.as_str().unwrap_or(&x.to_string())));
            }
            h.push_str("</ul>");
        }
    }
    h.push_str("<p>All numbers: <a href=\"report.json\">report.json</a>.</p></body></html>\n");
    let path = dir.join("report.html");
    hifihead_core::io::write_atomic(&path, |p| {
        std::fs::write(p, h.as_bytes()).map_err(|e| hifihead_core::CoreError::io(p, e))
    })
    .map_err(PipelineError::write("report"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_page_with_the_numbers_and_the_pictures_that_exist() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("preview.png"), b"png").unwrap();
        let report = serde_json::json!({
            "capture": "cap<1>", "model": {"name": "m"},
            "timings_s": {"load": 0.5, "total": 12.25},
            "selected_frames": [{"group": "front", "frame": 3, "yaw_deg": 1.0, "pitch_deg": 2.0, "blur": 10.0}],
            "optimize": {"iterations": 150, "loss_initial": 2.0, "loss_final": 1.0},
            "warnings": ["a <b> warning"],
            "peak_memory_mib": 812.0,
        });
        write_report_html(dir.path(), &report).unwrap();
        let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
        assert!(html.contains("src=\"preview.png\""));
        assert!(!html.contains("select_sheet.png"), "a missing picture is not linked");
        assert!(html.contains("12.25") && html.contains("front") && html.contains("812"));
        assert!(html.contains("cap&lt;1&gt;") && html.contains("a &lt;b&gt; warning"), "text is escaped");
    }
}
