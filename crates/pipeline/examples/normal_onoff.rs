//! An avatar's preview with its normal map on and off, to look at (issue 11: "a
//! preview with the normal map on and off"): `cargo run --release -p hifihead-pipeline
//! --example normal_onoff -- OUT_DIR PICTURE.png` reads `OUT_DIR/avatar.glb` (a
//! `hifihead build` output) and writes one sheet: the top row with the normal map, the
//! bottom row without, at yaw 0°, 30° and 60°; and `PICTURE_closeup.png`, the middle of
//! the 30° view doubled, with and without.
#![allow(clippy::unwrap_used)]

use hifihead_pipeline::avatar::preview_sheet;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(dir), Some(out)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: normal_onoff OUT_DIR PICTURE.png");
        std::process::exit(2);
    };
    let scene = hifihead_export::glb::read_glb(std::path::Path::new(dir).join("avatar.glb")).unwrap();
    let head = &scene.nodes[..1];
    let with = preview_sheet(head, &[0.0, 30.0, 60.0], 512).unwrap();
    let mut flat = head.to_vec();
    for n in &mut flat {
        n.material.normal_texture = None;
    }
    let without = preview_sheet(&flat, &[0.0, 30.0, 60.0], 512).unwrap();
    // Close-ups: the middle third of the 30° view, doubled.
    let crop = |img: &hifihead_core::Image<f32>| {
        let (w, h) = img.dims();
        let (x0, y0, s) = (w / 3 + w / 9, h / 3, w / 9);
        let mut c = hifihead_core::Image::new(2 * s, 2 * s, 3, 0.0f32);
        for y in 0..2 * s {
            for x in 0..2 * s {
                for k in 0..3 {
                    c.set(x, y, k, img.get(x0 + x / 2, y0 + y / 2, k));
                }
            }
        }
        c
    };
    let sheet = hifihead_render::preview::contact_sheet(&[with.clone(), without.clone()], 1, [0.1, 0.1, 0.1]);
    hifihead_core::io::write_srgb(out, &sheet).unwrap();
    let close = hifihead_render::preview::contact_sheet(&[crop(&with), crop(&without)], 2, [0.1, 0.1, 0.1]);
    let close_path = format!("{}_closeup.png", out.trim_end_matches(".png"));
    hifihead_core::io::write_srgb(&close_path, &close).unwrap();
    println!("wrote {out} and {close_path}");
}
