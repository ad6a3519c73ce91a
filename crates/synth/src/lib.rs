//! hifihead-synth: synthetic RGB-D selfie captures with ground truth (DESIGN §8).
//!
//! [`synthesize`] renders a [`Subject`] (a new identity of the default model's source
//! generator, a random identity of a morphable model, or any mesh — see
//! [`subject`]; what it looks like beyond the head mesh: [`look`]) along a head-turn
//! trajectory and writes a canonical capture folder with its ground truth `gt/` (both
//! written through `hifihead-capture`: [`hifihead_capture::gt`]).
//!
//! The generator does not share the fitter's image model (issue 15, "no inverse
//! crime"): colour is physically based (GGX, shadows, occlusion), the albedo is never
//! drawn from the model's albedo basis, and the subject has eyes, teeth, hair, a neck
//! and clothes that the model does not describe.
//!
//! ## What a frame goes through
//! 1. **Pose** ([`trajectory`]): front → left (+40° yaw, nose to the subject's left)
//!    → right (−40°) → front → up (+25° pitch) → front, smoothstep between keyframes,
//!    plus slow sinusoidal jitter (yaw ±1.5°, pitch ±1°, roll ±3°) and a face
//!    distance breathing around a per-capture 0.40–0.50 m (always within 0.35–0.6 m).
//! 2. **Expression**: 3–5 blinks (`eyeBlinkLeft/Right`, 3 frames each) and 2
//!    mouth openings (`jawOpen` ≤ 0.6, ~8 frames; the lower teeth and the tongue follow)
//!    when the subject has those ARKit blendshapes; otherwise skipped and said in
//!    `gt/subject.json`.
//! 3. **Render** (`hifihead_render::preview`, 2×2 supersampled): the head (albedo
//!    texture or per-vertex colour, roughness map, F0 0.028, ambient occlusion), its
//!    parts (eyes, corneas blended, teeth, tongue, alpha-tested hair), the shoulders
//!    (a clothed ellipsoid that does not turn with the head) joined to the head by a
//!    neck tube, and a textured wall at 1.5–2.2 m; an SH environment (ambient with a
//!    brighter sky and a weak fill) and a key light from above-front with soft shadows
//!    (strength set by `--lighting K`: 0 flat, 1 moderate, 2 strong, ≥ 3 harsh side
//!    light), warm/cool tint, ±3 % flicker.
//! 4. **Colour** ([`sensor`]): auto-exposure (half on the subject, half on the frame),
//!    white balance (per capture gains N(1, 0.06) on R and B, slowly drifting),
//!    directional motion blur on ~4 % of frames (6–12 px, flagged), vignetting, a soft
//!    highlight shoulder, sensor noise (read σ 0.01 + shot √(0.002·v), linear), 8-bit
//!    sRGB, JPEG quality 85–92.
//! 5. **Depth** ([`sensor`]): rendered at the sensor's own resolution
//!    ([`SynthOptions::depth_size`], default half the colour's; the capture reader
//!    registers it to colour), then axial noise σ_z(z, θ) = 0.0012 + 0.0019·(z − 0.4)² +
//!    0.0001/√z · θ²/(π/2 − θ)² metres (Nguyen, Izadi & Lovell, "Modeling Kinect Sensor
//!    Noise for Improved 3D Reconstruction and Tracking", 3DIMPVT 2012, eq. 5–6; θ the
//!    angle between the surface normal and the viewing ray), mostly spatially
//!    correlated; lateral edge jitter and flying pixels at depth edges, projector
//!    shadow, holes at grazing angles, a noisy holey surface on hair, speckle
//!    dropouts, 0.1 mm quantisation ([`DEPTH_UNIT_M`]).
//!
//! Every random draw comes from a `ChaCha8Rng` seeded by (seed, frame): frames are
//! rendered in parallel and the files are byte-identical for the same seed.

pub mod look;
/// Units and orientation of external meshes (moved to `hifihead-geometry`, shared with registration).
pub use hifihead_geometry::orient;
pub mod preview;
pub mod sensor;
pub mod subject;
pub mod trajectory;

use std::path::{Path, PathBuf};
use std::time::Instant;

