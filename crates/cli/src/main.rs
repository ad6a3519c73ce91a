//! The `hifihead` binary: parses arguments, calls the library crates, prints one JSON
//! document with `--json`, and maps failures to the exit codes of DESIGN §7
//! (0 success, 1 processing failure, 2 bad usage or unreadable input).
//! No algorithm lives here: each subcommand is a module in `cmd/` that turns its
//! arguments into a library call.

mod cmd;
mod util;

use clap::{Parser, Subcommand};

use util::Ctx;

/// hifihead — a riggable 3D head avatar from an RGB-D selfie video.
#[derive(Parser, Debug)]
#[command(name = "hifihead", version, about, propagate_version = true)]
struct Cli {
    /// Print exactly one JSON document on stdout (logs and progress go to stderr).
    #[arg(long, global = true)]
    json: bool,
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Asset cache (default: $HIFIHEAD_HOME, else ~/.cache/hifihead).
    #[arg(long, global = true, value_name = "DIR")]
    home: Option<std::path::PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Fetch and verify the pinned assets, build the default model (cached, idempotent).
    Setup(cmd::setup::Args),
    /// Synthesise a capture, build the avatar, evaluate it, write OUT/.
    Demo(cmd::demo::Args),
    /// Build an avatar from a capture (the main job).
    Build(cmd::build::Args),
    /// Write a synthetic RGB-D selfie capture with ground truth.
    Synth(cmd::synth::Args),
    /// Geometry and texture errors of a result against ground truth.
    Eval(cmd::eval::Args),
    /// Faces, boxes, 68 landmarks, head pose (+ 128-D descriptors).
    Landmarks(cmd::landmarks::Args),
    /// Frame selection only.
    Select(cmd::select::Args),
    /// Morphable-model tools.
    #[command(subcommand)]
    Model(cmd::model::ModelCommand),
    /// Render an avatar GLB to PNG.
    Render(cmd::render::Args),
    /// Run the benchmark suite.
    Bench(cmd::bench::Args),
    /// Animate an avatar's blendshapes from an ARKit recording (CSV).
    Animate(cmd::animate::Args),
    /// Train the detail refinement networks (paper §6.3) on pairs of maps.
    TrainDetail(cmd::train_detail::Args),
}

fn main() {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            // --help and --version are successes; everything else is bad usage (exit 2).
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            // With --json, a usage error still prints exactly one JSON document.
            if code != 0 && std::env::args().any(|a| a == "--json") {
                let rendered = e.render().to_string();
                let first = rendered.lines().next().unwrap_or("bad usage").trim_start_matches("error: ");
                let doc = serde_json::json!({"error": first, "exit_code": code});
                util::print_stdout(&doc.to_string());
            }
            std::process::exit(code);
        }
    };
    util::init_logging(cli.verbose);
    let ctx = Ctx::new(cli.json, cli.home.clone());
    let result = match &cli.command {
        Command::Setup(a) => cmd::setup::run(a, &ctx),
        Command::Demo(a) => cmd::demo::run(a, &ctx),
        Command::Build(a) => cmd::build::run(a, &ctx),
        Command::Synth(a) => cmd::synth::run(a, &ctx),
        Command::Eval(a) => cmd::eval::run(a, &ctx),
        Command::Landmarks(a) => cmd::landmarks::run(a, &ctx),
        Command::Select(a) => cmd::select::run(a, &ctx),
        Command::Model(a) => cmd::model::run(a, &ctx),
        Command::Render(a) => cmd::render::run(a, &ctx),
        Command::Bench(a) => cmd::bench::run(a, &ctx),
        Command::Animate(a) => cmd::animate::run(a, &ctx),
        Command::TrainDetail(a) => cmd::train_detail::run(a, &ctx),
    };
    std::process::exit(util::finish(result, &ctx));
}
