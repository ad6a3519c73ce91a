//! The error heat-map: the ground-truth mesh seen from the front (orthographic,
//! head frame +Z towards the viewer), face-region triangles coloured by the
//! interpolated per-vertex error (blue 0 mm → green → yellow → red at `max_mm`),
//! the rest grey, all Lambert-shaded by the normal's z. A colour bar (0 → `max_mm`,
//! left to right) runs along the bottom rows.

use hifihead_core::{Image, TriMesh};

/// A "turbo-like" map of t ∈ [0, 1] to linear RGB.
pub fn colour_map(t: f64) -> [f32; 3] {
    let t = t.clamp(0.0, 1.0);
    // Piecewise-linear blue → cyan → green → yellow → red.
    let stops = [[0.05, 0.1, 0.8], [0.0, 0.7, 0.9], [0.1, 0.8, 0.2], [0.95, 0.85, 0.05], [0.85, 0.05, 0.05]];
    let x = t * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let (a, b) = (stops[i], stops[i + 1]);
    [(a[0] + (b[0] - a[0]) * f) as f32, (a[1] + (b[1] - a[1]) * f) as f32, (a[2] + (b[2] - a[2]) * f) as f32]
}

/// Renders the heat-map (`size`² pixels). `errors_mm` is per vertex, NaN outside the face.
pub fn render_heatmap(mesh: &TriMesh, errors_mm: &[f64], max_mm: f64, size: usize) -> Image<f32> {
    let mut img = Image::new(size, size, 3, 1.0f32);
    let mut zbuf = vec![f64::NEG_INFINITY; size * size];
    let face: Vec<usize> =
        (0..mesh.positions.len()).filter(|&i| errors_mm.get(i).is_some_and(|e| e.is_finite())).collect();
    // Frame the face region (or the whole mesh when it is empty).
    let pick: Vec<[f32; 3]> =
        if face.is_empty() { mesh.positions.clone() } else { face.iter().map(|&i| mesh.positions[i]).collect() };
    if pick.is_empty() {
        return img;
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in &pick {
        x0 = x0.min(p[0] as f64);
        x1 = x1.max(p[0] as f64);
        y0 = y0.min(p[1] as f64);
        y1 = y1.max(p[1] as f64);
    }
    let span = (x1 - x0).max(y1 - y0).max(1e-6) * 1.1;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let s = size as f64 / span;
    let to_px = |p: [f32; 3]| -> [f64; 3] {
        [(p[0] as f64 - cx) * s + size as f64 / 2.0, (cy - p[1] as f64) * s + size as f64 / 2.0, p[2] as f64]
    };
    let normals = hifihead_core::mesh::vertex_normals(&mesh.positions, &mesh.triangles);
    let nv = mesh.positions.len();
    for t in &mesh.triangles {
        if t.iter().any(|&i| i as usize >= nv) {
            continue;
        }
        let p = t.map(|i| to_px(mesh.positions[i as usize]));
        let area = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
        if area.abs() < 1e-12 {
            continue;
        }
        let xmin = p.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
        let xmax = (p.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max).ceil() as usize).min(size - 1);
        let ymin = p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
        let ymax = (p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max).ceil() as usize).min(size - 1);
        for y in ymin..=ymax {
            for x in xmin..=xmax {
                let (px, py) = (x as f64, y as f64);
                let w0 = ((p[1][0] - px) * (p[2][1] - py) - (p[2][0] - px) * (p[1][1] - py)) / area;
                let w1 = ((p[2][0] - px) * (p[0][1] - py) - (p[0][0] - px) * (p[2][1] - py)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * p[0][2] + w1 * p[1][2] + w2 * p[2][2];
                let k = y * size + x;
                if z <= zbuf[k] {
                    continue;
                }
                zbuf[k] = z;
                let w = [w0, w1, w2];
                let nz: f64 = (0..3).map(|j| w[j] * normals[t[j] as usize][2] as f64).sum();
                let shade = (0.35 + 0.65 * nz.clamp(0.0, 1.0)) as f32;
                let e: Vec<f64> = t.iter().map(|&i| errors_mm.get(i as usize).copied().unwrap_or(f64::NAN)).collect();
                let c = if e.iter().all(|v| v.is_finite()) {
                    colour_map((w0 * e[0] + w1 * e[1] + w2 * e[2]) / max_mm.max(1e-9))
                } else {
                    [0.6, 0.6, 0.6]
                };
                for ch in 0..3 {
                    img.set(x, y, ch, c[ch] * shade);
                }
            }
        }
    }
    // Colour bar.
    let bar = (size / 40).max(4);
    for y in size - bar..size {
        for x in 0..size {
            let c = colour_map(x as f64 / (size - 1).max(1) as f64);
            for ch in 0..3 {
                img.set(x, y, ch, c[ch]);
            }
        }
    }
    img
}
