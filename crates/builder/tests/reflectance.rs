//! The default regional pyramid bases on a quick model of the real anny assets
//! (skipped locally when they are missing, a failure under CI=true).

use hifihead_builder::reflectance::{build_default_reflectance, ReflectanceOptions};
use hifihead_builder::{build_default_model, BuildOptions, HeadTemplate};
use hifihead_morph::rpb::Part;

#[test]
fn default_bases_follow_the_regions_and_carry_normal_detail() {
    let Some(a) = hifihead_assets::anny_data_or_skip() else { return };
    let model = build_default_model(&a, &BuildOptions::quick(7)).unwrap();
    let tpl = HeadTemplate::load(&a).unwrap();
    let opts = ReflectanceOptions::for_model(&model);
    let mut calls = 0;
    let rb = build_default_reflectance(&tpl, &model, &opts, |_, _| calls += 1).unwrap();
    assert_eq!(calls, opts.samples);
    assert!(rb.synthetic && rb.description.contains("SYNTHETIC"));
    let labels = model.regions.uv.as_ref().unwrap();
    assert_eq!(rb.regions.len(), labels.names.len());
    assert_eq!(rb.size(Part::AlbedoLo), labels.size);
    assert_eq!(rb.size(Part::AlbedoHi), 2 * labels.size);
    for r in &rb.regions {
        assert!(r.components() > 0 && r.components() <= opts.components, "{}: {}", r.name, r.components());
        // Every labelled texel of the region is held at the low size.
        let lo = r.part(Part::AlbedoLo);
        let k = labels.names.iter().position(|n| *n == r.name).unwrap();
        let own = labels.labels.iter().filter(|&&l| l as usize == k).count();
        assert!(lo.texel_count() >= own, "{}: {} < {own}", r.name, lo.texel_count());
        // Unit normals near +Z on average, not all flat (pores and wrinkles).
        let n = r.part(Part::NormalHi);
        let tilt: Vec<f32> = n.mean.chunks(3).map(|v| (v[0] * v[0] + v[1] * v[1]).sqrt()).collect();
        let mean_z = n.mean.chunks(3).map(|v| v[2]).sum::<f32>() / n.texel_count().max(1) as f32;
        assert!(mean_z > 0.95, "{}: mean z {mean_z}", r.name);
        if !r.name.starts_with("eye") {
            assert!(tilt.iter().any(|&t| t > 0.01), "{}: flat mean normal", r.name);
        }
    }
    // The mean maps are plausible skin and unit normals.
    let zero: Vec<Vec<f32>> = rb.regions.iter().map(|r| vec![0.0; r.components()]).collect();
    let refs: Vec<&[f32]> = zero.iter().map(|c| c.as_slice()).collect();
    let (alb, w) = rb.render(Part::AlbedoLo, &refs);
    let held: Vec<usize> = (0..w.data().len()).filter(|&k| w.data()[k] > 0.0).collect();
    let red = held.iter().map(|&k| alb.data()[3 * k]).sum::<f32>() / held.len() as f32;
    let blue = held.iter().map(|&k| alb.data()[3 * k + 2]).sum::<f32>() / held.len() as f32;
    assert!(red > blue && (0.05..0.9).contains(&red), "mean skin r {red} b {blue}");
}
