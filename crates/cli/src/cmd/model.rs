//! `hifihead model ...`: morphable-model tools.

use std::path::{Path, PathBuf};

use anyhow::Context;
use hifihead_morph::import::{bfm, hifi3d, Units};
use hifihead_morph::{MorphableModel, SampleOptions};

use crate::util::{check_output, CliError, CmdResult, Ctx, Outcome};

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
    /// Import the HiFi3D++ MAT files of the paper (and its regional pyramid bases, `--rpb`).
    ImportHifi3d(ImportHifi3dArgs),
    /// Build the regional pyramid bases (paper §6.1) of a model: from a folder of map
    /// triplets (`--dataset`), or the default procedural ones (without it).
    BuildReflectance(BuildReflectanceArgs),
    /// Import the Basel Face Model 2009.
    ImportBfm(ImportBfmArgs),
    /// Fitting error of held-out faces against the number of bases (paper Fig. 6),
    /// or of raw scans (`--meshes DIR`, registered first) per number of components.
    EvalCapacity(EvalCapacityArgs),
    /// Register a head scan of any topology to the model's topology (landmarks,
    /// model fit, non-rigid ICP); the output is in the scan's frame and units.
    Register(RegisterArgs),
}

#[derive(clap::Args, Debug)]
pub struct RegisterArgs {
    /// The scan: OBJ, PLY or GLB.
    pub scan: PathBuf,
    /// Output mesh (.obj, .ply or .glb) in the model's topology.
    #[arg(short, long)]
    pub out: PathBuf,
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// `auto` (rendered views + dlib) or a JSON file of 68 `[x, y, z]` (or null) in the
    /// scan's frame and units.
    #[arg(long, default_value = "auto")]
    pub landmarks: String,
    /// The scan's unit (m, dm, cm, mm); default: detected.
    #[arg(long)]
    pub unit: Option<hifihead_geometry::orient::Unit>,
    /// The scan's up axis (+x … -z); default: detected.
    #[arg(long)]
    pub up: Option<hifihead_geometry::orient::Axis>,
    /// The scan's forward axis (out of the face); default: detected.
    #[arg(long)]
    pub forward: Option<hifihead_geometry::orient::Axis>,
    /// Also write the report JSON here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Also write a picture: scan | registered | residual heat-map (0–2 mm), two views.
    #[arg(long)]
    pub picture: Option<PathBuf>,
    /// Overwrite existing outputs.
    #[arg(long)]
    pub force: bool,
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
    /// Overwrite an existing output file.
    #[arg(long)]
    pub force: bool,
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
    /// The meshes are raw scans of any topology: register each to the default model
    /// (or `--model`) first; the registered meshes are kept in `OUT.registered/`.
    #[arg(long)]
    pub register: bool,
    /// The model whose topology `--register` uses (default: the built-in model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    #[arg(short, long)]
    pub out: PathBuf,
    /// Overwrite an existing output file.
    #[arg(long)]
    pub force: bool,
}

#[derive(clap::Args, Debug)]
pub struct ImportHifi3dArgs {
    /// The shape file (AI-NExT-Shape.mat).
    #[arg(long)]
    pub shape: PathBuf,
    /// The global albedo file (AI-NExT-Albedo-Global.mat).
    #[arg(long)]
    pub albedo: Option<PathBuf>,
    /// Length unit of the file: auto, m, cm or mm (HiFi3D files are in cm).
    #[arg(long, default_value = "auto")]
    pub units: String,
    /// REALY-style barycentric keypoints ([[triangle, b1, b2], ...]) to use as landmarks.
    #[arg(long, value_name = "FILE")]
    pub keypoints_bary: Option<PathBuf>,
    /// The `AI-NExT-AlbedoNormal-RPB` folder (`*_uv512.mat`, `*_uv.mat`,
    /// `*_normal.mat`): its regional pyramid bases are written beside OUT
    /// (`OUT` with `.rpb.safetensors`).
    #[arg(long, value_name = "DIR")]
    pub rpb: Option<PathBuf>,
    /// Output model file.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Overwrite an existing output file.
    #[arg(long)]
    pub force: bool,
}

