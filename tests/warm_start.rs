//! The warm start (`[run] warm_up`, issue 33 item 2): particle models start at rest, with no
//! void or spot in flight, so a drained volume counted from rest is a smaller mean drop high
//! in the silo than near the orifice. With the warm start (the default: one transit of the
//! model's carriers, unobserved) the same drained volume is the same mean drop at every
//! height, as it is in the CKM by mass conservation.
//!
//! The measure: the mean drop of the material at height `z` over the drained volume of one
//! bulk drop (`V = rho_bulk A x 1 d`): the particles that crossed `z` downwards (net) over
//! the particles per unit height there (a band of 7 lattice layers, about 6 d, about `z` when
//! the clock started), over
//! the bulk drop `V / (rho_bulk A)`. The CKM's is 1 at every height: its flux through every
//! height is the discharge. (The particles' own mean drop in a band is not this: those near
//! the axis speed up as they descend, and the band's Lagrangian mean runs several per cent
//! above the flux, in the CKM too.)

use siloflow::driver::{ProgressMode, progress, run_job};

/// The band (d) whose particles per unit height are counted: 7 layers of the triangular
/// lattice (`sqrt 3 / 2` d apart), so that it holds the same whole number of layers about
/// every height (a 6 d band holds 6 or 7, a 1 % bias in the void model's density).
const BAND: f64 = 7.0 * 0.866_025_403_784_438_6;
use siloflow::scene::Scene;

/// The thesis silo (45 x 7 x 90 d, 7 d slot) with one model, drained to one bulk drop.
fn scene(preset: &str, warm_up: &str) -> Scene {
    let bulk = 2f64.sqrt() * 45.0 * 7.0;
    let text = format!(
        r#"
version = 1
seed = 2003
[silo]
width = 45.0
thickness = 7.0
height = 90.0
orifice = {{ type = "slot", width = 7.0 }}
[[model]]
preset = "{preset}"
[run]
drained = {bulk}
warm_up = {warm_up}
"#
    );
    Scene::parse(&text, "warm.toml", "warm").unwrap()
}

/// The mean drop over the bulk drop in bands about `heights` (d) of one run of `scene`'s
/// model with `seed`, and the steps of its warm start.
fn drop_ratios(scene: &Scene, seed: u64, heights: &[f64]) -> (Vec<f64>, u64) {
    let bar = progress(scene, "warm", ProgressMode::None);
    let (run, model) = run_job(scene, 0, 0, seed, Vec::new(), &bar).unwrap();
    let bulk_drop = run.drained / (2f64.sqrt() * 45.0 * 7.0);
    let view = model.view();
    let p = view.particles.unwrap();
    let ratios = heights
        .iter()
        .map(|&z| {
            // Net crossings of the height downwards (a drained particle crossed it too), over
            // the particles per unit height in the band about it at the clock's start.
            let (mut crossed, mut in_band) = (0i64, 0usize);
            for id in 0..p.count() {
                // A particle that is back on the surface, or still waiting to be, was out of
                // the packing when the clock started (or drained since: none from these
                // heights), and its origin says nothing.
                let Some(now) = p.position(id).filter(|_| p.returns(id) == 0) else {
                    continue;
                };
                let (o, now) = (p.origin(id), now.z);
                in_band += usize::from((o.z - z).abs() < 0.5 * BAND);
                crossed += i64::from(o.z >= z && now < z) - i64::from(o.z < z && now >= z);
            }
            crossed as f64 / (in_band as f64 / BAND) / bulk_drop
        })
        .collect();
    (ratios, run.warm_up.0)
}

#[test]
fn warm_started_models_drop_alike_at_every_height_and_cold_ones_do_not() {
    // Heights 30, 45 and 60 d, seed 2003. The void model's flux is deterministic (one void a
    // step crosses every layer), so its warm ratios are exact up to the lattice's layers:
    // within 0.5 % (measured 1.002, 0.999, 0.999; 1.3 % high before the clock counted the
    // voids in flight). The spot model's scatter: over seeds 2003-2010 its ratios have means
    // 0.944, 0.895, 1.029 and one run's standard deviation at most 0.041 (the long test
    // below), so 0.3 about 1 is more than 4.9 deviations beyond the farthest mean: a correct
    // model fails less than once in a million seeds. Cold (warm_up = "none") the 60 d band
    // has not moved in the void model (0.000) and lags in the spot model (0.345; a warm run
    // is below 0.7 with probability far under one in a million by the same deviations).
    let heights = [30.0, 45.0, 60.0];
    for (preset, tolerance) in [("void-triangular", 0.005), ("spot-thesis-2003", 0.3)] {
        let (warm, steps) = drop_ratios(&scene(preset, "\"transit\""), 2003, &heights);
        let (cold, cold_steps) = drop_ratios(&scene(preset, "\"none\""), 2003, &heights);
        eprintln!("{preset}: warm {warm:.3?} after {steps} steps; cold {cold:.3?}");
        assert!(steps > 0 && cold_steps == 0);
        for (&z, &r) in heights.iter().zip(&warm) {
            assert!((r - 1.0).abs() < tolerance, "{preset}, warm, {z} d: {r:.3}");
        }
        assert!(cold[2] < 0.6, "{preset}, cold, 60 d: {:.3}", cold[2]);
    }
}

#[test]
#[ignore = "long suite: 8 seeds of each model (about 40 s)"]
fn the_warm_mean_drop_is_the_bulk_drop_within_one_percent() {
    // Over seeds 2003-2010 the mean of the warm ratios at each height, with its standard
    // error, and the largest standard deviation of one run (which sizes the suite's
    // tolerance above). The void model: within 1 % (it is exact up to its layers). The spot
    // model: within 15 %, not 1 %: its unrelaxed packing changes density as it drains
    // (measured means 0.944, 0.895, 1.029 at 30, 45, 60 d; warmed for 1,200 or 3,000
    // particle volumes instead, 0.96 / 0.89 / 1.22 and 0.97 / 1.04 / 1.11), so the flux
    // through a height is not the discharge over one bulk drop, whatever the clock.
    let heights = [30.0, 45.0, 60.0];
    let mut worst = Vec::new();
    for preset in ["void-triangular", "spot-thesis-2003"] {
        let scene = scene(preset, "\"transit\"");
        let runs: Vec<Vec<f64>> = (2003..2011)
            .map(|seed| drop_ratios(&scene, seed, &heights).0)
            .collect();
        for (k, &z) in heights.iter().enumerate() {
            let values: Vec<f64> = runs.iter().map(|r| r[k]).collect();
            let n = values.len() as f64;
            let mean = values.iter().sum::<f64>() / n;
            let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let se = sd / n.sqrt();
            eprintln!("{preset} at {z} d: mean {mean:.4} +- {se:.4} (sd of one run {sd:.4})");
            worst.push((preset, z, mean, se));
        }
    }
    for (preset, z, mean, se) in worst {
        let allowed = if preset.starts_with("void") {
            0.01
        } else {
            0.15
        };
        assert!(
            (mean - 1.0).abs() < allowed + 4.9 * se,
            "{preset} at {z} d: mean {mean:.4}, se {se:.4}"
        );
    }
}