use hifihead_capture::gt::{FrameTruth, GroundTruthWriter};
use hifihead_capture::CaptureWriter;
use hifihead_core::{Camera, DepthMap, Image, Pose};
use hifihead_render::preview::{
    preview_buffers, render_preview, DirectionalLight, PreviewLight, PreviewMaterial, PreviewMesh, PreviewOptions,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

pub use look::{LookOptions, Part};
pub use orient::{Axis, MeshFrameOptions, Unit};

impl From<orient::OrientError> for SynthError {
    fn from(e: orient::OrientError) -> Self {
        SynthError::Orientation(e.0)
    }
}
pub use subject::{read_subject, Subject, SubjectAlbedo};

/// Errors of the generator, split by cause; lower-crate errors are kept as the source.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// [`SynthOptions`] out of range (frames, resolution).
    #[error("synth: invalid options: {0}")]
    InvalidOptions(String),
    /// A subject that cannot be rendered (no vertices, no nose tip, a model that does
    /// not match its source generator).
    #[error("synth: invalid subject: {0}")]
    InvalidSubject(String),
    /// An external mesh whose up and forward axes cannot be told (a sphere, a
    /// disc, no nose …); the message says how to pass `--up`/`--forward`.
    #[error("synth: cannot orient the subject mesh: {0}")]
    Orientation(String),
    /// The subject mesh file could not be read (the export error names the file).
    #[error("synth: reading the subject mesh: {0}")]
    ReadMesh(#[from] hifihead_export::ExportError),
    /// The subject mesh is not a valid mesh (indices, values); `path` is its file
    /// when it came from one.
    #[error("synth: {}invalid subject mesh: {source}", path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    InvalidMesh {
        path: Option<PathBuf>,
        #[source]
        source: hifihead_core::CoreError,
    },
    /// The renderer refused the scene.
    #[error("synth: {0}")]
    Render(#[from] hifihead_render::RenderError),
    /// Writing the capture or its ground truth failed (the error names the file).
    #[error("synth: writing the capture: {0}")]
    Capture(#[from] hifihead_capture::CaptureError),
    /// Writing another output file (the contact sheet) failed.
    #[error("synth: writing {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: hifihead_core::CoreError,
    },
}

impl SynthError {
    /// Whether the caller's input is at fault (bad options or an unreadable or
    /// unusable subject: exit code 2 in the CLI) rather than the processing (exit 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            SynthError::InvalidOptions(_)
                | SynthError::InvalidSubject(_)
                | SynthError::Orientation(_)
                | SynthError::ReadMesh(_)
                | SynthError::InvalidMesh { .. }
        )
    }
}

pub type Result<T, E = SynthError> = std::result::Result<T, E>;

/// Options of [`synthesize`].
#[derive(Clone, Debug)]
pub struct SynthOptions {
    pub seed: u64,
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    /// Lighting variation level (0 flat … 3 harsh).
    pub lighting: u32,
    /// Also write `preview.png` (contact sheet).
    pub preview: bool,
    /// Depth resolution (the sensor's own, same field of view as colour; registered
    /// to colour by the capture reader). `None`: half the colour resolution.
    pub depth_size: Option<(usize, usize)>,
    /// Samples per pixel side of the colour render (anti-aliasing).
    pub supersample: usize,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            seed: 0,
            frames: 250,
            width: 640,
            height: 480,
            lighting: 1,
            preview: false,
            depth_size: None,
            supersample: 2,
        }
    }
}

impl SynthOptions {
    /// The depth resolution: [`SynthOptions::depth_size`] or half the colour's.
    pub fn depth_dims(&self) -> (usize, usize) {
        self.depth_size.unwrap_or(((self.width / 2).max(8), (self.height / 2).max(8)))
    }
}

/// What [`synthesize`] did.
#[derive(Clone, Debug, Serialize)]
pub struct SynthReport {
    pub dir: PathBuf,
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    pub subject: String,
    pub blink_frames: usize,
    pub mouth_open_frames: usize,
    pub blur_frames: usize,
    pub preview: Option<PathBuf>,
    pub seconds: f64,
    pub notes: Vec<String>,
}

/// Per-capture random settings (drawn once from the seed).
#[derive(Clone, Debug)]
pub(crate) struct CaptureLook {
    /// The light: an SH environment (ambient with a brighter sky and a weak fill)
    /// plus a key directional light with soft shadows (camera frame).
    pub light: PreviewLight,
    pub wb: [f32; 3],
    pub wall_rgb: [f32; 3],
    pub wall_z: f64,
    pub wall_tilt: [f64; 2],
    pub jpeg_quality: u8,
    pub exposure_target: f32,
    pub cloth: [f32; 3],
}