#[derive(clap::Args, Debug)]
pub struct BuildReflectanceArgs {
    /// Folder of map triplets in the model's UV layout: `NAME.albedo512.png` (sRGB),
    /// `NAME.albedo2048.png` (sRGB) and `NAME.normal2048.png` (tangent space, stored
    /// (n + 1)/2, not sRGB), for every sample NAME. Without it: the default
    /// procedural (synthetic) population.
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// The model whose UV layout and 8 texture regions the bases follow (default: the
    /// built-in model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Output file (default: beside the model, `<model>.rpb.safetensors`, where
    /// `hifihead build` looks for it).
    #[arg(short, long)]
    pub out: Option<PathBuf>,
    /// Components per region (at most samples − 1).
    #[arg(long, default_value_t = 10)]
    pub components: usize,
    /// Feathering of the regions into one another, in texels of the 512² label map.
    #[arg(long, default_value_t = 4)]
    pub feather: usize,
    /// Overwrite an existing output file.
    #[arg(long)]
    pub force: bool,
}

#[derive(clap::Args, Debug)]
pub struct ImportBfmArgs {
    /// 01_MorphableModel.mat.
    pub mat: PathBuf,
    /// Length unit of the file (BFM is in mm).
    #[arg(long, default_value = "mm")]
    pub units: String,
    /// Output model file.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Overwrite an existing output file.
    #[arg(long)]
    pub force: bool,
}

#[derive(clap::Args, Debug)]
pub struct EvalCapacityArgs {
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Also write the plot here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Raw scans (any topology) to measure the model on: each is registered, then
    /// fitted by the first d components, per scan and per d.
    #[arg(long)]
    pub meshes: Option<PathBuf>,
}

pub fn run(cmd: &ModelCommand, ctx: &Ctx) -> CmdResult {
    match cmd {
        ModelCommand::Info(a) => info(a, ctx),
        ModelCommand::Sample(a) => sample(a, ctx),
        ModelCommand::BuildDefault(a) => build_default(a, ctx),
        ModelCommand::Build(a) => build(a, ctx),
        ModelCommand::ImportHifi3d(a) => import_hifi3d(a, ctx),
        ModelCommand::BuildReflectance(a) => build_reflectance(a, ctx),
        ModelCommand::ImportBfm(a) => import_bfm(a, ctx),
        ModelCommand::EvalCapacity(a) => eval_capacity(a, ctx),
        ModelCommand::Register(a) => register(a, ctx),
    }
}

/// The model file to use: the given path, else the cached default model (built
/// on first use).
fn model_path(given: Option<&PathBuf>, ctx: &Ctx) -> Result<PathBuf, CliError> {
    if let Some(p) = given {
        return Ok(p.clone());
    }
    let store = hifihead_assets::AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
    hifihead_builder::ensure_default_model(&store)
        .context("default model (run `hifihead setup`, or pass a model file)")
        .map_err(CliError::failure)
}

fn load(given: Option<&PathBuf>, ctx: &Ctx) -> Result<(PathBuf, MorphableModel), CliError> {
    let path = model_path(given, ctx)?;
    let model = MorphableModel::load(&path).map_err(CliError::usage)?;
    Ok((path, model))
}

fn units(s: &str) -> Result<Units, CliError> {
    Units::parse(s).ok_or_else(|| CliError::usage(anyhow::anyhow!("--units must be auto, m, cm or mm, not '{s}'")))
}

