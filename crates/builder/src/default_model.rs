//! The default model: built on the user's machine from the CC0 MakeHuman assets
//! (DESIGN §5) with the same construction code as `model build --meshes`.
//!
//! Steps: head extraction from hm08 ([`crate::makehuman::extract_head`]), one
//! Catmull–Clark subdivision as a sparse operator `S` ([`crate::subdivide`]), the
//! face-first UV layout ([`crate::uv_layout`]), a seeded population of source identities
//! ([`crate::population`]), the §5.3 augmentation ([`crate::augment`]) and
//! Algorithm 1 ([`hifihead_morph::pca::algorithm1`]) on the coarse head, the basis mapped
//! through `S`; then the plain (non-augmented) basis, region masks, the 52 ARKit
//! blendshapes, accessory anchors, a procedural albedo basis and a landmark embedding.
//!
//! The build is deterministic: a fixed thread pool ([`BUILD_THREADS`]) and no timings
//! in the file, so the saved bytes are a function of the assets, the
//! [`BuildOptions`] and the code; [`BUILDER_VERSION`] names the code in the cache key
//! ([`crate::cache`]) and a test ties it to the bytes of the quick build.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use hifihead_core::TriMesh;
use hifihead_morph::model::region;
use hifihead_morph::{
    Accessories, AccessoryMesh, Expression, Eyeball, ModelSource, MorphableModel, RegionMasks, VertexMask,
    ARKIT_BLENDSHAPES,
};

use crate::bases::{map_basis, population_bases, to_f32_positions};
use crate::population::load_local_target;
use crate::template::{HeadTemplate, ANNY_PACKAGE, NECK_BAND_DM};
use crate::{BuildError, BuildOptions, Result};

/// Version of the default-model construction code, part of the cache key
/// ([`crate::cache::default_model_key`]) and of the model metadata. Bump it whenever
/// the builder's output changes; `tests/default_model.rs` holds the sha256 of the
/// quick build's bytes for this version and fails until both are bumped together.
pub const BUILDER_VERSION: u32 = 7;

/// Threads of the build's own pool: fixed, so that the parallel reductions split
/// the same way on every machine and the file is byte-identical for a seed
/// (on CPUs with the same SIMD level).
pub const BUILD_THREADS: usize = 2;

/// Builds the default model from the anny data folder (deterministic per seed).
pub fn build_default_model(anny_root: &Path, opts: &BuildOptions) -> Result<MorphableModel> {
    match rayon::ThreadPoolBuilder::new().num_threads(BUILD_THREADS).build() {
        Ok(pool) => pool.install(|| build_default_model_inner(anny_root, opts)),
        Err(_) => build_default_model_inner(anny_root, opts),
    }
}