fn capture_look(seed: u64, lighting: u32) -> CaptureLook {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x11);
    let (ambient, key) = match lighting {
        0 => (0.9, 0.4),
        1 => (0.55, 1.6),
        2 => (0.35, 2.6),
        _ => (0.15, 3.6),
    };
    // Key light direction (towards the light, camera frame: −y up, −z towards the face's front).
    let side: f64 = if lighting >= 3 { rng.gen_range(0.8..1.4) } else { rng.gen_range(-0.6..0.6) };
    let dir = [side * if rng.gen::<bool>() { 1.0 } else { -1.0 }, -rng.gen_range(0.3..0.9), -1.0];
    let warm: f64 = rng.gen_range(-0.08..0.08);
    let tint = [1.0 + warm, 1.0, 1.0 - warm];
    // Environment: 70 % uniform, 30 % from the sky (camera −y), cool-tinted.
    let sky = hifihead_core::sh::directional([0.0, -1.0, -0.2], 0.3 * ambient * std::f64::consts::PI * 2.0);
    let mut sh = [0f64; 27];
    for c in 0..3 {
        let cool = [0.97, 1.0, 1.04][c];
        sh[c * 9] = hifihead_core::sh::AMBIENT_L00 * 0.7 * ambient * cool;
        for k in 0..9 {
            sh[c * 9 + k] += sky[k] * cool;
        }
    }
    // A weak fill from the other side, diffuse only (in the environment).
    let fill = hifihead_core::sh::directional([-dir[0] * 1.5, -0.2, -1.0], 0.12 * key);
    for c in 0..3 {
        for k in 0..9 {
            sh[c * 9 + k] += fill[k] * tint[c];
        }
    }
    let key_light = DirectionalLight { direction: dir, irradiance: tint.map(|t| t * key) };
    let light = PreviewLight { sh, lights: vec![key_light] };
    let n = |rng: &mut ChaCha8Rng| -> f64 {
        let u1: f64 = rng.gen_range(1e-12..1.0);
        let u2: f64 = rng.gen();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    };
    let wb = [(1.0 + 0.06 * n(&mut rng)) as f32, 1.0, (1.0 + 0.06 * n(&mut rng)) as f32];
    let g: f32 = rng.gen_range(0.25..0.6);
    let wall_rgb = [g * rng.gen_range(0.85..1.1), g * rng.gen_range(0.85..1.05), g * rng.gen_range(0.8..1.1)];
    CaptureLook {
        light,
        wb,
        wall_rgb,
        wall_z: rng.gen_range(1.5..2.2),
        wall_tilt: [rng.gen_range(-0.3..0.3), rng.gen_range(-0.2..0.2)],
        jpeg_quality: rng.gen_range(85..=92),
        exposure_target: rng.gen_range(0.30..0.42),
        cloth: [rng.gen_range(0.03..0.5), rng.gen_range(0.03..0.4), rng.gen_range(0.03..0.5)],
    }
}

/// Frame-level events: blink and mouth weights, blur length and direction.
#[derive(Clone, Debug, Default)]
pub(crate) struct Events {
    pub blink: Vec<f64>,
    pub mouth: Vec<f64>,
    pub blur: Vec<(f64, f64)>,
}

fn plan_events(seed: u64, n: usize, can_blink: bool, can_open: bool) -> Events {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xE7E7_0001);
    let mut ev = Events { blink: vec![0.0; n], mouth: vec![0.0; n], blur: vec![(0.0, 0.0); n] };
    if n >= 10 && can_blink {
        for _ in 0..rng.gen_range(3..=5usize).min((n / 50).max(1)) {
            let c = rng.gen_range(1..n - 1);
            for (d, w) in [(-1i64, 0.5), (0, 1.0), (1, 0.5)] {
                let i = (c as i64 + d) as usize;
                ev.blink[i] = ev.blink[i].max(w);
            }
        }
    }
    if n >= 20 && can_open {
        for _ in 0..if n >= 100 { 2 } else { 1 } {
            let c = rng.gen_range(4..n - 4);
            let peak = rng.gen_range(0.35..0.6);
            for d in -4i64..=4 {
                let i = (c as i64 + d) as usize;
                let w = peak * (0.5 + 0.5 * (std::f64::consts::PI * d as f64 / 5.0).cos());
                ev.mouth[i] = ev.mouth[i].max(w);
            }
        }
    }
    let k = ((n as f64 * 0.04).round() as usize).max(usize::from(n >= 5));
    for _ in 0..k {
        let i = rng.gen_range(0..n);
        ev.blur[i] = (rng.gen_range(6.0..12.0), rng.gen_range(0.0..std::f64::consts::PI));
    }
    ev
}