fn info(a: &InfoArgs, ctx: &Ctx) -> CmdResult {
    let (path, model) = load(a.model.as_ref(), ctx)?;
    let mut json = model.info_json();
    json["path"] = path.display().to_string().into();
    let mut text = format!("{}\n  file: {}", model.info_text().trim_end(), path.display());
    let (uv_json, uv_text) = uv_layout(&model);
    json["uv_layout"] = uv_json;
    text.push_str(&uv_text);
    // The regional pyramid bases beside the model (§6.1), if any.
    let rpb_path = hifihead_morph::rpb::beside_model(&path);
    if rpb_path.is_file() {
        let rb = hifihead_morph::RegionalBases::load(&rpb_path).map_err(CliError::usage)?;
        text.push_str(&format!("\n  {}\n    file: {}", rb.info_text(), rpb_path.display()));
        json["regional_bases"] = rb.info_json();
        json["regional_bases"]["path"] = rpb_path.display().to_string().into();
    } else {
        text.push_str("\n  regional pyramid bases: none (`hifihead model build-reflectance`)");
        json["regional_bases"] = serde_json::Value::Null;
    }
    // Built models carry the cache key of what built them (hifihead_builder::cache).
    let key = model.metadata.get("cache_key").and_then(|k| k.as_str());
    json["cache_key"] = key.into();
    json["builder_version"] = model.metadata.get("builder_version").cloned().unwrap_or_default();
    match key {
        Some(k) => {
            let current = hifihead_builder::current_default_key();
            let note = if k == current.hex() { " (the current default model)" } else { "" };
            text.push_str(&format!("\n  cache key: {k}{note}"));
        }
        None => text.push_str("\n  cache key: none (not built by the default-model cache)"),
    }
    Ok(Outcome::new(json, text))
}

/// The UV layout's share of the square, texel density at 2048² and distortion, for
/// the model's face region and for the whole mesh (issue 11 point 0).
fn uv_layout(model: &MorphableModel) -> (serde_json::Value, String) {
    let topo = &model.topology;
    if topo.uvs.is_empty() || topo.uv_triangles.len() != topo.triangles.len() {
        return (serde_json::Value::Null, "\n  UV layout: none".into());
    }
    let n = model.vertex_count();
    let face: Vec<bool> = match model.regions.get(hifihead_morph::model::region::FACE) {
        Some(m) if m.weights.len() == n => {
            topo.triangles.iter().map(|t| t.iter().all(|&v| m.weights[v as usize] > 0.5)).collect()
        }
        _ => vec![true; topo.triangles.len()],
    };
    let all = vec![true; topo.triangles.len()];
    let mut json = serde_json::Map::new();
    let mut text = String::from("\n  UV layout (at 2048²):");
    for (name, keep) in [("face", &face), ("head", &all)] {
        let s =
            hifihead_geometry::uv_layout::measure(&model.mean, &topo.triangles, &topo.uvs, &topo.uv_triangles, keep);
        text.push_str(&format!(
            "\n    {name}: {:.1} % of the square, {:.2} texels/mm (p10–p90 {:.2}–{:.2}× the mean), angle distortion {:.2} mean, {:.2} p95, {} folded triangles",
            100.0 * s.area_fraction,
            s.texels_per_mm(2048),
            s.density_p10,
            s.density_p90,
            s.angle_mean,
            s.angle_p95,
            s.flipped
        ));
        let mut v = serde_json::to_value(s).unwrap_or_default();
        v["texels_per_mm_2048"] = s.texels_per_mm(2048).into();
        json.insert(name.into(), v);
    }
    (json.into(), text)
}

fn parse_expression(s: &str) -> Result<(String, f32), CliError> {
    let bad = || CliError::usage(anyhow::anyhow!("--expression wants NAME=WEIGHT, got '{s}'"));
    let (name, w) = s.split_once('=').ok_or_else(bad)?;
    let w: f32 = w.trim().parse().map_err(|_| bad())?;
    if !w.is_finite() {
        return Err(bad());
    }
    Ok((name.trim().to_string(), w))
}

