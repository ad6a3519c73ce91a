//! `hifihead setup`: fetch and verify the pinned assets (DESIGN §4), then build the
//! default model. Idempotent: a second run does no network and takes milliseconds.

use std::time::Instant;

use anyhow::Context;
use hifihead_assets::AssetStore;

use crate::util::{CliError, CmdResult, Ctx, Outcome};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Rebuild the default model even when it is cached.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: &Args, ctx: &Ctx) -> CmdResult {
    let t0 = Instant::now();
    let store = AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
    let report = store.ensure().context("setup: assets").map_err(CliError::failure)?;
    let mut json = serde_json::to_value(&report).context("setup: report").map_err(CliError::failure)?;

    // HOOK (morph): the default model is built here once `hifihead-morph` provides
    // `ensure_default_model(&AssetStore)`; until then setup installs the assets only.
    let _ = args.force;

    let mut text = format!("assets in {}:", store.home().display());
    for (name, rec) in &report.assets {
        text.push_str(&format!("\n  {name} {} ({} files)", rec.version, rec.files.len()));
    }
    if report.fetched.is_empty() {
        text.push_str("\nnothing to fetch (cached)");
    } else {
        text.push_str(&format!("\nfetched: {}", report.fetched.join(", ")));
    }
    let seconds = t0.elapsed().as_secs_f64();
    text.push_str(&format!("\ndone in {seconds:.2} s"));
    if let Some(obj) = json.as_object_mut() {
        obj.insert("fetched".into(), serde_json::json!(report.fetched));
    }
    Ok(Outcome::new(json, text))
}
