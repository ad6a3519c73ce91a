//! Writes each measured ground-truth point of `hifihead eval` with its error, as CSV
//! (x, y, z in the ground truth's head frame, metres; error in mm), so that where the
//! error lives (hidden folds, the crop's edge, a region) can be looked at and binned.
//!
//! `cargo run --release -p hifihead-eval --example point_errors -- RESULT CAPTURE > errors.csv`

use std::path::Path;

use hifihead_eval::{evaluate_geometry, io, EvalOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [result, capture] = args.as_slice() else {
        return Err("usage: point_errors RESULT CAPTURE".into());
    };
    let gt = io::load_ground_truth(Path::new(capture))?;
    let pred = io::load_prediction(Path::new(result))?;
    let geo = evaluate_geometry(&gt, &pred, &EvalOptions::default())?;
    eprintln!("mean {:.3} mm", geo.report.mean_mm);
    println!("vertex,x,y,z,error_mm");
    for (v, (p, e)) in gt.mesh.positions.iter().zip(&geo.errors_mm).enumerate() {
        if e.is_finite() {
            println!("{v},{},{},{},{e}", p[0], p[1], p[2]);
        }
    }
    Ok(())
}
