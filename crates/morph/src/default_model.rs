//! The default model: built on the user's machine from the CC0 MakeHuman assets
//! (DESIGN §5) with the same construction code as `model build --meshes`.
//!
//! Steps: head extraction from hm08 ([`crate::makehuman::extract_head`]), one
//! Catmull–Clark subdivision as a sparse operator `S` ([`crate::subdivide`]), UV
//! islands re-packed into the square, a seeded population of source identities
//! ([`crate::population`]), the §5.3 augmentation ([`crate::augment`]) and
//! Algorithm 1 ([`crate::pca::algorithm1`]) on the coarse head, the basis mapped
//! through `S`; then the plain (non-augmented) basis, region masks, the 52 ARKit
//! blendshapes, accessory anchors, a procedural albedo basis and a landmark embedding.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use faer::Mat;
use hifihead_core::TriMesh;

use crate::augment::{mirror_flat, soften_mask, Augmenter, ReplacementMasks};
use crate::makehuman::{
    extract_head, pack_islands, read_base_obj, read_label_map, read_mirror, AnnyPaths, BaseMesh, CoarseHead,
};
use crate::model::region;
use crate::pca::{algorithm1, pca_columns, Algorithm1Params, Dataset};
use crate::population::{load_local_target, SourceGenerator, DM_TO_M};
use crate::subdivide::{catmull_clark, Subdivision};
use crate::{
    Accessories, AccessoryMesh, Expression, Eyeball, ModelSource, MorphError, MorphableModel, RegionMasks, Result,
    ShapeBasis, Topology, VertexMask, ARKIT_BLENDSHAPES,
};

/// Version of the default-model construction; part of the cache file name.
pub const DEFAULT_MODEL_VERSION: u32 = 4;

/// Width, in coarse edge-rings, of the soft border of the nose/mouth/eye replacement masks.
pub const REPLACEMENT_BLEND_RINGS: usize = 6;
/// The pinned asset package.
pub const ANNY_PACKAGE: &str = "anny==0.6.2";
/// How far the neck band reaches below the `head` label (decimetres).
pub const NECK_BAND_DM: f64 = 0.4;
/// Helper groups carried along with the head (accessory anchors).
pub const HELPERS: [(&str, &str); 6] = [
    ("helper-l-eye", "eye_left"),
    ("helper-r-eye", "eye_right"),
    ("helper-upper-teeth", "teeth_upper"),
    ("helper-lower-teeth", "teeth_lower"),
    ("helper-tongue", "tongue"),
    ("helper-hair", "scalp"),
];

/// Options of the default build.
#[derive(Clone, Debug)]
pub struct BuildOptions {
    pub seed: u64,
    pub quick: bool,
    /// Source identities (paper: 200).
    pub identities: usize,
    /// Augmented variants per identity, mirrors included (512 → 102,400 models).
    pub variants: usize,
    pub algorithm1: Algorithm1Params,
    /// Albedo map side and population size.
    pub albedo_size: u32,
    pub albedo_samples: usize,
}

impl BuildOptions {
    /// The full build of DESIGN §5.
    pub fn full(seed: u64) -> Self {
        BuildOptions {
            seed,
            quick: false,
            identities: 200,
            variants: 512,
            algorithm1: Algorithm1Params { seed, ..Default::default() },
            albedo_size: 512,
            albedo_samples: 64,
        }
    }
    /// A small build for tests (seconds): 30 identities, 1,200 models, 64² albedo.
    pub fn quick(seed: u64) -> Self {
        BuildOptions {
            seed,
            quick: true,
            identities: 30,
            variants: 40,
            algorithm1: Algorithm1Params {
                n: 200,
                m: 10,
                max_working: 120,
                working_samples: 150,
                max_outer: Some(3),
                seed,
                ..Default::default()
            },
            albedo_size: 64,
            albedo_samples: 20,
        }
    }
}

