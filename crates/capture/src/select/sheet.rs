//! The debug contact sheet of a selection (`hifihead select --debug-dir`): the picks
//! enlarged in a top row, then every frame small, in order, with its landmarks (yellow
//! dots; green on the picks), a coloured frame for its screening outcome and a label
//! `FRAME GROUP OUTCOME`; a legend under the title says the colours. Needs the
//! thumbnails of [`super::SelectOptions::thumbnail_width`].

use hifihead_core::Image;

use super::{FrameRecord, FrameStatus, Group, Selection};

/// Colour and short label of an outcome.
pub fn status_style(s: FrameStatus) -> ([u8; 3], &'static str) {
    match s {
        FrameStatus::Selected => ([0, 230, 0], "PICK"),
        FrameStatus::Candidate => ([235, 235, 235], "OK"),
        FrameStatus::Unreadable => ([255, 0, 255], "UNREADABLE"),
        FrameStatus::NoFace => ([25, 25, 25], "NO FACE"),
        FrameStatus::ExtremePose => ([150, 60, 210], "POSE"),
        FrameStatus::EyesClosed => ([40, 90, 255], "EYES"),
        FrameStatus::MouthOpen => ([0, 190, 190], "MOUTH"),
        FrameStatus::BetweenGroups => ([130, 130, 130], "BETWEEN"),
        FrameStatus::FarFromCentre => ([120, 120, 190], "FAR"),
        FrameStatus::Blurred => ([230, 30, 30], "BLUR"),
        FrameStatus::NoDepth => ([160, 100, 40], "NO DEPTH"),
        FrameStatus::NonRigid => ([255, 150, 0], "RIGID"),
        FrameStatus::Skipped => ([70, 70, 70], "SKIP"),
    }
}

/// 5×7 glyphs, one row per byte (bit 4 = leftmost column).
fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_uppercase() {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1E, 0x01, 0x01, 0x0E, 0x01, 0x01, 0x1E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1E],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x0A, 0x04, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        ',' => [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '/' => [0x01, 0x02, 0x02, 0x04, 0x08, 0x08, 0x10],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '=' => [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F],
        _ => [0; 7],
    }
}

/// Draws `text` with its top-left at (x, y), `scale` pixels per font pixel, clipped.
pub fn draw_text(img: &mut Image<u8>, x: usize, y: usize, text: &str, colour: [u8; 3], scale: usize) {
    let s = scale.max(1);
    for (k, ch) in text.chars().enumerate() {
        let g = glyph(ch);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5 {
                if bits & (0x10 >> col) == 0 {
                    continue;
                }
                for dy in 0..s {
                    for dx in 0..s {
                        put(img, x + (k * 6 + col) * s + dx, y + row * s + dy, colour);
                    }
                }
            }
        }
    }
}

fn put(img: &mut Image<u8>, x: usize, y: usize, c: [u8; 3]) {
    if x < img.width() && y < img.height() {
        img.pixel_mut(x, y).copy_from_slice(&c);
    }
}

fn fill(img: &mut Image<u8>, x0: usize, y0: usize, w: usize, h: usize, c: [u8; 3]) {
    for y in y0..y0 + h {
        for x in x0..x0 + w {
            put(img, x, y, c);
        }
    }
}

/// Pastes `thumb` (scaled by `zoom`, nearest) at (x0, y0) with the record's landmarks.
fn paste(img: &mut Image<u8>, x0: usize, y0: usize, thumb: &Image<u8>, scale: f64, zoom: usize, rec: &FrameRecord) {
    let (tw, th) = thumb.dims();
    for y in 0..th * zoom {
        for x in 0..tw * zoom {
            let p = thumb.pixel(x / zoom, y / zoom);
            let c = if p.len() >= 3 { [p[0], p[1], p[2]] } else { [p[0]; 3] };
            put(img, x0 + x, y0 + y, c);
        }
    }
    let dot = if rec.status == FrameStatus::Selected { [0, 255, 0] } else { [255, 225, 0] };
    if let Some(lm) = &rec.landmarks {
        let s = scale * zoom as f64;
        for p in lm {
            let (x, y) = (p[0] * s, p[1] * s);
            if x >= 0.0 && y >= 0.0 && x < (tw * zoom) as f64 && y < (th * zoom) as f64 {
                put(img, x0 + x as usize, y0 + y as usize, dot);
                if zoom > 1 {
                    put(img, x0 + x as usize + 1, y0 + y as usize, dot);
                    put(img, x0 + x as usize, y0 + y as usize + 1, dot);
                }
            }
        }
    }
}