fn sample(a: &SampleArgs, ctx: &Ctx) -> CmdResult {
    check_output(&a.out, a.force)?;
    hifihead_export::MeshFormat::from_path(&a.out).map_err(CliError::usage)?;
    if !(a.sigma.is_finite() && a.sigma >= 0.0) {
        return Err(CliError::usage(anyhow::anyhow!("--sigma must be a non-negative number")));
    }
    let (path, model) = load(a.model.as_ref(), ctx)?;
    let expressions = a.expression.iter().map(|e| parse_expression(e)).collect::<Result<Vec<_>, _>>()?;
    let opts = SampleOptions { seed: a.seed, mean: a.mean, sigma: a.sigma as f32, expressions };
    let (mesh, coeffs) = model.sample(&opts).map_err(CliError::usage)?;
    // GLB/glTF get the sampled albedo as the base-colour texture; OBJ/PLY the mesh only.
    let mut node = hifihead_export::Node::new("head", mesh.clone());
    let textured = matches!(
        hifihead_export::MeshFormat::from_path(&a.out),
        Ok(hifihead_export::MeshFormat::Glb | hifihead_export::MeshFormat::Gltf)
    );
    if textured {
        node.material.base_color_texture = model.sample_albedo(&opts);
    }
    let has_texture = node.material.base_color_texture.is_some();
    let scene = hifihead_export::Scene { nodes: vec![node], ..Default::default() };
    hifihead_export::write_scene(&a.out, &scene)
        .context("model sample: writing the mesh")
        .map_err(CliError::failure)?;
    let json = serde_json::json!({
        "model": path.display().to_string(),
        "out": a.out.display().to_string(),
        "seed": a.seed,
        "mean": a.mean,
        "sigma": a.sigma,
        "expressions": opts.expressions.iter().map(|(n, w)| serde_json::json!({"name": n, "weight": w})).collect::<Vec<_>>(),
        "vertices": mesh.vertex_count(),
        "triangles": mesh.triangle_count(),
        "coefficients": coeffs.len(),
        "albedo_texture": has_texture,
    });
    let what = if a.mean { "mean face".to_string() } else { format!("seed {} at {}σ", a.seed, a.sigma) };
    Ok(Outcome::new(json, format!("wrote {} ({what}, {} vertices)", a.out.display(), mesh.vertex_count())))
}

fn saved(model: &MorphableModel, out: &Path, what: &str) -> CmdResult {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{what}: creating {}", dir.display()))
            .map_err(CliError::failure)?;
    }
    model.save(out).with_context(|| format!("{what}: saving the model")).map_err(CliError::failure)?;
    let mut json = model.info_json();
    json["out"] = out.display().to_string().into();
    Ok(Outcome::new(json, format!("{}\n  written to {}", model.info_text().trim_end(), out.display())))
}

fn import_hifi3d(a: &ImportHifi3dArgs, _ctx: &Ctx) -> CmdResult {
    check_output(&a.out, a.force)?;
    let opts = hifi3d::Hifi3dOptions {
        units: units(&a.units)?,
        keypoints_bary: a.keypoints_bary.clone(),
        ..Default::default()
    };
    let rpb_out = a.rpb.as_ref().map(|_| hifihead_morph::rpb::beside_model(&a.out));
    if let Some(p) = &rpb_out {
        check_output(p, a.force)?;
    }
    let model =
        hifi3d::import(&a.shape, a.albedo.as_deref(), &opts).context("model import-hifi3d").map_err(CliError::usage)?;
    // Read the bases before writing anything, so a bad folder leaves no half import.
    let rpb = match &a.rpb {
        Some(dir) => Some(
            hifihead_morph::import::hifi3d_rpb::import_rpb(dir)
                .context("model import-hifi3d --rpb")
                .map_err(CliError::usage)?,
        ),
        None => None,
    };
    let mut outcome = saved(&model, &a.out, "model import-hifi3d")?;
    if let (Some(rb), Some(p)) = (rpb, rpb_out) {
        rb.save(&p).context("model import-hifi3d: saving the regional bases").map_err(CliError::failure)?;
        outcome.json["regional_bases"] = rb.info_json();
        outcome.json["regional_bases"]["path"] = p.display().to_string().into();
        outcome.text.push_str(&format!("\n  {}\n  written to {}", rb.info_text(), p.display()));
    }
    Ok(outcome)
}