/// Everything derived from the assets that does not depend on the seed.
#[derive(Debug)]
pub struct HeadTemplate {
    pub paths: AnnyPaths,
    pub base: BaseMesh,
    pub head: CoarseHead,
    pub subdivision: Subdivision,
    /// Fine UVs, packed into the square, glTF orientation (v = 0 at the top).
    pub uvs: Vec<[f32; 2]>,
    /// The same UV corners in the hm08 atlas (OBJ orientation), for texture look-ups.
    pub atlas_uvs: Vec<[f64; 2]>,
    pub generator: SourceGenerator,
    /// Helper name and its range in the generator's vertex list.
    pub helpers: Vec<(String, std::ops::Range<usize>, Vec<[u32; 4]>)>,
    /// Head-frame origin (decimetres, MakeHuman frame).
    pub origin_dm: [f64; 3],
    /// Whether fine triangles had to be flipped to face outwards.
    pub flipped: bool,
}

impl HeadTemplate {
    /// Number of coarse head vertices.
    pub fn coarse_count(&self) -> usize {
        self.head.vertices.len()
    }
    /// Number of fine (model) vertices.
    pub fn fine_count(&self) -> usize {
        self.subdivision.op.rows
    }

    /// Loads and prepares the template from the anny data folder.
    pub fn load(anny_root: &Path) -> Result<Self> {
        let paths = AnnyPaths::new(anny_root);
        let base = read_base_obj(&paths.base_obj())?;
        let (mirror, side) = read_mirror(&paths.mirror(), base.positions.len())?;
        let labels = read_label_map(&paths.label_map(), &paths.label_yaml())?;
        let head = extract_head(&base, &labels, &mirror, &side, NECK_BAND_DM)?;
        // Origin: centroid of the template head, on the mid-sagittal plane.
        let pos = head.gather(&base.positions);
        let mut origin_dm = [0.0; 3];
        for p in &pos {
            for a in 0..3 {
                origin_dm[a] += p[a] / pos.len() as f64;
            }
        }
        origin_dm[0] = 0.0;
        let mut subdivision = catmull_clark(head.vertices.len(), &head.quads, &base.uvs, &head.quad_uvs);
        // Orientation: triangles must face outwards (+Z at the nose tip).
        let fine = subdivision.op.apply3(&pos);
        let tri = subdivision.triangles();
        let mut flux = 0.0;
        for t in &tri {
            let (a, b, c) = (fine[t[0] as usize], fine[t[1] as usize], fine[t[2] as usize]);
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
            let centre = [
                (a[0] + b[0] + c[0]) / 3.0 - origin_dm[0],
                (a[1] + b[1] + c[1]) / 3.0 - origin_dm[1],
                (a[2] + b[2] + c[2]) / 3.0 - origin_dm[2],
            ];
            flux += n[0] * centre[0] + n[1] * centre[1] + n[2] * centre[2];
        }
        let flipped = flux < 0.0;
        if flipped {
            for q in &mut subdivision.quads {
                q.swap(1, 3);
            }
            for q in &mut subdivision.quad_uvs {
                q.swap(1, 3);
            }
        }
        let polys: Vec<Vec<u32>> = subdivision.quad_uvs.iter().map(|q| q.to_vec()).collect();
        let packing = pack_islands(&subdivision.uvs, &polys, 0.01, 0.01);
        let atlas_uvs = subdivision.uvs.clone();
        let uvs = atlas_uvs
            .iter()
            .enumerate()
            .map(|(i, &uv)| {
                let p = packing.map(i, uv);
                [p[0] as f32, (1.0 - p[1]) as f32]
            })
            .collect();
        // Generator vertices: head then helpers.
        let mut verts = head.vertices.clone();
        let mut helpers = Vec::new();
        for (group, name) in HELPERS {
            let gv = base.group_vertices(group);
            let start = verts.len();
            let local: HashMap<u32, u32> = gv.iter().enumerate().map(|(i, &g)| (g, i as u32)).collect();
            let gi = base.group_index(group);
            let quads: Vec<[u32; 4]> = base
                .faces
                .iter()
                .filter(|f| Some(f.group) == gi && f.v.len() == 4)
                .map(|f| [local[&f.v[0]], local[&f.v[1]], local[&f.v[2]], local[&f.v[3]]])
                .collect();
            verts.extend(gv);
            helpers.push((name.to_string(), start..verts.len(), quads));
        }
        let generator = SourceGenerator::load(&paths, &base.positions, &verts, head.vertices.len(), origin_dm)?;
        Ok(HeadTemplate { paths, base, head, subdivision, uvs, atlas_uvs, generator, helpers, origin_dm, flipped })
    }