fn group_letter(g: Option<Group>) -> &'static str {
    match g {
        Some(Group::Front) => "F",
        Some(Group::Left) => "L",
        Some(Group::Right) => "R",
        Some(Group::Up) => "U",
        None => "-",
    }
}

/// The sheet (module documentation); `None` without thumbnails.
pub fn contact_sheet(sel: &Selection) -> Option<Image<u8>> {
    let first = sel.frames.iter().find_map(|r| r.thumbnail.as_ref())?;
    let (tw, th) = first.0.dims();
    let n = sel.frames.len();
    let cols = n.clamp(1, 16);
    let rows = n.div_ceil(cols);
    let pad = 6;
    let label_h = 10;
    let cell_w = (tw + 2 * pad).max(16 * 6 + 4);
    let cell_h = th + 2 * pad + label_h;
    let zoom = 2;
    let pick_w = tw * zoom + 2 * pad;
    let pick_h = th * zoom + 2 * pad + 2 * label_h;
    let width = (cols * cell_w).max(4 * pick_w + 8).max(660);
    let title_h = 14 + 5 * 12 + 6;
    let height = title_h + pick_h + 8 + rows * cell_h + 4;
    let mut img = Image::new(width, height, 3, 48u8);
    // Title and legend.
    let picks: Vec<String> = sel.views.iter().map(|v| format!("{} {}", v.group.name(), v.frame)).collect();
    let title =
        format!("SELECT: {} FRAMES, PICKS: {}", n, if picks.is_empty() { "NONE".into() } else { picks.join(", ") });
    draw_text(&mut img, 4, 4, &title, [255, 255, 255], 1);
    let legend = [
        FrameStatus::Selected,
        FrameStatus::Candidate,
        FrameStatus::NoFace,
        FrameStatus::ExtremePose,
        FrameStatus::EyesClosed,
        FrameStatus::MouthOpen,
        FrameStatus::BetweenGroups,
        FrameStatus::FarFromCentre,
        FrameStatus::Blurred,
        FrameStatus::NoDepth,
        FrameStatus::NonRigid,
        FrameStatus::Skipped,
        FrameStatus::Unreadable,
    ];
    for (k, s) in legend.iter().enumerate() {
        let (c, name) = status_style(*s);
        let (x, y) = (4 + (k % 4) * 160, 18 + (k / 4) * 12);
        fill(&mut img, x, y, 10, 8, c);
        draw_text(&mut img, x + 14, y, &format!("{name} ({})", s.name().replace('_', " ")), [230, 230, 230], 1);
    }
    draw_text(&mut img, 4, 18 + 4 * 12, "LABEL: FRAME GROUP(F/L/R/U) OUTCOME. DOTS: LANDMARKS", [200, 200, 200], 1);
    // The picks, enlarged.
    for (k, v) in sel.views.iter().enumerate() {
        let Some(rec) = sel.frames.get(v.frame) else { continue };
        let Some((t, s)) = &rec.thumbnail else { continue };
        let (x0, y0) = (4 + k * (pick_w + 2), title_h);
        fill(&mut img, x0, y0, pick_w, pick_h - 2 * label_h, [0, 230, 0]);
        paste(&mut img, x0 + pad, y0 + pad, t, *s, zoom, rec);
        let l1 = format!("{} FRAME {}", v.group.name(), v.frame);
        let l2 = format!("Y{:+.0} P{:+.0} B{:.2}", v.head_pose.yaw_deg, v.head_pose.pitch_deg, v.blur * 1000.0);
        draw_text(&mut img, x0, y0 + pick_h - 2 * label_h + 1, &l1, [255, 255, 255], 1);
        draw_text(&mut img, x0, y0 + pick_h - label_h + 1, &l2, [255, 255, 255], 1);
    }
    // Every frame.
    let top = title_h + pick_h + 8;
    for (i, rec) in sel.frames.iter().enumerate() {
        let (x0, y0) = ((i % cols) * cell_w, top + (i / cols) * cell_h);
        let (c, name) = status_style(rec.status);
        let border = if rec.status == FrameStatus::Selected { pad } else { 3 };
        fill(&mut img, x0 + pad - border, y0 + pad - border, tw + 2 * border, th + 2 * border, c);
        if let Some((t, s)) = &rec.thumbnail {
            paste(&mut img, x0 + pad, y0 + pad, t, *s, 1, rec);
        }
        let label = format!("{} {} {}", rec.frame, group_letter(rec.group), name);
        draw_text(&mut img, x0 + 2, y0 + th + 2 * pad, &label, [240, 240, 240], 1);
    }
    Some(img)
}
