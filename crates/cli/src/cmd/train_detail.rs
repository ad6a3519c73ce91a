//! `hifihead train-detail --dataset DIR`: trains the two detail refinement networks of
//! paper §6.3 (`hifihead_texture::detail_net`) on pairs of maps and writes a safetensors
//! checkpoint for `hifihead build --detail-model FILE`. Resumes from OUT when it exists
//! (`--restart` starts afresh); the per-step losses are appended to `OUT.losses.csv`.
//!
//! The dataset layout (`hifihead_texture::detail_net::dataset`, also in docs/DESIGN.md):
//! `DIR/{fitted_albedo,fitted_normal,albedo,normal}/NAME.png`, optional
//! `DIR/mask/NAME.png` and `DIR/regions.png`.
//!
//! Exit 2: an unreadable or malformed dataset (the message names the file), a checkpoint
//! at OUT that is not ours, bad options; exit 1: training failed.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::anyhow;
use hifihead_face::nn::Threads;
use hifihead_texture::detail_net::{Dataset, DetailNetError, StepLosses, TrainOptions, Trainer};
use serde_json::json;

use crate::util::{CliError, CmdResult, Ctx, Outcome};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The training folder: fitted_albedo/, fitted_normal/, albedo/, normal/ (NAME.png
    /// each), optional mask/ and regions.png.
    #[arg(long, value_name = "DIR")]
    pub dataset: PathBuf,
    /// The checkpoint to write, and to resume from when it exists.
    #[arg(short, long, default_value = "detail.safetensors")]
    pub out: PathBuf,
    /// Total training steps (the paper: 75000); a resumed run continues up to it.
    #[arg(long, default_value_t = 75_000)]
    pub steps: u64,
    /// Write the checkpoint every N steps (and at the end).
    #[arg(long, value_name = "N", default_value_t = 500)]
    pub save_every: u64,
    /// Side of each step's random crop (a multiple of 8; cut to the map size).
    #[arg(long, default_value_t = TrainOptions::default().crop)]
    pub crop: usize,
    /// Adam's learning rate (pix2pix: 2e-4).
    #[arg(long, default_value_t = TrainOptions::default().lr)]
    pub lr: f64,
    /// Seed of the initial weights and of every step's draws.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Start afresh, replacing OUT, instead of resuming from it.
    #[arg(long)]
    pub restart: bool,
}

fn bad_input(e: DetailNetError) -> CliError {
    match e {
        DetailNetError::Shape(_) => CliError::failure(e),
        _ => CliError::usage(e),
    }
}

fn csv_line(s: &StepLosses) -> String {
    let (a, n) = (&s.albedo, &s.normal);
    format!(
        "{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}\n",
        s.step, a.l1, a.gan, a.extra, a.total, a.discriminator, n.l1, n.gan, n.extra, n.total, n.discriminator
    )
}

const CSV_HEADER: &str = "step,albedo_l1,albedo_gan,albedo_tv,albedo_total,albedo_d,normal_l1,normal_gan,normal_cosine,normal_total,normal_d\n";

fn losses_path(out: &Path) -> PathBuf {
    let mut name = out.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".losses.csv");
    out.with_file_name(name)
}