    /// Fine triangles and UV triangles (outward-facing).
    pub fn topology(&self) -> Topology {
        Topology {
            triangles: self.subdivision.triangles(),
            uvs: self.uvs.clone(),
            uv_triangles: self.subdivision.uv_triangles(),
        }
    }

    /// Identity `index` of population `seed`: the coarse head (flat, metres) and the
    /// helper positions.
    pub fn identity(&self, seed: u64, index: u64) -> (Vec<f64>, Vec<[f64; 3]>) {
        let p = self.generator.sample_params(seed, index);
        let x = self.generator.shape(&p);
        let n = self.coarse_count();
        let flat = x[..n].iter().flat_map(|p| p.iter().copied()).collect();
        (flat, x[n..].to_vec())
    }

    /// Subdivides a flat coarse vector (positions or offsets) to the fine mesh.
    pub fn subdivide_flat(&self, coarse: &[f64]) -> Vec<f64> {
        self.subdivision.op.apply_flat(coarse)
    }

    /// Coarse vertex neighbours (through quad edges).
    pub fn coarse_neighbours(&self) -> Vec<Vec<u32>> {
        let mut nb: Vec<Vec<u32>> = vec![Vec::new(); self.coarse_count()];
        for q in &self.head.quads {
            for i in 0..4 {
                let (a, b) = (q[i], q[(i + 1) % 4]);
                nb[a as usize].push(b);
                nb[b as usize].push(a);
            }
        }
        for l in &mut nb {
            l.sort_unstable();
            l.dedup();
        }
        nb
    }

    /// Smooth replacement masks (nose, mouth, eyes) on the coarse head, from the
    /// support of each family's targets, mirror-symmetrised.
    pub fn replacement_masks(&self) -> ReplacementMasks {
        let nb = self.coarse_neighbours();
        let n = self.coarse_count();
        let mk = |family: &str| {
            let s = self.generator.family_support(family);
            let s = &s[..n];
            let max = s.iter().copied().fold(0.0, f64::max);
            let core: Vec<bool> = (0..n)
                .map(|i| {
                    let m = self.head.mirror[i] as usize;
                    s[i].max(s[m]) > 0.2 * max
                })
                .collect();
            soften_mask(&core, &nb, REPLACEMENT_BLEND_RINGS)
        };
        ReplacementMasks { nose: mk("nose"), mouth: mk("mouth"), eyes: mk("eyes") }
    }
}

struct AugData<'a> {
    aug: Augmenter<'a>,
    dim: usize,
}

impl Dataset for AugData<'_> {
    fn len(&self) -> usize {
        self.aug.count()
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn model(&self, r: usize) -> Vec<f64> {
        self.aug.generate(r)
    }
    fn mirror_of(&self, r: usize) -> usize {
        r ^ 1
    }
}

/// The augmented and plain bases of a population (coarse or any vertex set),
/// with the same code path for the default model and `model build --meshes`.
#[derive(Debug)]
pub struct PopulationBases {
    pub mean: Vec<f64>,
    /// Augmented (Algorithm 1) or plain when augmentation is off.
    pub basis: Mat<f64>,
    pub sigma: Vec<f64>,
    pub plain_mean: Vec<f64>,
    pub plain_basis: Mat<f64>,
    pub plain_sigma: Vec<f64>,
    pub stats: serde_json::Value,
}

