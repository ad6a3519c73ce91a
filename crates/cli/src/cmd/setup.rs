//! `hifihead setup`: fetch and verify the pinned assets (DESIGN §4), then build the
//! default model (DESIGN §5, `hifihead_builder::ensure_default_model`) and its
//! regional pyramid bases (`hifihead_builder::ensure_default_reflectance`), and remove
//! cached default models that the current builder would not produce (older keys,
//! the legacy `default-v<N>` files), saying which.
//! Idempotent: a second run does no network, builds nothing and takes milliseconds.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use hifihead_assets::{AssetStore, SetupReport};

use crate::util::{CliError, CmdResult, Ctx, Outcome};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Rebuild the default model even when it is cached.
    #[arg(long)]
    pub force: bool,
}

/// What setup installed: the asset manifest and the default model.
pub struct Installed {
    pub store: AssetStore,
    pub report: SetupReport,
    pub model_path: PathBuf,
    pub model_built: bool,
    pub model_seconds: f64,
    /// Stale cached default models removed by this call.
    pub removed: Vec<PathBuf>,
}

/// Setup's logic, shared with `demo`: assets first, then the default model. `stage`
/// prefixes error messages (e.g. "setup", "demo: setup").
pub fn ensure_all(ctx: &Ctx, force_model: bool, stage: &str) -> Result<Installed, CliError> {
    let store = AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
    let report = store.ensure().with_context(|| format!("{stage}: assets")).map_err(CliError::failure)?;
    let model_path = hifihead_builder::default_model_path(&store);
    if force_model && model_path.exists() {
        std::fs::remove_file(&model_path)
            .with_context(|| format!("{stage}: default model: cannot remove {}", model_path.display()))
            .map_err(CliError::failure)?;
    }
    let model_built = !model_path.exists();
    if model_built {
        eprintln!("hifihead setup: building the default model (once) into {}", model_path.display());
    }
    let t_model = Instant::now();
    let model_path = hifihead_builder::ensure_default_model(&store)
        .with_context(|| format!("{stage}: default model"))
        .map_err(CliError::failure)?;
    // The default model's regional pyramid bases (§6.1), beside it; rebuilt when the
    // model or their construction changes.
    let rpb_path = hifihead_morph::rpb::beside_model(&model_path);
    let mut told = false;
    hifihead_builder::ensure_default_reflectance(&store, &model_path, |done, total| {
        if !told {
            eprintln!("hifihead setup: building the default regional pyramid bases (once) into {}", rpb_path.display());
            told = true;
        }
        if done % 10 == 0 || done == total {
            eprintln!("hifihead setup: regional bases: sample {done}/{total}");
        }
    })
    .with_context(|| format!("{stage}: default regional pyramid bases"))
    .map_err(CliError::failure)?;
    let model_seconds = t_model.elapsed().as_secs_f64();
    let removed = hifihead_builder::remove_stale_models(&store)
        .with_context(|| format!("{stage}: removing stale default models"))
        .map_err(CliError::failure)?;
    for p in &removed {
        eprintln!(
            "hifihead setup: removed the stale default model {} (built by other code, assets or options)",
            p.display()
        );
    }
    Ok(Installed { store, report, model_path, model_built, model_seconds, removed })
}

pub fn run(args: &Args, ctx: &Ctx) -> CmdResult {
    let t0 = Instant::now();
    let Installed { store, report, model_path, model_built, model_seconds, removed } =
        ensure_all(ctx, args.force, "setup")?;
    let mut json = serde_json::to_value(&report).context("setup: report").map_err(CliError::failure)?;
    let mut text = format!("assets in {}:", store.home().display());
    for (name, rec) in &report.assets {
        text.push_str(&format!("\n  {name} {} ({} files)", rec.version, rec.files.len()));
    }
    if report.fetched.is_empty() {
        text.push_str("\nnothing to fetch (cached)");
    } else {
        text.push_str(&format!("\nfetched: {}", report.fetched.join(", ")));
    }
    text.push_str(&format!(
        "\ndefault model: {}{}",
        model_path.display(),
        if model_built { format!(" (built in {model_seconds:.1} s)") } else { " (cached)".into() }
    ));
    for p in &removed {
        text.push_str(&format!("\nremoved stale default model: {}", p.display()));
    }
    let seconds = t0.elapsed().as_secs_f64();
    text.push_str(&format!("\ndone in {seconds:.2} s"));
    if let Some(obj) = json.as_object_mut() {
        obj.insert("fetched".into(), serde_json::json!(report.fetched));
        obj.insert(
            "default_model".into(),
            serde_json::json!({
                "path": model_path,
                "built": model_built,
                "seconds": model_seconds,
                "cache_key": hifihead_builder::current_default_key().hex(),
                "removed": removed,
            }),
        );
    }
    Ok(Outcome::new(json, text))
}
