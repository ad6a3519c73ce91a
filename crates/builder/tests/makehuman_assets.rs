//! Tests on the real anny assets (skipped when they are not installed).
#![allow(clippy::unwrap_used)]

use hifihead_builder::makehuman::*;

fn anny() -> Option<AnnyPaths> {
    if let Ok(p) = std::env::var("HIFIHEAD_ANNY_DATA") {
        return Some(AnnyPaths::new(p));
    }
    match hifihead_assets::anny_data_or_skip() {
        Some(p) => Some(AnnyPaths::new(p)),
        None => {
            eprintln!("SKIP: anny assets not installed (run `hifihead setup`)");
            None
        }
    }
}

#[test]
fn head_extraction_counts() {
    let Some(a) = anny() else { return };
    let base = read_base_obj(&a.base_obj()).unwrap();
    assert_eq!(base.positions.len(), 19158);
    let (mirror, side) = read_mirror(&a.mirror(), base.positions.len()).unwrap();
    // The `l` side is the subject's left = +X (DESIGN §3).
    let l: Vec<usize> = (0..side.len()).filter(|&i| side[i] == b'l').collect();
    let mean_x: f64 = l.iter().map(|&i| base.positions[i][0]).sum::<f64>() / l.len() as f64;
    assert!(mean_x > 0.0, "l side at x = {mean_x}");
    let labels = read_label_map(&a.label_map(), &a.label_yaml()).unwrap();
    let head = extract_head(&base, &labels, &mirror, &side, 0.0).unwrap();
    let mut counts = std::collections::BTreeMap::new();
    for l in &head.quad_label {
        *counts.entry(l.clone()).or_insert(0) += 1;
    }
    eprintln!("band 0: {} verts, {} quads, {counts:?}", head.vertices.len(), head.quads.len());
    assert_eq!(counts["head"], 3194);
    assert_eq!(counts["mouth_cavity"], 398);
    assert_eq!(counts["eye_cavity.L"], 293);
    // Mirror-closed: every head vertex's mirror is a head vertex.
    assert_eq!(head.mirror.len(), head.vertices.len());
    let pos = head.gather(&base.positions);
    let miny = pos.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    let maxy = pos.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
    eprintln!("y range {miny}..{maxy}");
    let uvb = head
        .quad_uvs
        .iter()
        .flatten()
        .map(|&t| base.uvs[t as usize])
        .fold([1.0f64, 1.0, 0.0, 0.0], |b, u| [b[0].min(u[0]), b[1].min(u[1]), b[2].max(u[0]), b[3].max(u[1])]);
    eprintln!("uv bbox {uvb:?}");
    for band in [0.3, 0.6, 1.0] {
        let h = extract_head(&base, &labels, &mirror, &side, band).unwrap();
        let pos = h.gather(&base.positions);
        let miny = pos.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
        let uvb = h
            .quad_uvs
            .iter()
            .flatten()
            .map(|&t| base.uvs[t as usize])
            .fold([1.0f64, 1.0, 0.0, 0.0], |b, u| [b[0].min(u[0]), b[1].min(u[1]), b[2].max(u[0]), b[3].max(u[1])]);
        eprintln!("band {band}: {} verts {} quads miny {miny} uv {uvb:?}", h.vertices.len(), h.quads.len());
    }
    for g in ["helper-l-eye", "helper-r-eye", "helper-hair", "helper-upper-teeth"] {
        eprintln!("{g}: {}", base.group_vertices(g).len());
    }
}