/// Builds bases from `identities` (flat, one per identity) with mirror map `mirror`
/// and optional replacement masks (augmentation when `Some`).
pub fn population_bases(
    identities: &[Vec<f64>],
    mirror: &[u32],
    masks: Option<&ReplacementMasks>,
    variants: usize,
    params: &Algorithm1Params,
) -> Result<PopulationBases> {
    let n = identities.len();
    if n < 2 {
        return Err(MorphError::Invalid(format!("need at least 2 identities, got {n}")));
    }
    let d = identities[0].len();
    if identities.iter().any(|x| x.len() != d) {
        return Err(MorphError::Invalid("identities differ in vertex count".into()));
    }
    let data = Mat::from_fn(d, n, |r, c| identities[c][r]);
    let plain = pca_columns(&data, n - 1);
    drop(data);
    let plain_sigma: Vec<f64> = plain.variances.iter().map(|v| v.max(0.0).sqrt()).collect();
    let Some(masks) = masks else {
        return Ok(PopulationBases {
            mean: plain.mean.clone(),
            basis: plain.components.clone(),
            sigma: plain_sigma.clone(),
            plain_mean: plain.mean,
            plain_basis: plain.components,
            plain_sigma,
            stats: serde_json::json!({"augmented": false}),
        });
    };
    // Extent for the translation perturbation.
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in plain.mean.chunks_exact(3) {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let extent = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    let aug = Augmenter { identities, masks, mirror, variants, seed: params.seed, extent };
    let ds = AugData { aug, dim: d };
    let t0 = Instant::now();
    let mut last = Instant::now();
    let res = algorithm1(&ds, identities, params, &mut |o, total| {
        if last.elapsed().as_secs_f64() > 5.0 || o == 0 {
            tracing::info!("Algorithm 1: outer iteration {}/{} ({:.0} s)", o + 1, total, t0.elapsed().as_secs_f64());
            last = Instant::now();
        }
    });
    let stats = serde_json::json!({
        "augmented": true,
        "dataset_models": ds.len(),
        "variants_per_identity": variants,
        "algorithm1": params,
        "run": res.stats,
    });
    Ok(PopulationBases {
        mean: res.mean,
        basis: res.basis,
        sigma: res.sigma,
        plain_mean: plain.mean,
        plain_basis: plain.components,
        plain_sigma,
        stats,
    })
}

/// Maps an orthonormal coarse basis (columns) with σ through a linear map `f`
/// (e.g. subdivision) into a [`ShapeBasis`].
pub fn map_basis(
    basis: &Mat<f64>,
    sigma: &[f64],
    rows: usize,
    f: &(dyn Fn(&[f64]) -> Vec<f64> + Sync),
) -> Result<ShapeBasis> {
    use rayon::prelude::*;
    let comps: Vec<Vec<f32>> = (0..basis.ncols())
        .into_par_iter()
        .map(|c| {
            let col: Vec<f64> = (0..basis.nrows()).map(|r| basis.read(r, c) * sigma[c]).collect();
            f(&col).iter().map(|&v| v as f32).collect()
        })
        .collect();
    let refs: Vec<&[f32]> = comps.iter().map(|c| c.as_slice()).collect();
    ShapeBasis::from_scaled_components(rows, &refs)
}

fn to_f32_positions(flat: &[f64]) -> Vec<[f32; 3]> {
    flat.chunks_exact(3).map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect()
}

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
        "version": DEFAULT_MODEL_VERSION,
        "quick": opts.quick,
        "seed": opts.seed,
        "units": "metres",
        "frame": "+Y up, +Z out of the face, +X subject's left; origin at the template head centroid (x = 0)",
        "origin_makehuman_dm": tpl.origin_dm,
        "coarse_vertices": nc,
        "fine_vertices": nf,
        "neck_band_dm": NECK_BAND_DM,
        "identities": opts.identities,
        "population": "see hifihead_morph::population docs: gender, age 25-65 y, muscle, weight, ethnicity Dirichlet(1,1,1); face modifiers N(0,0.2)",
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

/// Cache path of the default model: `$HIFIHEAD_HOME/models/default-v<version>.safetensors`.
pub fn default_model_path(store: &hifihead_assets::AssetStore) -> PathBuf {
    store.home().join("models").join(format!("default-v{DEFAULT_MODEL_VERSION}.safetensors"))
}

/// Builds the default model into the cache unless it is already there; returns its path.
pub fn ensure_default_model(store: &hifihead_assets::AssetStore) -> Result<PathBuf> {
    let path = default_model_path(store);
    if path.exists() {
        return Ok(path);
    }
    let anny = store.anny_data().map_err(|e| MorphError::Invalid(format!("anny assets unavailable: {e}")))?;
    let mut model = build_default_model(&anny, &BuildOptions::full(0))?;
    use_detected_landmarks(&mut model, store)?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| MorphError::io(dir, e))?;
    }
    crate::default_model::save_model(&model, &path)?;
    Ok(path)
}

