//! `hifihead bench`: the seeded benchmark suite of `hifihead_pipeline::bench` (variants
//! of the build on synthetic captures with ground truth, evaluated as `hifihead eval`
//! does). Prints the markdown table; `--json` the document of `OUT/bench.json`.

use std::path::PathBuf;

use crate::util::{check_output, require_input, CliError, CmdResult, Ctx, Outcome};

/// Which benchmark suite to run.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Suite {
    Quick,
    Full,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// quick (2 model subjects, full vs refine_none) or full (3 subjects, every variant).
    #[arg(long, value_enum, default_value = "quick")]
    pub suite: Suite,
    /// Output folder (captures, results, bench.json, bench.md).
    #[arg(short, long, default_value = "bench")]
    pub out: PathBuf,
    /// Replace an existing output folder.
    #[arg(long)]
    pub force: bool,
    /// An external head mesh (OBJ/PLY/GLB) to add as a subject; repeatable.
    #[arg(long, value_name = "MESH")]
    pub mesh: Vec<PathBuf>,
    /// Only these variants (comma-separated: full, refine_none, no_id, rgb_only,
    /// face2face, thies2015, single_view, no_initial_fit, lan_only).
    #[arg(long, value_delimiter = ',')]
    pub variants: Vec<String>,
}

pub fn run(args: &Args, ctx: &Ctx) -> CmdResult {
    check_output(&args.out, args.force)?;
    for m in &args.mesh {
        require_input(m, "mesh")?;
    }
    let suite = match args.suite {
        Suite::Quick => hifihead_pipeline::bench::Suite::Quick,
        Suite::Full => hifihead_pipeline::bench::Suite::Full,
    };
    // Before setup (which may take minutes).
    hifihead_pipeline::bench::suite_variants(suite, &args.variants).map_err(CliError::pipeline)?;
    let installed = crate::cmd::setup::ensure_all(ctx, false, "bench: setup")?;
    let inputs = hifihead_pipeline::bench::BenchInputs {
        store: &installed.store,
        model_path: &installed.model_path,
        out: &args.out,
        force: args.force,
        suite,
        meshes: args.mesh.clone(),
        variants: args.variants.clone(),
    };
    let report = hifihead_pipeline::bench::run_bench(&inputs, |msg| eprintln!("hifihead bench: {msg}"))
        .map_err(CliError::pipeline)?;
    Ok(Outcome::new(report.json, report.markdown))
}
