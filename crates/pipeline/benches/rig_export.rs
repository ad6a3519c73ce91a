//! Stage time of rig + export (issue 12's goal: ≤ 1 s) on real-sized input: a seeded
//! identity of the default model as the fitted head, its 2048² `fit-only` albedo and
//! detail normal map, the medium hairstyle, written as a whole avatar folder.
//! `cargo bench -p hifihead-pipeline --bench rig_export` prints each run's breakdown
//! (export writes the OBJ + maps, the GLB and the preview in parallel; the GLB and the
//! preview are then timed again each on its own).
//! Needs the default model (`hifihead setup`); says so and stops without it.
#![allow(clippy::unwrap_used)]

use std::time::Instant;

use hifihead_assets::AssetStore;
use hifihead_morph::{MorphableModel, SampleOptions};
use hifihead_rig::hair::HairStyle;
use hifihead_rig::{build_rig, HairChoice, RigOptions};

fn main() {
    let store = AssetStore::open(None).unwrap();
    let path = hifihead_builder::default_model_path(&store);
    if !path.is_file() {
        eprintln!("rig_export bench: no default model at {} (run `hifihead setup`)", path.display());
        return;
    }
    let model = MorphableModel::load(&path).unwrap();
    let (fitted, _) = model.sample(&SampleOptions { seed: 1, sigma: 1.0, ..Default::default() }).unwrap();
    let n = model.vertex_count();
    let region = |name: &str| model.regions.get(name).map(|m| m.weights.clone()).filter(|w| w.len() == n);
    let face = region(hifihead_morph::model::region::FACE).unwrap_or_else(|| vec![1.0; n]);
    let eyes = region(hifihead_morph::model::region::EYES);
    let mouth = region(hifihead_morph::model::region::MOUTH);
    let zeros = vec![0.0f32; model.albedo.as_ref().map(|a| a.basis.components()).unwrap_or(0)];
    let model_albedo = model.albedo.as_ref().map(|a| a.linear_image(&zeros));
    let mesh = model.to_trimesh(&fitted.positions);
    let inputs = hifihead_texture::TextureInputs {
        mesh: &mesh,
        views: &[],
        face: &face,
        eyes: eyes.as_deref(),
        mouth: mouth.as_deref(),
        model_albedo: model_albedo.as_ref(),
        regional: None,
    };
    let topts =
        hifihead_texture::TextureOptions { method: hifihead_texture::TextureMethod::FitOnly, ..Default::default() };
    let maps = hifihead_texture::build_maps(&inputs, &topts).unwrap();
    let out = tempfile::tempdir().unwrap();
    let opts = RigOptions { hair: HairChoice::Style(HairStyle::Medium), ..Default::default() };
    for run in 0..4 {
        let t = Instant::now();
        let mut rig = build_rig(&model, &fitted.positions, None, &opts).unwrap();
        rig.head.material.base_color_texture = Some(maps.albedo.clone());
        rig.head.material.normal_texture = Some(maps.normal.clone());
        let r = rig.report.timings_s;
        let nodes = rig.into_nodes();
        if run == 0 {
            let tris: Vec<String> = nodes.iter().map(|n| format!("{} {}", n.name, n.mesh.triangle_count())).collect();
            println!("triangles: {}", tris.join(", "));
        }
        let t_rig = t.elapsed().as_secs_f64();
        let t = Instant::now();
        hifihead_pipeline::avatar::write_avatar(out.path(), nodes.clone()).unwrap();
        let t_export = t.elapsed().as_secs_f64();
        let t = Instant::now();
        hifihead_export::write_scene(
            out.path().join("x.glb"),
            &hifihead_export::Scene { nodes: nodes.clone(), ..Default::default() },
        )
        .unwrap();
        let t_glb = t.elapsed().as_secs_f64();
        let t = Instant::now();
        hifihead_pipeline::avatar::write_preview(&nodes, &out.path().join("p.png")).unwrap();
        println!("  breakdown, each alone: glb {t_glb:.3} s, preview {:.3} s", t.elapsed().as_secs_f64());
        println!(
            "run {run}: rig + export {:.3} s = rig {:.3} (completion {:.3}, transfer {:.3}, eyes {:.3}, mouth {:.3}, hair {:.3}; {} vertices) + export {:.3}",
            t_rig + t_export, t_rig, r.completion, r.transfer, r.eyes, r.mouth, r.hair, n, t_export
        );
    }
    let keep = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/rig_export_preview.png");
    let _ = std::fs::copy(out.path().join("preview.png"), &keep);
    println!("preview: {}", keep.display());
}
