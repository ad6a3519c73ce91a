//! `hifihead model ...`: morphable-model tools.

use std::path::PathBuf;

use crate::util::{CliError, CmdResult, Ctx};

#[derive(clap::Subcommand, Debug)]
pub enum ModelCommand {
    /// Describe a model file (default: the built-in model).
    Info(InfoArgs),
    /// Write a sampled face to look at.
    Sample(SampleArgs),
    /// Build the default model from the MakeHuman assets.
    BuildDefault(BuildDefaultArgs),
    /// Build an augmented model from a folder of registered meshes.
    Build(BuildArgs),
    /// Import the HiFi3D++ MAT files of the paper.
    ImportHifi3d(ImportHifi3dArgs),
    /// Import the Basel Face Model 2009.
    ImportBfm(ImportBfmArgs),
    /// Fitting error of held-out faces against the number of bases (paper Fig. 6).
    EvalCapacity(EvalCapacityArgs),
}

#[derive(clap::Args, Debug)]
pub struct InfoArgs {
    /// Model file (default: the built-in model).
    pub model: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct SampleArgs {
    #[arg(long)]
    pub model: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The mean face.
    #[arg(long)]
    pub mean: bool,
    /// Scale of the sampled coefficients in standard deviations.
    #[arg(long, default_value_t = 1.0)]
    pub sigma: f64,
    /// NAME=WEIGHT, repeatable.
    #[arg(long)]
    pub expression: Vec<String>,
    /// Output .glb, .obj or .ply.
    #[arg(short, long)]
    pub out: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct BuildDefaultArgs {
    /// Output model file (default: the cache).
    #[arg(short, long)]
    pub out: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A small, fast build for tests.
    #[arg(long)]
    pub quick: bool,
}

#[derive(clap::Args, Debug)]
pub struct BuildArgs {
    /// Folder of registered meshes with one topology.
    #[arg(long)]
    pub meshes: PathBuf,
    /// Apply the paper's augmentation.
    #[arg(long)]
    pub augment: bool,
    #[arg(short, long)]
    pub out: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct ImportHifi3dArgs {
    #[arg(long)]
    pub shape: PathBuf,
    #[arg(long)]
    pub albedo: Option<PathBuf>,
    #[arg(short, long)]
    pub out: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct ImportBfmArgs {
    pub mat: PathBuf,
    #[arg(short, long)]
    pub out: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct EvalCapacityArgs {
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Also write the plot here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

pub fn run(cmd: &ModelCommand, _ctx: &Ctx) -> CmdResult {
    let stage = match cmd {
        ModelCommand::Info(_) => "model info",
        ModelCommand::Sample(_) => "model sample",
        ModelCommand::BuildDefault(_) => "model build-default",
        ModelCommand::Build(_) => "model build",
        ModelCommand::ImportHifi3d(_) => "model import-hifi3d",
        ModelCommand::ImportBfm(_) => "model import-bfm",
        ModelCommand::EvalCapacity(_) => "model eval-capacity",
    };
    Err(CliError::not_implemented(stage))
}