/// Renders the capture into `dir` (created; must not hold a capture unless the
/// caller removed it).
pub fn synthesize(subject: &Subject, opts: &SynthOptions, dir: &Path) -> Result<SynthReport> {
    let t0 = Instant::now();
    if opts.frames == 0 || opts.frames > hifihead_capture::MAX_FRAMES {
        return Err(SynthError::InvalidOptions(format!(
            "frames must be 1..={}, got {}",
            hifihead_capture::MAX_FRAMES,
            opts.frames
        )));
    }
    if opts.width < 16 || opts.height < 16 || opts.width > 8192 || opts.height > 8192 {
        return Err(SynthError::InvalidOptions(format!(
            "resolution {}×{} out of range (16..=8192 per side)",
            opts.width, opts.height
        )));
    }
    let (dw, dh) = opts.depth_dims();
    if dw < 8
        || dh < 8
        || dw > 8192
        || dh > 8192
        || ((dw * opts.height) as f64 / (dh * opts.width) as f64 - 1.0).abs() > 0.01
    {
        return Err(SynthError::InvalidOptions(format!(
            "depth resolution {dw}×{dh} must be 8..=8192 per side with the colour's aspect ratio ({}×{})",
            opts.width, opts.height
        )));
    }
    let cam = Camera::default_for_size(opts.width, opts.height);
    let look = capture_look(opts.seed, opts.lighting);
    let writer = CaptureWriter::create(dir, cam, DEPTH_UNIT_M, Some(look.jpeg_quality))?;
    let gt = GroundTruthWriter::create(dir)?;
    let model = subject.model.as_deref();
    let ex = |name: &str| model.and_then(|m| m.expression_index(name));
    let (blink_l, blink_r, jaw) = (ex("eyeBlinkLeft"), ex("eyeBlinkRight"), ex("jawOpen"));
    let events = plan_events(opts.seed, opts.frames, blink_l.is_some() && blink_r.is_some(), jaw.is_some());
    let traj = trajectory::Trajectory::new(opts.seed, opts.frames);
    let pivot = subject.pivot;
    let n = opts.frames;
    let sheet = preview::sheet_frames(n);
    let torso = torso_mesh();
    let dcam = cam.resized(dw, dh);
    let wall = wall_mesh(&cam, &look);
    let wall_tex = wall_texture(&look);
    let neck_ring = neck_ring(&subject.mesh);
    let skin_mean = mean_albedo(subject);
    let sensor_model = sensor::DepthSensor::default();
    let ss = opts.supersample.clamp(1, 4);

    let results: Vec<Result<(hifihead_capture::folder::FrameEntry, FrameTruth, Option<(Image<u8>, DepthMap)>)>> = (0
        ..n)
        .into_par_iter()
        .map(|i| {
            let mut rng = ChaCha8Rng::seed_from_u64(opts.seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ (i as u64 + 1));
            let st = traj.state(i);
            let pose = trajectory::camera_from_head(&st, pivot);
            // Expression.
            let mut positions = subject.mesh.positions.clone();
            if let Some(m) = model {
                if events.blink[i] > 0.0 {
                    if let (Some(l), Some(r)) = (blink_l, blink_r) {
                        m.add_expression(&mut positions, l, events.blink[i] as f32);
                        m.add_expression(&mut positions, r, events.blink[i] as f32);
                    }
                }
                if events.mouth[i] > 0.0 {
                    if let Some(j) = jaw {
                        m.add_expression(&mut positions, j, events.mouth[i] as f32);
                    }
                }
            }
            let mut head = subject.mesh.clone();
            head.positions.clone_from(&positions);
            head.compute_normals();
            // Parts that follow the jaw.
            let moved: Vec<Option<hifihead_core::TriMesh>> = subject
                .parts
                .iter()
                .map(|p| {
                    let d = p.jaw_open.as_ref().filter(|_| events.mouth[i] > 0.0)?;
                    let mut m = p.mesh.clone();
                    let w = events.mouth[i] as f32;
                    for (q, o) in m.positions.iter_mut().zip(d) {
                        for a in 0..3 {
                            q[a] += w * o[a];
                        }
                    }
                    m.compute_normals();
                    Some(m)
                })
                .collect();
            // Body (torso + neck) and the wall live in the camera frame: bring them
            // into the head frame.
            let head_from_camera = pose.inverse();
            let to_head = |m: &hifihead_core::TriMesh| {
                let mut t = m.clone();
                for p in &mut t.positions {
                    let q = head_from_camera.transform_point([p[0] as f64, p[1] as f64, p[2] as f64]);
                    *p = [q[0] as f32, q[1] as f32, q[2] as f32];
                }
                t.normals.clear();
                t.compute_normals();
                t
            };
            let neck = pose.transform_point(pivot);
            let body_pose = Pose::from_translation([neck[0], neck[1] + 0.25, neck[2] + 0.08]);
            let body = (!subject.has_body).then(|| {
                let mut t = torso.clone();
                for p in &mut t.positions {
                    let q = body_pose.transform_point([p[0] as f64, p[1] as f64, p[2] as f64]);
                    *p = [q[0] as f32, q[1] as f32, q[2] as f32];
                }
                let top = body_pose.transform_point([0.0, -0.10, 0.0]);
                (to_head(&t), neck_ring.as_ref().map(|r| neck_mesh(r, &head_from_camera, top)))
            });
            let wall_h = to_head(&wall);
            let flicker = 1.0 + 0.03 * (i as f64 * 0.37).sin();
            let mut light = look.light.clone();
            light.sh = light.sh.map(|v| v * flicker);
            for l in &mut light.lights {
                l.irradiance = l.irradiance.map(|v| v * flicker);
            }
            let (albedo_tex, vcol) = match &subject.albedo {
                SubjectAlbedo::Texture(t) => (Some(t), None),
                SubjectAlbedo::PerVertex(c) => (None, Some(c.as_slice())),
            };
            let skin = PreviewMaterial {
                base_colour: [1.0; 3],
                base_colour_texture: albedo_tex.filter(|_| head.has_uvs()),
                vertex_colours: vcol,
                vertex_occlusion: (subject.occlusion.len() == head.positions.len()).then_some(&subject.occlusion[..]),
                roughness: if subject.roughness.is_some() { 1.0 } else { 0.5 },
                roughness_texture: subject.roughness.as_ref(),
                f0: 0.028,
                ..Default::default()
            };
            let mut meshes = vec![PreviewMesh { mesh: &head, material: skin }];
            for (p, m) in subject.parts.iter().zip(&moved) {
                meshes.push(PreviewMesh {
                    mesh: m.as_ref().unwrap_or(&p.mesh),
                    material: PreviewMaterial {
                        base_colour: p.colour,
                        base_colour_texture: p.texture.as_ref(),
                        vertex_occlusion: (p.occlusion.len() == p.mesh.positions.len()).then_some(&p.occlusion[..]),
                        roughness: p.roughness,
                        f0: p.f0,
                        alpha: p.alpha,
                        ..Default::default()
                    },
                });
            }
            let hair_index = subject.parts.iter().position(|p| p.name == "hair").map(|k| k as u32 + 1);
            if let Some((torso_h, neck_h)) = &body {
                meshes.push(PreviewMesh {
                    mesh: torso_h,
                    material: PreviewMaterial {
                        base_colour: look.cloth,
                        roughness: 0.85,
                        f0: 0.03,
                        ..Default::default()
                    },
                });
                if let Some(nk) = neck_h {
                    meshes.push(PreviewMesh {
                        mesh: nk,
                        material: PreviewMaterial {
                            base_colour: skin_mean,
                            roughness: 0.55,
                            f0: 0.028,
                            ..Default::default()
                        },
                    });
                }
            }
            let wall_index = meshes.len() as u32;
            meshes.push(PreviewMesh {
                mesh: &wall_h,
                material: PreviewMaterial {
                    base_colour: [1.0; 3],
                    base_colour_texture: Some(&wall_tex),
                    roughness: 0.9,
                    f0: 0.02,
                    casts_shadow: false,
                    ..Default::default()
                },
            });
            let popts = PreviewOptions {
                supersample: ss,
                background: [0.0; 3],
                light,
                exposure: 1.0,
                shadows: true,
                tone_map: false,
            };
            let linear = render_preview(&meshes, &cam, &pose, &popts)?;
            let buf = preview_buffers(&meshes, &dcam, &pose)?;
            // The subject's pixels (for auto-exposure), through the depth camera.
            let fg: Vec<bool> = (0..opts.width * opts.height)
                .map(|k| {
                    let (x, y) = (k % opts.width, k / opts.width);
                    let dx = (((x as f64 + 0.5) * dw as f64 / opts.width as f64) as usize).min(dw - 1);
                    let dy = (((y as f64 + 0.5) * dh as f64 / opts.height as f64) as usize).min(dh - 1);
                    let m = buf.mesh.get(dx, dy, 0);
                    m != hifihead_render::NO_TRIANGLE && m != wall_index
                })
                .collect();
            let hair: Vec<bool> = buf.mesh.data().iter().map(|&m| Some(m) == hair_index).collect();
            let rgb = sensor::colour_frame(&linear, &fg, &look, &events, i, &mut rng);
            let depth = sensor::depth_frame(&dcam, &buf.depth, &buf.normal, &hair, &sensor_model, &mut rng);
            let entry = writer.write_frame(i, &rgb, &depth, i as f64 / 30.0)?;
            // Landmarks projected from the model's embedding.
            let landmarks = model.filter(|m| m.landmarks.points.len() >= 68).map(|m| {
                m.landmark_points(&positions, Some(&pose))
                    .iter()
                    .map(|sp| {
                        let p = sp.eval(&positions);
                        let q = pose.transform_point([p[0] as f64, p[1] as f64, p[2] as f64]);
                        cam.project(q).unwrap_or([f64::NAN, f64::NAN])
                    })
                    .collect::<Vec<[f64; 2]>>()
            });
            let [yaw, pitch, roll] = pose.head_yaw_pitch_roll_deg();
            let truth = FrameTruth {
                frame: i,
                camera_from_head: pose,
                matrix: pose.to_matrix4(),
                yaw_deg: yaw,
                pitch_deg: pitch,
                roll_deg: roll,
                distance_m: st.distance_m,
                landmarks,
                blink: events.blink[i],
                mouth_open: events.mouth[i],
                blur: events.blur[i].0,
            };
            let keep = (opts.preview && sheet.contains(&i)).then_some((rgb, depth));
            Ok((entry, truth, keep))
        })
        .collect();
    let mut entries = Vec::with_capacity(n);
    let mut truths = Vec::with_capacity(n);
    let mut thumbs = Vec::new();
    for r in results {
        let (e, t, k) = r?;
        entries.push(e);
        if let Some(k) = k {
            thumbs.push((t.frame, k));
        }
        truths.push(t);
    }
    // Ground truth.
    gt.write_mesh(&subject.mesh)?;
    if let SubjectAlbedo::Texture(t) = &subject.albedo {
        gt.write_albedo(t)?;
    }
    if let Some(face) = &subject.face {
        gt.write_face_mask(face)?;
    }
    let lm3d: Option<Vec<[f64; 3]>> = model.filter(|m| m.landmarks.points.len() >= 68).map(|m| {
        m.landmark_points(&subject.mesh.positions, None)
            .iter()
            .map(|sp| {
                let p = sp.eval(&subject.mesh.positions);
                [p[0] as f64, p[1] as f64, p[2] as f64]
            })
            .collect()
    });
    gt.write_landmarks3d(lm3d.as_deref())?;
    gt.write_frames(&truths)?;
    let mut notes = subject.notes.clone();
    notes.push(format!(
        "depth at {dw}x{dh} (colour {}x{}): noise sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 + 0.0001/sqrt(z) theta^2/(pi/2 - theta)^2 m (Nguyen et al. 2012), spatially correlated; lateral edge jitter, flying pixels, projector shadow, grazing-angle and hair holes; 0.1 mm quantisation",
        opts.width, opts.height
    ));
    let subject_json = serde_json::json!({
        "kind": subject.kind,
        "vertices": subject.mesh.positions.len(),
        "triangles": subject.mesh.triangles.len(),
        "has_albedo_texture": matches!(subject.albedo, SubjectAlbedo::Texture(_)),
        "has_landmarks": lm3d.is_some(),
        "blendshapes": {"eyeBlink": blink_l.is_some() && blink_r.is_some(), "jawOpen": jaw.is_some()},
        "seed": opts.seed,
        "lighting": opts.lighting,
        "look": subject.look,
        "parts": subject.parts.iter().map(|p| p.name.clone()).collect::<Vec<_>>(),
        "renderer": "hifihead_render::preview (GGX specular, roughness map, SH environment + key and fill lights with soft shadow maps, per-vertex ambient occlusion, alpha-tested hair, blended corneas); not the fitter's SH-Lambert model",
        "depth": {"width": dw, "height": dh, "unit_m": DEPTH_UNIT_M, "registered_to_colour": "nearest neighbour by the capture reader"},
        "notes": notes,
    });
    gt.write_subject(&subject_json)?;
    let preview = if opts.preview {
        let p = dir.join("preview.png");
        preview::contact_sheet(&p, &thumbs, &truths)?;
        Some(p)
    } else {
        None
    };
    writer.finish(entries)?;
    Ok(SynthReport {
        dir: dir.to_path_buf(),
        frames: n,
        width: opts.width,
        height: opts.height,
        subject: subject.kind.clone(),
        blink_frames: events.blink.iter().filter(|&&b| b >= 0.5).count(),
        mouth_open_frames: events.mouth.iter().filter(|&&m| m >= 0.2).count(),
        blur_frames: events.blur.iter().filter(|b| b.0 > 0.0).count(),
        preview,
        seconds: t0.elapsed().as_secs_f64(),
        notes,
    })
}