/// Replaces the hand-picked landmark embedding of a full build by the one found
/// automatically ([`crate::embedding_auto::detect_embedding`]: rendered heads, the
/// dlib detector and 68-point predictor, back-projection and a vote), and records its
/// summary under `metadata.landmarks` (without timings, so the file stays
/// byte-identical). The hand-picked embedding still seeds the fallback boxes.
/// Quick builds keep the hand-picked embedding.
pub fn use_detected_landmarks(model: &mut MorphableModel, store: &hifihead_assets::AssetStore) -> Result<()> {
    use hifihead_assets::DlibModel;
    let file = |m| store.dlib_model(m).map_err(|e| MorphError::Invalid(format!("landmark embedding: {e}")));
    let face = |e: hifihead_face::FaceError| MorphError::Invalid(format!("landmark embedding: {e}"));
    let det = hifihead_face::detect::FaceDetector::open(file(DlibModel::FaceDetector)?).map_err(face)?;
    let sp = hifihead_face::shape::ShapePredictor::open(file(DlibModel::Landmarks68)?).map_err(face)?;
    tracing::info!("default model: finding the 68-landmark embedding on rendered heads");
    let (emb, rep) = crate::embedding_auto::detect_embedding(model, &det, &sp, &Default::default())?;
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

/// Mirror image of a flat coarse vector (for tests and tools).
pub fn mirror_coarse(tpl: &HeadTemplate, x: &[f64]) -> Vec<f64> {
    mirror_flat(x, &tpl.head.mirror)
}

/// `DM_TO_M` re-exported for tools.
pub const DECIMETRE: f64 = DM_TO_M;

/// Saves a model through the model-file writer.
pub fn save_model(model: &MorphableModel, path: &Path) -> Result<()> {
    model.save(path)
}

/// Mirror map of a (roughly symmetric) mesh in the head frame: vertex `i` ↦ the
/// vertex nearest to `i` reflected through x = 0 (grid-bucketed search).
pub fn mirror_by_reflection(pos: &[[f64; 3]]) -> Vec<u32> {
    let n = pos.len();
    if n == 0 {
        return Vec::new();
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pos {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let ext = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max).max(1e-9);
    let cell = ext / 64.0;
    let key = |p: [f64; 3]| -> (i64, i64, i64) {
        (
            ((p[0] - lo[0]) / cell).floor() as i64,
            ((p[1] - lo[1]) / cell).floor() as i64,
            ((p[2] - lo[2]) / cell).floor() as i64,
        )
    };
    let mut grid: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
    for (i, p) in pos.iter().enumerate() {
        grid.entry(key(*p)).or_default().push(i as u32);
    }
    pos.iter()
        .enumerate()
        .map(|(i, p)| {
            let q = [-p[0], p[1], p[2]];
            let k = key(q);
            let mut best = (f64::INFINITY, i as u32);
            for r in 0..64i64 {
                for dx in -r..=r {
                    for dy in -r..=r {
                        for dz in -r..=r {
                            if dx.abs().max(dy.abs()).max(dz.abs()) != r {
                                continue;
                            }
                            if let Some(list) = grid.get(&(k.0 + dx, k.1 + dy, k.2 + dz)) {
                                for &j in list {
                                    let s = pos[j as usize];
                                    let d = (s[0] - q[0]).powi(2) + (s[1] - q[1]).powi(2) + (s[2] - q[2]).powi(2);
                                    if d < best.0 {
                                        best = (d, j);
                                    }
                                }
                            }
                        }
                    }
                }
                // Anything in ring r+1 is at least r·cell away.
                if best.0.is_finite() && best.0.sqrt() <= r as f64 * cell {
                    break;
                }
            }
            best.1
        })
        .collect()
}

/// Geometric replacement masks for a mesh without MakeHuman targets: spheres around
/// the nose tip (front-most vertex near x = 0) and at typical offsets from it for
/// the mouth and the eyes, scaled by the head height, with smooth falloff.
pub fn geometric_masks(mean: &[[f64; 3]]) -> ReplacementMasks {
    let tip = mean
        .iter()
        .enumerate()
        .filter(|(_, p)| p[0].abs() < 0.01)
        .max_by(|a, b| a.1[2].partial_cmp(&b.1[2]).unwrap_or(std::cmp::Ordering::Equal))
        .map_or([0.0; 3], |(_, p)| *p);
    let miny = mean.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    let maxy = mean.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
    let s = ((maxy - miny) / 0.3).clamp(0.2, 5.0);
    let ball = |centres: &[[f64; 3]], r: f64| -> Vec<f64> {
        mean.iter()
            .map(|p| {
                let d = centres
                    .iter()
                    .map(|c| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt())
                    .fold(f64::INFINITY, f64::min);
                let t = (1.5 - d / (r * s)).clamp(0.0, 1.0);
                t * t * (3.0 - 2.0 * t)
            })
            .collect()
    };
    let nose = ball(&[[0.0, tip[1] + 0.005 * s, tip[2] - 0.012 * s]], 0.018);
    let mouth = ball(&[[0.0, tip[1] - 0.035 * s, tip[2] - 0.02 * s]], 0.02);
    let eyes = ball(
        &[[0.032 * s, tip[1] + 0.035 * s, tip[2] - 0.03 * s], [-0.032 * s, tip[1] + 0.035 * s, tip[2] - 0.03 * s]],
        0.017,
    );
    ReplacementMasks { nose, mouth, eyes }
}

/// Builds a model from a folder of registered meshes (OBJ/PLY/GLB with one
/// topology, head frame of DESIGN §3; units detected from the size: extents over
/// 50 are millimetres, over 5 centimetres, over 1.5 decimetres, else metres), with
/// the same bases code as the default model (`augment` = the §5.3 augmentation
/// with geometric region masks and a reflection mirror map).
pub fn build_from_meshes(dir: &Path, augment: bool, seed: u64) -> Result<MorphableModel> {
    build_from_meshes_with(dir, augment, &Algorithm1Params { seed, ..Default::default() }, None)
}

/// [`build_from_meshes`] with explicit Algorithm 1 parameters and variants per mesh
/// (default: enough for over 100,000 augmented models).
pub fn build_from_meshes_with(
    dir: &Path,
    augment: bool,
    params: &Algorithm1Params,
    variants: Option<usize>,
) -> Result<MorphableModel> {
    let seed = params.seed;
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| MorphError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            matches!(
                p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref(),
                Some("obj" | "ply" | "glb" | "gltf")
            )
        })
        .collect();
    files.sort();
    if files.len() < 2 {
        return Err(MorphError::import(dir, format!("need at least 2 meshes, found {}", files.len())));
    }
    let mut meshes = Vec::new();
    for f in &files {
        meshes.push(hifihead_export::read_mesh(f).map_err(|e| MorphError::import(f, e))?);
    }
    let first = &meshes[0];
    for (m, f) in meshes.iter().zip(&files) {
        if m.positions.len() != first.positions.len() || m.triangles != first.triangles {
            return Err(MorphError::import(f, "topology differs from the first mesh"));
        }
    }
    let (lo, hi) = first.bounds().ok_or_else(|| MorphError::import(&files[0], "empty mesh"))?;
    let extent = (0..3).map(|a| hi[a] - lo[a]).fold(0.0f32, f32::max) as f64;
    let unit = if extent > 50.0 {
        1e-3
    } else if extent > 5.0 {
        1e-2
    } else if extent > 1.5 {
        0.1
    } else {
        1.0
    };
    let reference: Vec<[f64; 3]> =
        first.positions.iter().map(|p| [p[0] as f64 * unit, p[1] as f64 * unit, p[2] as f64 * unit]).collect();
    let n = reference.len();
    let identities: Vec<Vec<f64>> = meshes
        .iter()
        .map(|m| {
            let mut x: Vec<[f64; 3]> =
                m.positions.iter().map(|p| [p[0] as f64 * unit, p[1] as f64 * unit, p[2] as f64 * unit]).collect();
            crate::population::align_rigid(&mut x, &reference, n);
            x.iter().flat_map(|p| p.iter().copied()).collect()
        })
        .collect();
    let mean_pos: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let mut c = [0.0; 3];
            for x in &identities {
                for a in 0..3 {
                    c[a] += x[3 * i + a] / identities.len() as f64;
                }
            }
            c
        })
        .collect();
    let mirror = mirror_by_reflection(&mean_pos);
    let masks = geometric_masks(&mean_pos);
    let variants =
        variants.unwrap_or_else(|| 102_400usize.div_ceil(identities.len()).div_ceil(2) * 2).clamp(2, 1 << 20);
    let bases = population_bases(&identities, &mirror, augment.then_some(&masks), variants, params)?;
    let id = |c: &[f64]| c.to_vec();
    let shape = map_basis(&bases.basis, &bases.sigma, 3 * n, &id)?;
    let plain = map_basis(&bases.plain_basis, &bases.plain_sigma, 3 * n, &id)?;
    let source =
        ModelSource::Scans { count: files.len() as u32, augmented: augment, description: dir.display().to_string() };
    let mut model = MorphableModel::new("scans", source, to_f32_positions(&bases.mean), first.triangles.clone());
    model.topology.uvs = first.uvs.clone();
    model.topology.uv_triangles = first.uv_triangles.clone();
    model.shape = shape;
    model.shape_plain = Some(plain);
    let to_f32 = |w: &[f64]| w.iter().map(|&v| v as f32).collect::<Vec<f32>>();
    model.regions.vertex = vec![
        VertexMask { name: region::NOSE.into(), weights: to_f32(&masks.nose) },
        VertexMask { name: region::MOUTH.into(), weights: to_f32(&masks.mouth) },
        VertexMask { name: region::EYES.into(), weights: to_f32(&masks.eyes) },
    ];
    model.metadata = serde_json::json!({
        "builder": "hifihead model build --meshes",
        "meshes": files.len(),
        "unit_to_metres": unit,
        "seed": seed,
        "construction": bases.stats,
        "landmarks": "none (no embedding for user topologies)",
    });
    model.validate()?;
    Ok(model)
}