fn build_reflectance(a: &BuildReflectanceArgs, ctx: &Ctx) -> CmdResult {
    use hifihead_morph::rpb;
    let (path, model) = load(a.model.as_ref(), ctx)?;
    let out = a.out.clone().unwrap_or_else(|| rpb::beside_model(&path));
    check_output(&out, a.force)?;
    let labels = model.regions.uv.as_ref().ok_or_else(|| {
        CliError::usage(anyhow::anyhow!("model build-reflectance: {} has no UV texture regions", path.display()))
    })?;
    let t0 = std::time::Instant::now();
    let bases = match &a.dataset {
        Some(dir) => {
            if labels.size != 512 {
                return Err(CliError::usage(anyhow::anyhow!(
                    "model build-reflectance: the dataset's maps are 512² and 2048², but {}'s UV regions are {}²",
                    path.display(),
                    labels.size
                )));
            }
            let names = rpb::dataset_names(dir).context("model build-reflectance").map_err(CliError::usage)?;
            if names.len() < 2 {
                return Err(CliError::usage(anyhow::anyhow!(
                    "model build-reflectance: {} holds {} sample(s); a PCA needs at least 2",
                    dir.display(),
                    names.len()
                )));
            }
            let supports = rpb::supports_from_labels(labels, 2048, a.feather, None)
                .context("model build-reflectance")
                .map_err(CliError::failure)?;
            let opts = rpb::RpbBuildOptions {
                max_components: a.components,
                description: format!("regional pyramid bases from {} samples in {}", names.len(), dir.display()),
                ..Default::default()
            };
            let total = names.len();
            rpb::build_regional(
                &supports,
                total,
                |i| rpb::read_dataset_triplet(dir, &names[i], 512, 2048, opts.encoding),
                &opts,
                |i| {
                    if (i + 1) % 10 == 0 || i + 1 == total {
                        eprintln!("model build-reflectance: read {}/{total} samples", i + 1);
                    }
                },
            )
            .map_err(|e| match e {
                hifihead_morph::MorphError::Import { .. } | hifihead_morph::MorphError::Io { .. } => {
                    CliError::usage(anyhow::Error::new(e).context("model build-reflectance"))
                }
                e => CliError::failure(anyhow::Error::new(e).context("model build-reflectance")),
            })?
        }
        None => {
            let store = hifihead_assets::AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
            let anny = store.anny_data().context("model build-reflectance: assets").map_err(CliError::failure)?;
            let tpl = hifihead_builder::HeadTemplate::load(&anny)
                .context("model build-reflectance: MakeHuman template")
                .map_err(CliError::failure)?;
            let mut opts = hifihead_builder::reflectance::ReflectanceOptions::for_model(&model);
            opts.components = a.components;
            opts.feather_px = a.feather;
            hifihead_builder::build_default_reflectance(&tpl, &model, &opts, |done, total| {
                if done % 10 == 0 || done == total {
                    eprintln!("model build-reflectance: sample {done}/{total}");
                }
            })
            .context("model build-reflectance")
            .map_err(CliError::failure)?
        }
    };
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("model build-reflectance: creating {}", dir.display()))
            .map_err(CliError::failure)?;
    }
    bases.save(&out).context("model build-reflectance: saving").map_err(CliError::failure)?;
    let mut json = bases.info_json();
    json["out"] = out.display().to_string().into();
    json["model"] = path.display().to_string().into();
    json["seconds"] = t0.elapsed().as_secs_f64().into();
    Ok(Outcome::new(json, format!("{}\n  written to {}", bases.info_text(), out.display())))
}