/// The shoulders proxy: an ellipsoid 44 × 26 × 24 cm (camera-frame axes), outward CCW.
fn torso_mesh() -> hifihead_core::TriMesh {
    let (n_lat, n_lon) = (14usize, 28usize);
    let mut pos = vec![];
    for j in 0..=n_lat {
        let th = std::f64::consts::PI * j as f64 / n_lat as f64;
        for i in 0..n_lon {
            let ph = std::f64::consts::TAU * i as f64 / n_lon as f64;
            pos.push([
                (0.22 * th.sin() * ph.cos()) as f32,
                (-0.13 * th.cos()) as f32,
                (0.12 * th.sin() * ph.sin()) as f32,
            ]);
        }
    }
    let mut tris = vec![];
    let m = n_lon as u32;
    for j in 0..n_lat as u32 {
        for i in 0..m {
            let a = j * m + i;
            let b = j * m + (i + 1) % m;
            tris.push([a, a + m, b]);
            tris.push([b, a + m, b + m]);
        }
    }
    let mut t = hifihead_core::TriMesh::new(pos, tris);
    t.compute_normals();
    t
}

/// Depth quantisation of the written PNGs (0.1 mm, as the TrueDepth sample's).
pub const DEPTH_UNIT_M: f64 = 0.0001;