fn build_default_model_inner(anny_root: &Path, opts: &BuildOptions) -> Result<MorphableModel> {
    let t0 = Instant::now();
    tracing::info!("default model: loading MakeHuman assets from {}", anny_root.display());
    let tpl = HeadTemplate::load(anny_root)?;
    let nc = tpl.coarse_count();
    let nf = tpl.fine_count();
    tracing::info!(
        "default model: head {} coarse vertices, {} quads -> {} fine vertices; {} targets, {} modifiers",
        nc,
        tpl.head.quads.len(),
        nf,
        tpl.generator.target_count(),
        tpl.generator.modifier_count()
    );
    // Source population.
    use rayon::prelude::*;
    let pop: Vec<(Vec<f64>, Vec<[f64; 3]>)> =
        (0..opts.identities as u64).into_par_iter().map(|i| tpl.identity(opts.seed, i)).collect();
    let identities: Vec<Vec<f64>> = pop.iter().map(|p| p.0.clone()).collect();
    let nh = pop.first().map_or(0, |p| p.1.len());
    let mut helper_mean = vec![[0.0f64; 3]; nh];
    for (_, h) in &pop {
        for (m, p) in helper_mean.iter_mut().zip(h) {
            for a in 0..3 {
                m[a] += p[a] / pop.len() as f64;
            }
        }
    }
    tracing::info!("default model: {} source identities ({:.1} s)", identities.len(), t0.elapsed().as_secs_f64());
    let masks = tpl.replacement_masks();
    let bases = population_bases(&identities, &tpl.head.mirror, Some(&masks), opts.variants, &opts.algorithm1)?;
    tracing::info!(
        "default model: {} augmented components, {} plain ({:.1} s)",
        bases.basis.ncols(),
        bases.plain_basis.ncols(),
        t0.elapsed().as_secs_f64()
    );
    let sub = |c: &[f64]| tpl.subdivide_flat(c);
    let shape = map_basis(&bases.basis, &bases.sigma, 3 * nf, &sub)?;
    let shape_plain = map_basis(&bases.plain_basis, &bases.plain_sigma, 3 * nf, &sub)?;
    let mean_fine = tpl.subdivide_flat(&bases.mean);
    let mean = to_f32_positions(&mean_fine);

    let source = ModelSource::MakeHumanSynthetic {
        package: ANNY_PACKAGE.into(),
        identities: opts.identities as u32,
        seed: opts.seed,
        augmented: true,
    };
    let mut model = MorphableModel::new(
        if opts.quick { "hifihead-default-quick" } else { "hifihead-default" },
        source,
        mean.clone(),
        Vec::new(),
    );
    model.topology = tpl.topology();
    model.shape = shape;
    model.shape_plain = Some(shape_plain);

    // Region masks.
    let mut vertex_masks = Vec::new();
    for (name, w) in [(region::NOSE, &masks.nose), (region::MOUTH, &masks.mouth), (region::EYES, &masks.eyes)] {
        let fine: Vec<f32> = tpl
            .subdivision
            .op
            .apply3(&w.iter().map(|&v| [v, 0.0, 0.0]).collect::<Vec<_>>())
            .iter()
            .map(|p| p[0] as f32)
            .collect();
        vertex_masks.push(VertexMask { name: name.into(), weights: fine });
    }
    vertex_masks.extend(crate::albedo::completion_masks(&tpl, &mean)?);
    model.regions = RegionMasks { vertex: vertex_masks, uv: None };

    // Expressions: the 52 ARKit face units, subdivided through S.
    let local: HashMap<u32, u32> = tpl.head.local_index();
    for name in ARKIT_BLENDSHAPES {
        let p = tpl.paths.faceunits().join(format!("{name}.target"));
        let t = load_local_target(&p, tpl.base.positions.len(), &local)?;
        let mut coarse = vec![0.0f64; 3 * nc];
        for (&i, d) in t.indices.iter().zip(&t.offsets) {
            coarse[3 * i as usize..3 * i as usize + 3].copy_from_slice(d);
        }
        let fine = to_f32_positions(&tpl.subdivide_flat(&coarse));
        model.expressions.push(Expression::from_dense(name, &fine, 1e-7));
    }

    // Accessories (population-mean helper geometry).
    let mut acc = Accessories::default();
    for (name, range, quads) in &tpl.helpers {
        let off = nc;
        let pts: Vec<[f64; 3]> = helper_mean[range.start - off..range.end - off].to_vec();
        let positions: Vec<[f32; 3]> = pts.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect();
        let tris: Vec<[u32; 3]> = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
        if name.starts_with("eye_") {
            let mut c = [0.0f64; 3];
            for p in &pts {
                for a in 0..3 {
                    c[a] += p[a] / pts.len() as f64;
                }
            }
            let r = pts
                .iter()
                .map(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt())
                .sum::<f64>()
                / pts.len() as f64;
            let eb = Eyeball { centre: [c[0] as f32, c[1] as f32, c[2] as f32], radius: r as f32 };
            if name == "eye_left" {
                acc.left_eye = Some(eb);
            } else {
                acc.right_eye = Some(eb);
            }
        }
        let mut mesh = TriMesh::new(positions, tris);
        mesh.compute_normals();
        acc.meshes.push(AccessoryMesh { name: name.clone(), mesh });
    }
    model.accessories = acc;

    // Albedo and UV texture regions.
    let (albedo, uv_regions) = crate::albedo::build_albedo(&tpl, &mean, &model.regions, opts)?;
    model.albedo = Some(albedo);
    model.regions.uv = Some(uv_regions);

    // Landmarks.
    model.landmarks = crate::embedding::hand_picked(&tpl, &mean, &model.regions)?;

    model.metadata = serde_json::json!({
        "builder": "hifihead default model",
        "builder_version": BUILDER_VERSION,
        "quick": opts.quick,
        "seed": opts.seed,
        "units": "metres",
        "frame": "+Y up, +Z out of the face, +X subject's left; origin at the template head centroid (x = 0)",
        "origin_makehuman_dm": tpl.origin_dm,
        "coarse_vertices": nc,
        "fine_vertices": nf,
        "neck_band_dm": NECK_BAND_DM,
        "identities": opts.identities,
        "population": "see hifihead_builder::population docs: gender, age 25-65 y, muscle, weight, ethnicity Dirichlet(1,1,1); face modifiers N(0,0.2)",
        "modifiers": tpl.generator.modifier_count(),
        "targets": tpl.generator.target_count(),
        "shape_components": model.shape.components(),
        "plain_components": model.shape_plain.as_ref().map_or(0, |b| b.components()),
        "construction": bases.stats,
        "albedo": "synthetic: procedural two-chromophore skin population, PCA",
    });
    model.validate()?;
    tracing::info!("default model built in {:.1} s", t0.elapsed().as_secs_f64());
    Ok(model)
}