/// Cache path of a default model for `seed` (quick builds get their own name).
pub fn default_model_path_for(store: &hifihead_assets::AssetStore, seed: u64, quick: bool) -> PathBuf {
    if seed == 0 && !quick {
        return default_model_path(store);
    }
    store
        .home()
        .join("models")
        .join(format!("default-v{DEFAULT_MODEL_VERSION}-seed{seed}{}.safetensors", if quick { "-quick" } else { "" }))
}

/// `model build-default`: builds the default model for `seed` into `out`, or into the
/// cache when `out` is `None` (reusing a cached file: the build is deterministic per
/// seed). Returns the path, the model and whether it came from the cache.
pub fn build_default_cached(
    store: &hifihead_assets::AssetStore,
    out: Option<&Path>,
    seed: u64,
    quick: bool,
) -> Result<(PathBuf, MorphableModel, bool)> {
    let path = out.map_or_else(|| default_model_path_for(store, seed, quick), Path::to_path_buf);
    if out.is_none() && path.exists() {
        let m = MorphableModel::load(&path)?;
        return Ok((path, m, true));
    }
    let anny = store.anny_data().map_err(|e| MorphError::Invalid(format!("anny assets unavailable: {e}")))?;
    let opts = if quick { BuildOptions::quick(seed) } else { BuildOptions::full(seed) };
    let mut model = build_default_model(&anny, &opts)?;
    if !quick {
        use_detected_landmarks(&mut model, store)?;
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| MorphError::io(dir, e))?;
    }
    model.save(&path)?;
    Ok((path, model, false))
}