/// The background wall (camera frame): a 16 × 12 grid over 1.3 × the field of view at
/// `wall_z`, tilted by `wall_tilt` (z = wall_z · (1 + t₀ u + t₁ v) at normalised
/// image coordinates (u, v)), UVs over the grid.
fn wall_mesh(cam: &Camera, look: &CaptureLook) -> hifihead_core::TriMesh {
    let (nx, ny) = (16usize, 12usize);
    let (hu, hv) = (1.3 * (cam.width as f64 / 2.0) / cam.fx, 1.3 * (cam.height as f64 / 2.0) / cam.fy);
    let mut pos = Vec::new();
    let mut uvs = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            let (s, t) = (i as f64 / nx as f64, j as f64 / ny as f64);
            let (u, v) = (-hu + 2.0 * hu * s, -hv + 2.0 * hv * t);
            let z = look.wall_z * (1.0 + look.wall_tilt[0] * u + look.wall_tilt[1] * v);
            pos.push([(u * z) as f32, (v * z) as f32, z as f32]);
            uvs.push([s as f32, t as f32]);
        }
    }
    let mut tris = Vec::new();
    let w = nx as u32 + 1;
    for j in 0..ny as u32 {
        for i in 0..nx as u32 {
            let a = j * w + i;
            tris.push([a, a + 1, a + w]);
            tris.push([a + 1, a + w + 1, a + w]);
        }
    }
    let mut m = hifihead_core::TriMesh::new(pos, tris);
    m.uv_triangles = m.triangles.clone();
    m.uvs = uvs;
    m.compute_normals();
    m
}