pub fn run(args: &Args, ctx: &Ctx) -> CmdResult {
    if args.crop < 8 || !args.crop.is_multiple_of(8) {
        return Err(CliError::usage(anyhow!("--crop must be a positive multiple of 8, got {}", args.crop)));
    }
    if !(args.lr > 0.0 && args.lr < 1.0) {
        return Err(CliError::usage(anyhow!("--lr must lie in (0, 1), got {}", args.lr)));
    }
    if args.save_every == 0 {
        return Err(CliError::usage(anyhow!("--save-every must be at least 1")));
    }
    let data = Dataset::open(&args.dataset).map_err(bad_input)?;
    let resume = args.out.exists() && !args.restart;
    let mut trainer = if resume {
        Trainer::load(&args.out).map_err(bad_input)?
    } else {
        let mut o = TrainOptions { crop: args.crop, lr: args.lr, ..Default::default() };
        if let Some(s) = args.seed {
            o.seed = s;
        }
        Trainer::new(o)
    };
    trainer.dataset = args.dataset.display().to_string();
    let resumed_from = trainer.step;
    if resume {
        tracing::info!(
            "train-detail: resuming {} at step {resumed_from} (with its stored options)",
            args.out.display()
        );
        let o = &trainer.options;
        if o.crop != args.crop || o.lr != args.lr || args.seed.is_some_and(|s| s != o.seed) {
            tracing::warn!(
                "train-detail: resuming with the checkpoint's options (crop {}, lr {}, seed {}); --restart applies new ones",
                o.crop,
                o.lr,
                o.seed
            );
        }
    }
    let log_path = losses_path(&args.out);
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(resume)
        .write(true)
        .truncate(!resume)
        .open(&log_path)
        .map_err(|e| CliError::usage(anyhow!("cannot write {}: {e}", log_path.display())))?;
    if !resume || log.metadata().map(|m| m.len() == 0).unwrap_or(true) {
        log.write_all(CSV_HEADER.as_bytes()).map_err(|e| CliError::failure(anyhow!("{}: {e}", log_path.display())))?;
    }
    let t0 = Instant::now();
    let todo = args.steps.saturating_sub(trainer.step);
    let bar = ctx.progress(todo, "train-detail");
    let mut first: Option<StepLosses> = None;
    let mut last: Option<StepLosses> = None;
    while trainer.step < args.steps {
        let s = trainer.step(&data, Threads::Rayon(0)).map_err(|e| match e {
            DetailNetError::Shape(_) => CliError::failure(e),
            e => CliError::usage(e),
        })?;
        log.write_all(csv_line(&s).as_bytes())
            .map_err(|e| CliError::failure(anyhow!("{}: {e}", log_path.display())))?;
        first.get_or_insert(s);
        last = Some(s);
        bar.inc(1);
        bar.set_message(format!("L1 {:.4}/{:.4}", s.albedo.l1, s.normal.l1));
        if !ctx.progress_enabled() && (s.step % 50 == 0 || s.step == args.steps) {
            eprintln!(
                "train-detail: step {}/{}: albedo L1 {:.4} GAN {:.3} TV {:.4} (D {:.3}); normal L1 {:.4} GAN {:.3} cos {:.4} (D {:.3})",
                s.step,
                args.steps,
                s.albedo.l1,
                s.albedo.gan,
                s.albedo.extra,
                s.albedo.discriminator,
                s.normal.l1,
                s.normal.gan,
                s.normal.extra,
                s.normal.discriminator
            );
        }
        if s.step % args.save_every == 0 {
            trainer.save(&args.out).map_err(CliError::failure)?;
        }
    }
    trainer.save(&args.out).map_err(CliError::failure)?;
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    let steps_run = trainer.step - resumed_from;
    let doc = json!({
        "checkpoint": args.out.display().to_string(),
        "losses_csv": log_path.display().to_string(),
        "dataset": args.dataset.display().to_string(),
        "pairs": data.len(),
        "map_size": [data.size.0, data.size.1],
        "steps": trainer.step,
        "resumed_from": resumed_from,
        "steps_run": steps_run,
        "seconds": (secs * 1000.0).round() / 1000.0,
        "first": first,
        "last": last,
        "options": trainer.options,
    });
    let text = match (first, last) {
        (Some(f), Some(l)) => format!(
            "train-detail: {} pairs of {}×{} maps, steps {}→{} in {secs:.1} s; L1 albedo {:.4} → {:.4}, normal {:.4} → {:.4}\ncheckpoint: {}\nlosses: {}",
            data.len(),
            data.size.0,
            data.size.1,
            resumed_from,
            trainer.step,
            f.albedo.l1,
            l.albedo.l1,
            f.normal.l1,
            l.normal.l1,
            args.out.display(),
            log_path.display()
        ),
        _ => format!("train-detail: {} already has {} steps (--steps {}); nothing to do", args.out.display(), trainer.step, args.steps),
    };
    Ok(Outcome::new(doc, text))
}