fn import_bfm(a: &ImportBfmArgs, _ctx: &Ctx) -> CmdResult {
    check_output(&a.out, a.force)?;
    let model = bfm::import(&a.mat, Some(units(&a.units)?)).context("model import-bfm").map_err(CliError::usage)?;
    saved(&model, &a.out, "model import-bfm")
}

// The arms below belong to the default-model builder: each calls one library
// function of hifihead-builder.

fn build_default(a: &BuildDefaultArgs, ctx: &Ctx) -> CmdResult {
    let store = hifihead_assets::AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
    let (path, model, cached) = hifihead_builder::build_default_cached(&store, a.out.as_deref(), a.seed, a.quick)
        .context("model build-default")
        .map_err(CliError::failure)?;
    let mut json = model.info_json();
    json["out"] = path.display().to_string().into();
    json["cached"] = cached.into();
    let how = if cached { "already built" } else { "built" };
    Ok(Outcome::new(json, format!("{}\n  {how}: {}", model.info_text().trim_end(), path.display())))
}

fn build(a: &BuildArgs, ctx: &Ctx) -> CmdResult {
    check_output(&a.out, a.force)?;
    let dir = if a.register {
        let (_, model) = load(a.model.as_ref(), ctx)?;
        let store = hifihead_assets::AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
        let (det, sp) = hifihead_builder::register::open_networks(&store)
            .context("model build --register")
            .map_err(CliError::failure)?;
        let reg_dir = PathBuf::from(format!("{}.registered", a.out.display()));
        check_output(&reg_dir, a.force)?;
        hifihead_builder::register::register_folder(
            &model,
            &a.meshes,
            Some((&det, &sp)),
            &Default::default(),
            Some(&reg_dir),
        )
        .context("model build --register")
        .map_err(build_error_any)?;
        reg_dir
    } else {
        a.meshes.clone()
    };
    let model =
        hifihead_builder::build_from_meshes(&dir, a.augment, 0).context("model build").map_err(CliError::usage)?;
    saved(&model, &a.out, "model build")
}

/// [`build_error`] through an `anyhow` context.
fn build_error_any(e: anyhow::Error) -> CliError {
    match e.downcast::<hifihead_builder::BuildError>() {
        Ok(b) => build_error(b),
        Err(e) => CliError::failure(e),
    }
}

fn eval_capacity(a: &EvalCapacityArgs, ctx: &Ctx) -> CmdResult {
    let (path, model) = load(a.model.as_ref(), ctx)?;
    let store = hifihead_assets::AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
    if let Some(dir) = &a.meshes {
        let (det, sp) = hifihead_builder::register::open_networks(&store)
            .context("model eval-capacity --meshes")
            .map_err(CliError::failure)?;
        let regs =
            hifihead_builder::register::register_folder(&model, dir, Some((&det, &sp)), &Default::default(), None)
                .context("model eval-capacity --meshes")
                .map_err(build_error_any)?;
        let input: Vec<(String, Vec<[f32; 3]>, f64)> = regs
            .into_iter()
            .map(|(n, r)| {
                let f = r.report.regions.get("face").map_or(f64::NAN, |x| x.mean_mm);
                (n, r.head_vertices, f)
            })
            .collect();
        let r = hifihead_builder::capacity::eval_scans(&model, &input)
            .context("model eval-capacity --meshes")
            .map_err(CliError::failure)?;
        let mut json = serde_json::to_value(&r).context("model eval-capacity: JSON").map_err(CliError::failure)?;
        json["model"] = path.display().to_string().into();
        return Ok(Outcome::new(json, r.table()));
    }
    let anny = store.anny_data().context("model eval-capacity: anny assets").map_err(CliError::failure)?;
    let r = hifihead_builder::capacity::run(&model, &anny, a.plot.as_deref())
        .context("model eval-capacity")
        .map_err(CliError::failure)?;
    let mut json = serde_json::to_value(&r).context("model eval-capacity: JSON").map_err(CliError::failure)?;
    json["model"] = path.display().to_string().into();
    Ok(Outcome::new(json, r.table()))
}