/// The wall's albedo: its colour with a soft wave pattern and thin vertical stripes.
fn wall_texture(look: &CaptureLook) -> Image<f32> {
    let (w, h) = (256usize, 192usize);
    let mut img = Image::new(w, h, 3, 0.0f32);
    for y in 0..h {
        for x in 0..w {
            let (u, v) = (x as f64 / w as f64 * 2.6 - 1.3, y as f64 / h as f64 * 2.0 - 1.0);
            let pattern = 0.85
                + 0.1 * ((u * 7.0).sin() * (v * 5.0).cos()) as f32
                + if (u * 3.0 + 10.0).fract() < 0.08 { 0.1 } else { 0.0 };
            for c in 0..3 {
                img.set(x, y, c, look.wall_rgb[c] * pattern);
            }
        }
    }
    img
}

/// The bottom of a head mesh's neck (head frame): the centre and half-widths (x, z)
/// of the vertices within 1.5 cm of its lowest point, and that height. `None` for a
/// mesh without a neck (its lowest part is wider than 16 cm).
fn neck_ring(mesh: &hifihead_core::TriMesh) -> Option<([f64; 3], [f64; 2])> {
    let (lo, _) = mesh.bounds()?;
    let ring: Vec<&[f32; 3]> = mesh.positions.iter().filter(|p| p[1] < lo[1] + 0.015).collect();
    if ring.is_empty() {
        return None;
    }
    let (mut a, mut b) = ([f64::MAX; 3], [f64::MIN; 3]);
    for p in &ring {
        for k in 0..3 {
            a[k] = a[k].min(p[k] as f64);
            b[k] = b[k].max(p[k] as f64);
        }
    }
    let half = [(b[0] - a[0]) / 2.0, (b[2] - a[2]) / 2.0];
    (half[0] < 0.08).then_some(([(a[0] + b[0]) / 2.0, lo[1] as f64, (a[2] + b[2]) / 2.0], half))
}

