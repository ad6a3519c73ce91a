//! The rig on the default model (issue 12): deformation transfer reproduces the source
//! blendshapes on the template identity; on other identities the eyelids still close
//! (eyeBlink), the lips still meet (jawOpen + mouthClose), the lids clear the placed
//! eyeballs as well as the template's do, and the lower teeth follow the jaw. Needs the
//! default model: skips (fails under CI=true) without it.
#![allow(clippy::unwrap_used)]

use hifihead_assets::{skip_or_fail, AssetStore};
use hifihead_morph::{MorphableModel, SampleOptions};
use hifihead_rig::eyes::{place_eyes, EyeOptions};
use hifihead_rig::transfer::{eyelid_contacts, transfer_expressions, transfer_with_contacts, TransferOptions};
use hifihead_rig::{build_rig, dense_deltas, RigOptions};

fn model_or_skip() -> Option<MorphableModel> {
    let store = AssetStore::open(None).ok()?;
    let mp = hifihead_builder::default_model_path(&store);
    if !mp.is_file() {
        skip_or_fail(format_args!("no default model at {} (run `hifihead setup`)", mp.display()));
        return None;
    }
    Some(MorphableModel::load(&mp).unwrap())
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The shape `base` with blendshapes (by index into `exprs`) at weight 1.
fn with(base: &[[f32; 3]], exprs: &[hifihead_morph::Expression], names: &[&str]) -> Vec<[f32; 3]> {
    let mut out = base.to_vec();
    for name in names {
        let e = exprs.iter().find(|e| e.name == *name).unwrap();
        for (&i, d) in e.indices.iter().zip(&e.deltas) {
            for a in 0..3 {
                out[i as usize][a] += d[a];
            }
        }
    }
    out
}

/// Mean lid gap (mm) of both eyes: landmarks 37–41, 38–40, 43–47, 44–46.
fn lid_gap_mm(model: &MorphableModel, shape: &[[f32; 3]]) -> f32 {
    let lm = model.landmarks_3d(shape, None);
    let pairs = [(37, 41), (38, 40), (43, 47), (44, 46)];
    1000.0 * pairs.iter().map(|&(a, b)| dist(lm[a], lm[b])).sum::<f32>() / pairs.len() as f32
}

/// Inner-lip gap (mm): landmarks 61–67, 62–66, 63–65.
fn lip_gap_mm(model: &MorphableModel, shape: &[[f32; 3]]) -> f32 {
    let lm = model.landmarks_3d(shape, None);
    let pairs = [(61, 67), (62, 66), (63, 65)];
    1000.0 * pairs.iter().map(|&(a, b)| dist(lm[a], lm[b])).sum::<f32>() / pairs.len() as f32
}

#[test]
fn transfer_reproduces_the_template_and_keeps_lids_and_lips_working() {
    let Some(model) = model_or_skip() else { return };
    let tris = &model.topology.triangles;
    let n = model.vertex_count();

    // 1. Template → template: the source blendshapes come back.
    let same =
        transfer_expressions(&model.mean, &model.mean, tris, &model.expressions, &TransferOptions::default()).unwrap();
    let mut worst = (0.0f32, String::new());
    for (src, got) in model.expressions.iter().zip(&same) {
        let (a, b) = (dense_deltas(src, n), dense_deltas(got, n));
        let e = a.iter().zip(&b).map(|(x, y)| dist(*x, *y)).fold(0.0f32, f32::max);
        if e > worst.0 {
            worst = (e, src.name.clone());
        }
    }
    assert!(worst.0 < 5e-5, "template transfer error {:.4} mm on {}", 1000.0 * worst.0, worst.1);

    // 2. Other identities (2σ samples of the model).
    let t_blink = lid_gap_mm(&model, &with(&model.mean, &model.expressions, &["eyeBlinkLeft", "eyeBlinkRight"]));
    let t_open = lid_gap_mm(&model, &model.mean);
    let t_lips = lip_gap_mm(&model, &with(&model.mean, &model.expressions, &["jawOpen", "mouthClose"]));
    let template_eyes = place_eyes(&model, &model.mean, &model.expressions, &EyeOptions::default()).unwrap();
    println!("template: lids open {t_open:.2} mm, blink {t_blink:.2} mm; lips jawOpen+mouthClose {t_lips:.2} mm");
    for seed in [1u64, 2, 3] {
        let (mesh, _) = model.sample(&SampleOptions { seed, sigma: 2.0, ..Default::default() }).unwrap();
        let head = mesh.positions;
        let contacts = eyelid_contacts(&model);
        assert_eq!(contacts.len(), 2, "eyelid contacts: {contacts:?}");
        let exprs = transfer_with_contacts(
            &model.mean,
            &head,
            tris,
            &model.expressions,
            &contacts,
            &TransferOptions::default(),
        )
        .unwrap();
        let plain =
            transfer_expressions(&model.mean, &head, tris, &model.expressions, &TransferOptions::default()).unwrap();
        let blink_plain = lid_gap_mm(&model, &with(&head, &plain, &["eyeBlinkLeft", "eyeBlinkRight"]));
        // The naive baseline: the template's offsets added as they are.
        let blink_copy = lid_gap_mm(&model, &with(&head, &model.expressions, &["eyeBlinkLeft", "eyeBlinkRight"]));
        let lips_copy = lip_gap_mm(&model, &with(&head, &model.expressions, &["jawOpen", "mouthClose"]));
        let open = lid_gap_mm(&model, &head);
        let blink = lid_gap_mm(&model, &with(&head, &exprs, &["eyeBlinkLeft", "eyeBlinkRight"]));
        let lips = lip_gap_mm(&model, &with(&head, &exprs, &["jawOpen", "mouthClose"]));
        let jaw = lip_gap_mm(&model, &with(&head, &exprs, &["jawOpen"]));
        println!(
            "seed {seed}: lids open {open:.2} mm, blink {blink:.2} mm (without contacts {blink_plain:.2}, offsets copied {blink_copy:.2}); \
             lips jawOpen {jaw:.2}, +mouthClose {lips:.2} mm (offsets copied {lips_copy:.2})"
        );
        // The template's closed lids keep a landmark gap of their own (its landmarks sit
        // on the skin, not on the lid margin): closed means as closed as the template.
        assert!(
            blink < 0.5 * open && (blink - t_blink).abs() < 1.0,
            "seed {seed}: the eyes do not close as the template's do ({blink:.2} mm vs {t_blink:.2} mm)"
        );
        assert!(lips < t_lips + 1.0 && lips < 0.3 * jaw, "seed {seed}: the lips do not meet ({lips:.2} mm)");
        let eyes = place_eyes(&model, &head, &exprs, &EyeOptions::default()).unwrap();
        for (e, t) in eyes.iter().zip(&template_eyes) {
            println!(
                "  {} eye: pushed back {:.2} mm, radius {:.2} mm (template {:.2}), intersection {:.3} mm",
                e.side,
                e.pushed_back_mm,
                1000.0 * e.radius,
                1000.0 * t.radius,
                e.intersection_mm
            );
            assert!(e.intersection_mm < 0.05, "seed {seed}: {e:?} vs template {t:?}");
        }
    }
}

#[test]
fn rig_has_52_blendshapes_eyes_and_a_jaw_that_moves_the_teeth() {
    let Some(model) = model_or_skip() else { return };
    let (mesh, _) = model.sample(&SampleOptions { seed: 7, sigma: 1.5, ..Default::default() }).unwrap();
    let rig = build_rig(&model, &mesh.positions, None, &RigOptions::default()).unwrap();
    assert_eq!(rig.head.morph_targets.len(), 52);
    let names: Vec<&str> = rig.parts.iter().map(|p| p.name.as_str()).collect();
    for want in ["eye_left", "eye_right", "cornea_left", "cornea_right", "teeth_upper", "teeth_lower", "tongue"] {
        assert!(names.contains(&want), "{want} missing from {names:?}");
    }
    let lower = rig.parts.iter().find(|p| p.name == "teeth_lower").unwrap();
    let jaw = lower.morph_targets.iter().find(|t| t.name == "jawOpen").unwrap();
    let drop = jaw.position_deltas.iter().map(|d| -d[1]).fold(f32::MIN, f32::max);
    assert!(drop > 0.004, "jawOpen lowers the lower teeth by only {:.2} mm", 1000.0 * drop);
    // The lips stay in front of the teeth: neutral, jawOpen and jawOpen + mouthClose,
    // no mouth vertex lies more than 1 mm behind the front of the teeth near it (the
    // template's own lips and teeth measured the same way set the allowance).
    let head = &rig.head;
    // The outer lips: mouth-region vertices within 6 mm of a lip landmark (48–67) whose
    // normal faces forward.
    let lm = model.landmarks_3d(&head.mesh.positions, None);
    let normals = &head.mesh.normals;
    let mouth: Vec<usize> = model
        .regions
        .vertices("mouth")
        .unwrap()
        .iter()
        .map(|&v| v as usize)
        .filter(|&v| normals[v][2] > 0.3 && (48..68).any(|l| dist(head.mesh.positions[v], lm[l]) < 0.006))
        .collect();
    assert!(mouth.len() > 50, "{} lip vertices", mouth.len());
    // The teeth in a pose: the lower ones with their jaw targets at the same weights.
    let teeth_at = |ws: &[(&str, f32)]| -> Vec<[f32; 3]> {
        let mut out = Vec::new();
        for n in ["teeth_upper", "teeth_lower"] {
            let part = rig.parts.iter().find(|p| p.name == n).unwrap();
            let mut pos = part.mesh.positions.clone();
            for &(name, w) in ws {
                if let Some(t) = part.morph_targets.iter().find(|t| t.name == name) {
                    for (q, d) in pos.iter_mut().zip(&t.position_deltas) {
                        for a in 0..3 {
                            q[a] += w * d[a];
                        }
                    }
                }
            }
            out.extend(pos);
        }
        out
    };
    let behind = |shape: &[[f32; 3]], teeth: &[[f32; 3]]| {
        mouth
            .iter()
            .filter_map(|&v| {
                let p = shape[v];
                // Teeth points within 2 mm sideways and vertically of the lip point.
                let front = teeth
                    .iter()
                    .filter(|t| (t[0] - p[0]).abs() < 0.002 && (t[1] - p[1]).abs() < 0.002)
                    .map(|t| t[2])
                    .fold(f32::MIN, f32::max);
                (front > f32::MIN).then(|| front - p[2])
            })
            .fold(f32::MIN, f32::max)
    };
    let pose = |ws: &[(&str, f32)]| {
        let mut p = head.mesh.positions.clone();
        for &(name, w) in ws {
            let t = head.morph_targets.iter().find(|t| t.name == name).unwrap();
            for (q, d) in p.iter_mut().zip(&t.position_deltas) {
                for a in 0..3 {
                    q[a] += w * d[a];
                }
            }
        }
        p
    };
    for (name, ws) in [
        ("neutral", vec![]),
        ("jawOpen", vec![("jawOpen", 1.0)]),
        ("jawOpen+mouthClose", vec![("jawOpen", 1.0), ("mouthClose", 1.0)]),
        ("mouthSmile", vec![("mouthSmileLeft", 1.0), ("mouthSmileRight", 1.0)]),
    ] {
        let b = behind(&pose(&ws), &teeth_at(&ws));
        println!("{name}: deepest lip point behind the teeth front: {:.2} mm", 1000.0 * b);
        assert!(b < 0.001, "{name}: a lip vertex is {:.2} mm behind the teeth", 1000.0 * b);
    }
    let seam = rig.report.completion.as_ref().unwrap().seam;
    assert!(seam.seam_dihedral_deg < 1.5 * seam.face_dihedral_deg, "{seam:?}");
    println!("{}", serde_json::to_string_pretty(&rig.report).unwrap());
}

#[test]
fn the_sample_recording_has_all_52_names() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/arkit_sample.csv");
    let rec = hifihead_rig::arkit::read_csv(&path, &Default::default()).unwrap();
    assert_eq!(rec.names.len(), 52, "{:?}", rec.warnings);
    assert_eq!(rec.times_s.len(), 121);
    assert!((rec.duration_s() - 2.0).abs() < 1e-4);
}
