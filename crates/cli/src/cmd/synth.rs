//! `hifihead synth`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::util::{check_output, CliError, CmdResult, Ctx, Outcome};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output capture folder.
    #[arg(short, long)]
    pub out: PathBuf,
    /// `random` or a mesh file (OBJ/PLY/GLB), which keeps its metric size: see
    /// `--unit`, `--up`, `--forward`.
    #[arg(long, default_value = "random")]
    pub subject: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value_t = 250)]
    pub frames: usize,
    /// WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480")]
    pub resolution: String,
    /// Lighting variation level (0 flat, 1 moderate, 2 strong, 3 harsh).
    #[arg(long, default_value_t = 1)]
    pub lighting: u32,
    /// Also write a contact-sheet PNG (`preview.png`).
    #[arg(long)]
    pub preview: bool,
    /// Depth resolution WIDTHxHEIGHT (the sensor's own, same field of view as the
    /// colour; same aspect ratio). Default: half the colour resolution.
    #[arg(long)]
    pub depth_resolution: Option<String>,
    /// Colour samples per pixel side (anti-aliasing; 1 is fastest).
    #[arg(long, default_value_t = 2)]
    pub supersample: usize,
    /// Replace an existing output folder.
    #[arg(long)]
    pub force: bool,
    /// Morphable model for `--subject random` (default: the built default model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Unit of a mesh subject: m, dm, cm or mm. Default: detected — the one that puts
    /// the head width at the nose within 0.10–0.30 m; when none does, the units are
    /// arbitrary and the head is rescaled to 0.15 m wide (said in gt/subject.json).
    /// The metric size is otherwise kept.
    #[arg(long, value_name = "m|dm|cm|mm")]
    pub unit: Option<hifihead_synth::Unit>,
    /// The mesh subject's up axis (+x, -x, +y, -y, +z, -z), mapped to the head
    /// frame's +Y. Default: detected (the longer side below the nose is the neck).
    #[arg(long, value_name = "AXIS", allow_hyphen_values = true)]
    pub up: Option<hifihead_synth::Axis>,
    /// The axis out of the mesh subject's face (+x … -z), mapped to +Z. Default:
    /// detected (the lateral axis is the mirror-symmetry one; forward is the sharpest
    /// protrusion, the nose). A mesh that cannot be oriented exits 2 and asks for these.
    #[arg(long, value_name = "AXIS", allow_hyphen_values = true)]
    pub forward: Option<hifihead_synth::Axis>,
}

fn parse_resolution(s: &str) -> Result<(usize, usize), CliError> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| CliError::usage(anyhow::anyhow!("--resolution must be WIDTHxHEIGHT, got {s:?}")))?;
    let p = |v: &str| v.trim().parse::<usize>().map_err(|_| CliError::usage(anyhow::anyhow!("bad --resolution {s:?}")));
    Ok((p(w)?, p(h)?))
}

fn model_path(args: &Args, ctx: &Ctx) -> Result<PathBuf, CliError> {
    if let Some(m) = &args.model {
        return Ok(m.clone());
    }
    let store = hifihead_assets::AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
    let p = hifihead_builder::default_model_path(&store);
    if p.is_file() {
        Ok(p)
    } else {
        Err(CliError::usage(anyhow::anyhow!(
            "no default model at {}: run `hifihead setup` first, or pass --model FILE",
            p.display()
        )))
    }
}

fn load_mesh_subject(path: &Path, args: &Args) -> Result<hifihead_synth::Subject, CliError> {
    let (mesh, texture) = hifihead_synth::read_subject(path).map_err(CliError::synth)?;
    let frame = hifihead_synth::MeshFrameOptions { unit: args.unit, up: args.up, forward: args.forward };
    hifihead_synth::Subject::from_mesh_with(mesh, texture, args.seed, &frame).map_err(CliError::synth)
}

pub fn run(args: &Args, ctx: &Ctx) -> CmdResult {
    let (width, height) = parse_resolution(&args.resolution)?;
    check_output(&args.out, args.force)?;
    let subject = if args.subject == "random" {
        let mp = model_path(args, ctx)?;
        let model = Arc::new(hifihead_morph::MorphableModel::load(&mp).map_err(CliError::usage)?);
        let anny = hifihead_assets::AssetStore::open(ctx.home.clone()).ok().map(|s| s.anny_data_path());
        hifihead_synth::Subject::default_random(model, anny.as_deref(), args.seed).map_err(CliError::synth)?
    } else {
        load_mesh_subject(Path::new(&args.subject), args)?
    };
    let opts = hifihead_synth::SynthOptions {
        seed: args.seed,
        frames: args.frames,
        width,
        height,
        lighting: args.lighting,
        preview: args.preview,
        depth_size: args.depth_resolution.as_deref().map(parse_resolution).transpose()?,
        supersample: args.supersample,
    };
    // Written to a temporary sibling, renamed when complete (DESIGN §10).
    let out = hifihead_pipeline::output::OutputDir::begin(&args.out, args.force).map_err(CliError::pipeline)?;
    let report = hifihead_synth::synthesize(&subject, &opts, out.path()).map_err(CliError::synth)?;
    out.commit().map_err(CliError::pipeline)?;
    let mut json = serde_json::to_value(&report).unwrap_or_default();
    json["dir"] = serde_json::json!(args.out);
    if report.preview.is_some() {
        json["preview"] = serde_json::json!(args.out.join("preview.png"));
    }
    let text = format!(
        "wrote {} frames ({}x{}) of a {} subject to {} in {:.1} s ({} blink, {} mouth-open, {} blurred frames)",
        report.frames,
        width,
        height,
        report.subject,
        args.out.display(),
        report.seconds,
        report.blink_frames,
        report.mouth_open_frames,
        report.blur_frames
    );
    Ok(Outcome::new(json, text))
}