/// Population seed of the skin albedos the embedding's heads are rendered with: apart
/// from the albedo basis' population (the build seed) and from the synthetic
/// subjects' (`hifihead-synth`: 2³² + seed).
const EMBEDDING_ALBEDO_SEED: u64 = 1 << 33;

/// `count` seeded draws of the procedural skin generator in `model`'s UV layout, at
/// the size of its albedo basis (512² without one).
pub fn procedural_albedos(
    model: &MorphableModel,
    store: &hifihead_assets::AssetStore,
    count: usize,
) -> Result<Vec<hifihead_core::Image<f32>>> {
    let anny = store
        .anny_data()
        .map_err(|source| BuildError::Assets { what: "landmark embedding", source: Box::new(source) })?;
    let tpl = HeadTemplate::load(&anny)?;
    let size = model.albedo.as_ref().map_or(512, |a| a.size as usize);
    let generator = crate::albedo::ProceduralAlbedo::new(&tpl, &model.mean, &model.regions, size)?;
    // Types I–V in turn (melanin jittered ±15 %): dlib's predictor places the lips of
    // the synthetic type VI heads poorly, and the vote then moved the inner-lip
    // landmarks onto the upper lip (builder version 7's first build: `jawOpen` opened
    // them 0.3 mm on a 2σ head; `crates/rig/tests/default_model.rs`).
    Ok((0..count as u64)
        .map(|k| {
            let jitter = 0.85 + 0.3 * ((k as f32 * 0.618_034) % 1.0);
            let m = crate::albedo::FITZPATRICK_MELANIN[(k % 5) as usize] * jitter;
            generator.sample(EMBEDDING_ALBEDO_SEED, k, Some(m))
        })
        .collect())
}

/// Replaces the hand-picked landmark embedding of a full build by the one found
/// automatically ([`crate::embedding_auto::detect_embedding`]: rendered heads, the
/// dlib detector and 68-point predictor, back-projection and a vote), and records its
/// summary under `metadata.landmarks` (without timings, so the file stays
/// byte-identical). The hand-picked embedding still seeds the fallback boxes.
/// Quick builds keep the hand-picked embedding.
pub fn use_detected_landmarks(model: &mut MorphableModel, store: &hifihead_assets::AssetStore) -> Result<()> {
    use hifihead_assets::DlibModel;
    let file = |m| {
        store
            .dlib_model(m)
            .map_err(|source| BuildError::Assets { what: "landmark embedding", source: Box::new(source) })
    };
    let det = hifihead_face::detect::FaceDetector::open(file(DlibModel::FaceDetector)?)
        .map_err(|source| BuildError::Face { what: "opening the face detector", source: Box::new(source) })?;
    let sp = hifihead_face::shape::ShapePredictor::open(file(DlibModel::Landmarks68)?)
        .map_err(|source| BuildError::Face { what: "opening the 68-point predictor", source: Box::new(source) })?;
    let mut opts = crate::embedding_auto::AutoEmbeddingOptions::default();
    opts.albedos = procedural_albedos(model, store, opts.identities + 1)?;
    tracing::info!("default model: finding the 68-landmark embedding on rendered heads");
    let (emb, rep) = crate::embedding_auto::detect_embedding(model, &det, &sp, &opts)?;
    model.landmarks = emb;
    let mut summary = rep.summary_json();
    if let Some(o) = summary.as_object_mut() {
        o.remove("seconds");
    }
    if let Some(meta) = model.metadata.as_object_mut() {
        meta.insert("landmarks".into(), summary);
    }
    Ok(())
}