/// A neck that joins the head's neck to the shoulders: an elliptic tube (0.95 × the
/// ring's half-widths) from 3 cm up inside the head's neck (head frame, following
/// the head) down to `shoulder_top` (camera frame), returned in the head frame.
fn neck_mesh(ring: &([f64; 3], [f64; 2]), head_from_camera: &Pose, shoulder_top: [f64; 3]) -> hifihead_core::TriMesh {
    let (c, half) = *ring;
    let top = [c[0], c[1] + 0.03, c[2]];
    let bottom = head_from_camera.transform_point(shoulder_top);
    let (seg, rings) = (20usize, 6usize);
    let mut pos = Vec::new();
    for j in 0..=rings {
        let t = j as f64 / rings as f64;
        // Flaring a little towards the shoulders.
        let grow = 0.95 * (1.0 + 0.25 * t * t);
        let centre = [0, 1, 2].map(|k| top[k] + (bottom[k] - top[k]) * t);
        for i in 0..seg {
            let a = std::f64::consts::TAU * i as f64 / seg as f64;
            pos.push([
                (centre[0] + grow * half[0] * a.cos()) as f32,
                centre[1] as f32,
                (centre[2] + grow * half[1] * a.sin()) as f32,
            ]);
        }
    }
    let mut tris = Vec::new();
    let m = seg as u32;
    for j in 0..rings as u32 {
        for i in 0..m {
            let (a, b) = (j * m + i, j * m + (i + 1) % m);
            tris.push([a, b, a + m]);
            tris.push([b, b + m, a + m]);
        }
    }
    let mut t = hifihead_core::TriMesh::new(pos, tris);
    t.compute_normals();
    t
}

/// The mean skin colour of the lowest 4 cm of a subject's mesh (the neck's colour):
/// the albedo at the UV centroids (texture) or the vertices (per-vertex) there.
fn mean_albedo(subject: &Subject) -> [f32; 3] {
    let mut acc = [0f64; 3];
    let mut n = 0usize;
    let m = &subject.mesh;
    let low = m.bounds().map_or(f32::MAX, |(lo, _)| lo[1] + 0.04);
    match &subject.albedo {
        SubjectAlbedo::Texture(t) if m.has_uvs() => {
            for (tri, ut) in m.triangles.iter().zip(&m.uv_triangles) {
                if tri.iter().all(|&v| m.positions[v as usize][1] < low) {
                    let uv = ut.iter().fold([0f32; 2], |a, &i| {
                        [a[0] + m.uvs[i as usize][0] / 3.0, a[1] + m.uvs[i as usize][1] / 3.0]
                    });
                    let (x, y) = (uv[0] * t.width() as f32 - 0.5, uv[1] * t.height() as f32 - 0.5);
                    for k in 0..3 {
                        acc[k] += t.sample_bilinear(x, y, k.min(t.channels() - 1)) as f64;
                    }
                    n += 1;
                }
            }
        }
        SubjectAlbedo::Texture(_) => {}
        SubjectAlbedo::PerVertex(c) => {
            for (px, p) in c.iter().zip(&m.positions) {
                if p[1] < low {
                    for k in 0..3 {
                        acc[k] += px[k] as f64;
                    }
                    n += 1;
                }
            }
        }
    }
    if n == 0 {
        return [0.5, 0.35, 0.3];
    }
    acc.map(|v| (v / n as f64) as f32)
}

/// Pose of a frame for callers that want the trajectory alone.
pub fn trajectory_pose(seed: u64, frames: usize, i: usize, mesh: &hifihead_core::TriMesh) -> Pose {
    let t = trajectory::Trajectory::new(seed, frames);
    trajectory::camera_from_head(&t.state(i), trajectory::pivot_of(mesh))
}