/// Exit 2 for an unreadable input (the landmark file, the model), 1 otherwise.
fn build_error(e: hifihead_builder::BuildError) -> CliError {
    use hifihead_builder::BuildError as E;
    match e {
        E::Mesh { .. } | E::Meshes { .. } | E::Io { .. } | E::Model(_) => CliError::usage(e),
        _ => CliError::failure(e),
    }
}

fn register(a: &RegisterArgs, ctx: &Ctx) -> CmdResult {
    use hifihead_builder::register::{self as reg, LandmarkSource, RegisterOptions};
    check_output(&a.out, a.force)?;
    for p in a.report.iter().chain(&a.picture) {
        check_output(p, a.force)?;
    }
    hifihead_export::MeshFormat::from_path(&a.out).map_err(CliError::usage)?;
    let scan = hifihead_export::read_mesh(&a.scan)
        .with_context(|| format!("model register: reading {}", a.scan.display()))
        .map_err(CliError::usage)?;
    let (path, model) = load(a.model.as_ref(), ctx)?;
    let landmarks = if a.landmarks == "auto" {
        LandmarkSource::Auto
    } else {
        LandmarkSource::Points(reg::read_landmarks(Path::new(&a.landmarks)).map_err(build_error)?)
    };
    let nets = if matches!(landmarks, LandmarkSource::Auto) {
        let store = hifihead_assets::AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
        Some(reg::open_networks(&store).context("model register").map_err(CliError::failure)?)
    } else {
        None
    };
    let opts = RegisterOptions {
        frame: hifihead_geometry::orient::MeshFrameOptions { unit: a.unit, up: a.up, forward: a.forward },
        landmarks,
        ..Default::default()
    };
    let r = reg::register_scan(&model, &scan, nets.as_ref().map(|(d, p)| (d, p)), &opts)
        .with_context(|| format!("model register: {}", a.scan.display()))
        .map_err(build_error_any)?;
    hifihead_export::write_mesh(&a.out, &r.mesh(&model))
        .context("model register: writing the mesh")
        .map_err(CliError::failure)?;
    let mut json = serde_json::to_value(&r.report).context("model register: JSON").map_err(CliError::failure)?;
    json["scan"] = a.scan.display().to_string().into();
    json["out"] = a.out.display().to_string().into();
    json["model"] = path.display().to_string().into();
    json["landmarks3d"] = serde_json::to_value(&r.landmarks).unwrap_or_default();
    if let Some(p) = &a.report {
        let text = serde_json::to_string_pretty(&json).context("model register: JSON").map_err(CliError::failure)?;
        std::fs::write(p, text).with_context(|| format!("writing {}", p.display())).map_err(CliError::failure)?;
    }
    if let Some(p) = &a.picture {
        let img = reg::picture(&model, &r, 2.0).context("model register: picture").map_err(CliError::failure)?;
        hifihead_core::io::write_srgb(p, &img).context("model register: picture").map_err(CliError::failure)?;
    }
    let face = r.report.regions.get("face").map(|f| f.mean_mm).unwrap_or(f64::NAN);
    let text = format!(
        "registered {} ({} vertices) -> {} ({} vertices): face residual {:.3} mm, landmarks {:.2} mm, {} NICP iterations, {:.1} s",
        a.scan.display(),
        r.report.scan_vertices,
        a.out.display(),
        r.vertices.len(),
        face,
        r.report.landmark_residual_mean_mm,
        r.report.nicp_iterations,
        r.report.timings_s.get("total").copied().unwrap_or(0.0)
    );
    Ok(Outcome::new(json, text))
}
