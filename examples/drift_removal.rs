//! b_p in a wide and a narrow start window, with and without each start cell's drift removed:
//! why b_p must be measured as DEM analysts measure it. Without drift removal, the converging
//! mean flow (particles starting off the centreline are carried towards it) is counted as
//! diffusion, so b_p grows with the window's width; with it, wide and narrow windows agree.
//!
//!     cargo run --release --example drift_removal -- [SCENE] [MODEL ...]
//!
//! SCENE defaults to `comparisons/dem-silo.toml`, the models to `dem spot-thesis
//! spot-rycroft`. Each model runs as the scene says (its replicas, its drained volume), with
//! the scene's diffusion window widened to WIDE in x; the narrow window's particles are those
//! of the wide one that start in NARROW. "Without" is the lateral variance of every window
//! particle's displacement about the snapshot's mean displacement, against its mean drop;
//! "with" is the comparison's own estimate (`compare::scores::diffusion::diffusion`). Both fit
//! the same drops (the scene's `fit_from`, `fit_to`) and count the same particles (`above`).

use siloflow::Scene;
use siloflow::compare::jobs;
use siloflow::compare::scores::diffusion::{MIN_GROUP, diffusion, drift_removal};
use siloflow::compare::stats::fit_line;
use siloflow::driver::ProgressMode;
use siloflow::probe::diffusion::DiffusionSample;
use std::path::Path;

/// The windows across the silo (d): 16 d wide, and 2 d about the centreline.
const WIDE: [f64; 2] = [12.0, 28.0];
const NARROW: [f64; 2] = [19.0, 21.0];

/// Half the slope of the snapshots' variance of dx about their mean, against their mean drop,
/// over drops in `fit` (d), for particles now above `above` (d).
fn without_drift_removal(snapshots: &[Vec<DiffusionSample>], fit: [f64; 2], above: f64) -> f64 {
    let points: Vec<(f64, f64)> = snapshots
        .iter()
        .filter_map(|s| {
            let kept: Vec<&DiffusionSample> = s
                .iter()
                .filter(|p| p.drop >= 0.0 && p.z0 - p.drop >= above)
                .collect();
            let n = kept.len() as f64;
            if kept.len() < MIN_GROUP {
                return None;
            }
            let drop = kept.iter().map(|p| p.drop).sum::<f64>() / n;
            let mean = kept.iter().map(|p| p.dx).sum::<f64>() / n;
            let var = kept.iter().map(|p| (p.dx - mean).powi(2)).sum::<f64>() / (n - 1.0);
            (fit[0]..=fit[1]).contains(&drop).then_some((drop, var))
        })
        .collect();
    if points.len() < 2 {
        return f64::NAN;
    }
    fit_line(&points).0 / 2.0
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .cloned()
        .unwrap_or_else(|| "comparisons/dem-silo.toml".into());
    let models: Vec<String> = if args.len() > 1 {
        args[1..].to_vec()
    } else {
        ["dem", "spot-thesis", "spot-rycroft"]
            .map(String::from)
            .to_vec()
    };
    // The scene with its diffusion window widened (the jobs record the window's particles).
    let mut scene = Scene::load(Path::new(&path))?;
    scene
        .compare
        .diffusion
        .as_mut()
        .ok_or("the scene has no [compare] diffusion window")?
        .x = WIDE;
    let d = scene.compare.diffusion.clone().expect("set above");
    let removal = drift_removal(&d);
    let needs = siloflow::compare::scores::needs(&scene);
    let outcomes = jobs::run_all(&scene, scene.seed, 0, ProgressMode::None, needs)?;
    println!(
        "b_p (d) of {path}: windows x in {WIDE:?} and {NARROW:?} d, z in {:?} d, drops {} to {} d, above {} d",
        d.z, removal.fit[0], removal.fit[1], removal.above
    );
    println!("| model | wide, without | wide, with | narrow, without | narrow, with |");
    println!("|---|---|---|---|---|");
    for name in &models {
        let Some(m) = scene.models.iter().position(|c| c.name() == name) else {
            eprintln!("no model {name} in the scene: skipped");
            continue;
        };
        let of: Vec<&jobs::JobOutcome> = outcomes.iter().filter(|o| o.model == m).collect();
        let pooled = |x: [f64; 2]| -> Vec<Vec<DiffusionSample>> {
            (0..jobs::DIFFUSION_SNAPSHOTS)
                .map(|k| {
                    of.iter()
                        .flat_map(|j| j.diffusion[k].iter().copied())
                        .filter(|p| (x[0]..=x[1]).contains(&p.x0))
                        .collect()
                })
                .collect()
        };
        let (wide, narrow) = (pooled(WIDE), pooled(NARROW));
        println!(
            "| {name} ({} run{}) | {:.3e} | {:.3e} | {:.3e} | {:.3e} |",
            of.len(),
            if of.len() == 1 { "" } else { "s" },
            without_drift_removal(&wide, removal.fit, removal.above),
            diffusion(&wide, &removal).1,
            without_drift_removal(&narrow, removal.fit, removal.above),
            diffusion(&narrow, &removal).1,
        );
    }
    Ok(())
}
