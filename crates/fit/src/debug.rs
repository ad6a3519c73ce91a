//! Pictures of the fit for people: per view the render over the photo with both sets
//! of landmarks, the depth residual as a heat-map, and the loss curves.

use hifihead_core::{Image, Pose};
use hifihead_morph::MorphableModel;
use hifihead_render::{render, Albedo, RenderOptions, Scene, View, NO_TRIANGLE};

use crate::optimize::{to_sh, LossRecord};
use crate::views::FitView;
use crate::Result;

fn srgb8(v: f32) -> u8 {
    hifihead_core::colour::srgb8_from_linear(v)
}

fn dot(img: &mut Image<u8>, x: f64, y: f64, colour: [u8; 3], r: i64) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (cx, cy) = (x.round() as i64, y.round() as i64);
    for dy in -r..=r {
        for dx in -r..=r {
            let (px, py) = (cx + dx, cy + dy);
            if px >= 0 && py >= 0 && px < w && py < h && dx * dx + dy * dy <= r * r {
                for c in 0..3 {
                    img.set(px as usize, py as usize, c, colour[c]);
                }
            }
        }
    }
}

/// Three panels side by side: the photo crop, the render blended over it (model
/// landmarks red, detected green), and the depth residual (rendered − observed)
/// from blue (−5 mm, model in front) through white to red (+5 mm, model behind);
/// grey where only one side has depth.
pub fn view_panel(
    model: &MorphableModel,
    vertices: &[[f32; 3]],
    albedo: &[[f32; 3]],
    view: &FitView,
    pose: &Pose,
    sh: &[f64],
) -> Result<Image<u8>> {
    let scene = Scene { positions: vertices, triangles: &model.topology.triangles, albedo: Albedo::PerVertex(albedo) };
    let v = View { camera: view.camera, camera_from_head: *pose, sh: to_sh(sh) };
    let f = render(&scene, &v, &RenderOptions::default())?;
    let s = view.camera.width;
    let mut out = Image::new(3 * s, s, 3, 0u8);
    for y in 0..s {
        for x in 0..s {
            let covered = f.triangle.get(x, y, 0) != NO_TRIANGLE;
            for c in 0..3 {
                let photo = srgb8(view.colour.get(x, y, c));
                out.set(x, y, c, photo);
                let over = if covered {
                    ((photo as f32 * 0.35) + srgb8(f.rgb.get(x, y, c)) as f32 * 0.65) as u8
                } else {
                    photo
                };
                out.set(s + x, y, c, over);
            }
            let zo = view.depth.get(x, y, 0);
            let zm = f.depth.get(x, y, 0);
            let px = match (zo.is_finite() && zo > 0.0, zm.is_finite()) {
                (true, true) => {
                    let d = ((zm - zo) * 1e3 / 5.0).clamp(-1.0, 1.0);
                    if d >= 0.0 {
                        [255, (255.0 * (1.0 - d)) as u8, (255.0 * (1.0 - d)) as u8]
                    } else {
                        [(255.0 * (1.0 + d)) as u8, (255.0 * (1.0 + d)) as u8, 255]
                    }
                }
                (true, false) | (false, true) => [96, 96, 96],
                _ => [0, 0, 0],
            };
            for c in 0..3 {
                out.set(2 * s + x, y, c, px[c]);
            }
        }
    }
    for p in &view.landmarks_2d {
        dot(&mut out, s as f64 + p[0], p[1], [40, 220, 60], 1);
    }
    for p in model.landmarks_3d(vertices, Some(pose)) {
        let q = pose.transform_point([p[0] as f64, p[1] as f64, p[2] as f64]);
        if let Some(uv) = view.camera.project(q) {
            dot(&mut out, s as f64 + uv[0], uv[1], [230, 40, 40], 1);
        }
    }
    Ok(out)
}

/// The loss curves, each term scaled to its own maximum (total black, rgb red,
/// depth blue, identity purple, landmarks green, prior grey), on a white 600×300 plot.
pub fn loss_plot(curve: &[LossRecord]) -> Image<u8> {
    let (w, h) = (600usize, 300usize);
    let mut img = Image::new(w, h, 3, 255u8);
    if curve.len() < 2 {
        return img;
    }
    let series: [(fn(&LossRecord) -> f64, [u8; 3]); 6] = [
        (|r| r.total, [0, 0, 0]),
        (|r| r.rgb, [220, 30, 30]),
        (|r| r.dep, [30, 60, 220]),
        (|r| r.id, [150, 40, 180]),
        (|r| r.lan, [30, 160, 60]),
        (|r| r.reg, [130, 130, 130]),
    ];
    for (get, colour) in series {
        let max = curve.iter().map(get).fold(0.0f64, f64::max);
        if max <= 0.0 || !max.is_finite() {
            continue;
        }
        for (i, r) in curve.iter().enumerate() {
            let x = 10.0 + (w - 20) as f64 * i as f64 / (curve.len() - 1) as f64;
            let y = 10.0 + (h - 20) as f64 * (1.0 - get(r) / max);
            dot(&mut img, x, y, colour, 1);
        }
    }
    img
}
