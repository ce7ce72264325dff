//! `siloflow bench ladder`: effort against error for each model on fixed, documented cases,
//! as CSV, a log-log chart with the Pareto front marked, and a table on stdout.
//!
//! - CKM: the foundation benchmark (2D, W = 40 d, b = 1.3 d, 6 d slot, z = 1 -> 40 d) for each
//!   method and grid, Crank-Nicolson also at dz = 2, 4, 8 dx; and a height-varying
//!   b = 1 + 0.02 z d against its exact solution (tau = int b dz). Error: relative L2 at 40 d.
//! - void: the steady 2D profile at 30 rows of a triangular lattice (60 d wide, 6 d slot,
//!   dilute voids, kappa = 20) against the exact CKM with b = d / (4 sqrt 3), for 1e3 to 1e5
//!   voids: the statistical error falls as 1/sqrt(work) onto the lattice's discreteness floor.
//! - spot: frozen BN spots (r_s = 1.5 d, b = 0.8 d, 2D mode in a 3 d slab, 60 d wide) for
//!   dz = 0.8 to 0.05 d and 1e3 to 3e4 spots, against the finest, longest run (the converged
//!   reference): the spot-count rows show the statistics, the dz rows sit at that level; the
//!   dz bias itself comes from coupled rungs ([`spot_dz_bias`]: 2e5 spots on shared Brownian
//!   paths, each rung against dz = 0.05 d), resolved below 1e-3; replica rungs show that R
//!   replicas buy what one R times longer run does; moving particles and the thesis's
//!   constant occupancy at 3e4 spots show what they change.
//! - replicas: void and spot rungs of 1, 2, 4 and 8 replicas averaged.

use crate::check::ckm::{
    B, Z_END, Z_START, case_grid, case_profile, exact_on, median_seconds, relative_l2, run_case,
};
use crate::error::{Error, Result};
use crate::models::ckm::blaw::BLaw;
use crate::models::ckm::exact::Source1d;
use crate::models::ckm::fd::{FdMethod, Grid, Marcher};
use crate::models::spot::walk::{Calibration, Walk, WalkKind};
use crate::models::spot::{
    Influence, Packing, RelaxConfig, SpotConfig, SpotState, SpotWalk, Timing, WallRule,
};
use crate::models::void::lattice::{Lattice, LatticeKind};
use crate::models::void::{Regime, VoidState};
use crate::probe::Table;
use crate::report::svg::{Chart, STYLES, Series};
use crate::rng;
use crate::silo::{Orifice, Silo};
use std::fmt::Write;
use std::path::Path;

/// One rung: a setting, its cost and its error.
#[derive(Debug, Clone, PartialEq)]
pub struct Rung {
    /// Model.
    pub model: &'static str,
    /// Variant (method, walk setting) the rung belongs to.
    pub variant: String,
    /// The effort parameter, in words.
    pub setting: String,
    /// CPU seconds (median of repeats for the CKM; one run for the particle models).
    pub seconds: f64,
    /// Relative L2 error against the reference.
    pub error: f64,
    /// The error is a bias alone (a coupled difference), not the whole error of a run: such
    /// rungs are shown but take no part in the Pareto front and the cheapest routes.
    pub bias_only: bool,
}

fn cpu<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = cpu_time::ThreadTime::now();
    let out = f();
    (out, t.elapsed().as_secs_f64())
}

/// The CKM ladder.
pub fn ckm_ladder() -> Vec<Rung> {
    let mut rungs = Vec::new();
    let profile = case_profile(false);
    let mut push = |variant: String, setting: String, method: FdMethod, grid: Grid, dz: f64| {
        let (v, _) = run_case(method, grid, dz);
        let error = relative_l2(&v, &exact_on(grid, &profile, Z_END));
        let seconds = median_seconds(|| {
            std::hint::black_box(run_case(method, grid, dz));
        });
        rungs.push(Rung {
            model: "ckm",
            variant,
            setting,
            seconds,
            error,
            bias_only: false,
        });
    };
    for n in [50, 100, 200, 400, 800, 1600, 3200] {
        let grid = case_grid(n, false);
        if n <= 800 {
            push(
                "explicit".into(),
                format!("{n} cells"),
                FdMethod::Explicit,
                grid,
                0.9 * Marcher::explicit_limit(grid, B),
            );
        }
        push(
            "backward-euler, dz = dx".into(),
            format!("{n} cells"),
            FdMethod::BackwardEuler,
            grid,
            grid.dx,
        );
        for k in [1.0, 2.0, 4.0, 8.0] {
            push(
                format!("crank-nicolson, dz = {k} dx"),
                format!("{n} cells"),
                FdMethod::CrankNicolson,
                grid,
                k * grid.dx,
            );
        }
    }
    // Height-varying b against its exact solution.
    let law = BLaw::Linear {
        at_floor: 1.0,
        slope: 0.02,
    };
    for n in [100, 200, 400, 800, 1600] {
        let grid = case_grid(n, false);
        let run = || {
            let mut v: Vec<f64> = (0..n)
                .map(|i| profile.eval(grid.x(i), 0.0, law.tau(Z_START)).0)
                .collect();
            Marcher::new(grid, FdMethod::CrankNicolson, 0)
                .expect("2D")
                .march(&mut v, &law, Z_START, Z_END, grid.dx, false, |_, _| {})
                .expect("implicit");
            v
        };
        let v = run();
        let reference: Vec<f64> = (0..n)
            .map(|i| profile.eval(grid.x(i), 0.0, law.tau(Z_END)).0)
            .collect();
        let seconds = median_seconds(|| {
            std::hint::black_box(run());
        });
        rungs.push(Rung {
            model: "ckm",
            variant: "crank-nicolson, b = 1 + 0.02 z".into(),
            setting: format!("{n} cells"),
            seconds,
            error: relative_l2(&v, &reference),
            bias_only: false,
        });
    }
    rungs
}

/// Flux-normalised histogram (1 d bins over 60 d) of drops landing in row `row`.
fn void_profile(voids: u64, seed: u64) -> (Vec<f64>, f64) {
    let silo = Silo::new(
        60.0,
        None,
        40.0,
        Orifice::Slot {
            center_x: 30.0,
            half_width: 3.0,
        },
    )
    .expect("valid");
    let lattice = Lattice::build(LatticeKind::Triangular, &silo, "bench").expect("valid");
    let (row_start, row_end) = (lattice.layer_start[30], lattice.layer_start[31]);
    let positions = lattice.positions.clone();
    let mut state = VoidState::full(lattice, Regime::Steady);
    let mut rng = rng::stream(seed, 0, 0);
    let kappa = 20;
    let (hist, seconds) = cpu(|| {
        let mut hist = vec![0.0; 60];
        for _ in 0..1000 * kappa {
            state.step(&mut rng, kappa, |_, _, _| {});
        }
        for _ in 0..voids * kappa {
            state.step(&mut rng, kappa, |_, _, to| {
                if (row_start..row_end).contains(&to) {
                    hist[positions[to as usize][0] as usize] += 1.0;
                }
            });
        }
        hist
    });
    let total: f64 = hist.iter().sum();
    (hist.iter().map(|h| h / total).collect(), seconds)
}

/// The void-model ladder.
pub fn void_ladder() -> Vec<Rung> {
    let kind = LatticeKind::Triangular;
    let tau = kind.b_geometric() * 30.0 * kind.layer_spacing();
    // Orifice sites at x = 27.5 .. 32.5 (row 0), each a point source; row 30 sites at i + 1/2.
    let reference: Vec<f64> = (0..60)
        .map(|i| {
            (0..6)
                .map(|k| {
                    Source1d::Point {
                        at: 27.5 + k as f64,
                    }
                    .eval(i as f64 + 0.5, tau, 60.0)
                    .0
                })
                .sum::<f64>()
                / 6.0
        })
        .collect();
    let mut rungs: Vec<Rung> = [1_000u64, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000]
        .into_iter()
        .map(|voids| {
            let (profile, seconds) = void_profile(voids, 7);
            Rung {
                model: "void",
                variant: "steady, kappa = 20".into(),
                setting: format!("{voids} voids"),
                seconds,
                error: relative_l2(&profile, &reference),
                bias_only: false,
            }
        })
        .collect();
    rungs.extend(replica_rungs(
        "void",
        "replicas of 1e4 voids",
        &reference,
        |seed| void_profile(10_000, 100 + seed),
    ));
    rungs
}

/// Rungs of 1, 2, 4 and 8 independent replicas (seeds 0..8 of `run`), their profiles averaged:
/// the same statistical slope as a longer run, bought in parallel.
fn replica_rungs(
    model: &'static str,
    variant: &str,
    reference: &[f64],
    run: impl Fn(u64) -> (Vec<f64>, f64),
) -> Vec<Rung> {
    let runs: Vec<(Vec<f64>, f64)> = (0..8).map(&run).collect();
    [1usize, 2, 4, 8]
        .into_iter()
        .map(|r| {
            let mean: Vec<f64> = (0..reference.len())
                .map(|i| runs[..r].iter().map(|p| p.0[i]).sum::<f64>() / r as f64)
                .collect();
            Rung {
                model,
                variant: variant.into(),
                setting: format!("{r} replicas"),
                seconds: runs[..r].iter().map(|p| p.1).sum(),
                error: relative_l2(&mean, reference),
                bias_only: false,
            }
        })
        .collect()
}

/// The spot ladders' silo (60 d wide, a 3 d slab, 30 d high, 6 d slot) and spot (r_s = 1.5 d,
/// alpha = 0.5, BN walk with b = 0.8 d rising `dz`, 2D mode, exact occupancy unless
/// `constant_occupancy`).
fn ladder_spot(dz: f64, frozen: bool, constant_occupancy: bool) -> (Silo, SpotConfig) {
    let silo = Silo::new(
        60.0,
        Some(3.0),
        30.0,
        Orifice::Slot {
            center_x: 30.0,
            half_width: 3.0,
        },
    )
    .expect("valid");
    let walk = Walk::calibrated(WalkKind::Bn, 0.8, dz, Calibration::LongRun, 1);
    let config = SpotConfig {
        name: "ladder".into(),
        field_path: "bench".into(),
        packing: Packing::Lattice(LatticeKind::Fcc001),
        radius: 1.5,
        alpha: 0.5,
        kappa: 1,
        walk: SpotWalk::Free(walk),
        influence: Influence::Step,
        // The thesis's phi (r_s / r_p)^3 with phi = 0.74.
        constant_occupancy: constant_occupancy.then_some(0.74 * 27.0),
        timing: Timing::Midpoint,
        walls: WallRule::Truncate { buffer: 0.0 },
        regime: Regime::Steady,
        frozen,
        planar: true,
        relax: RelaxConfig::OFF,
        retire_early: true,
    };
    (silo, config)
}

fn spot_profile(
    dz: f64,
    spots: u64,
    seed: u64,
    frozen: bool,
    constant_occupancy: bool,
) -> (Vec<f64>, f64) {
    let (silo, config) = ladder_spot(dz, frozen, constant_occupancy);
    let height = 15.0;
    let mut rng = rng::stream(seed, 0, 0);
    let mut state = SpotState::new(config, &silo, Some(height), &mut rng).expect("valid");
    let (hist, seconds) = cpu(|| {
        let mut hist = vec![0.0; 60];
        while state.spots_inserted < spots {
            state.step(&mut rng, |_, from, to| {
                if (0.5 * (from[2] + to[2]) - height).abs() < 0.5 {
                    hist[(0.5 * (from[0] + to[0])) as usize] += from[2] - to[2];
                }
            });
        }
        hist
    });
    let total: f64 = hist.iter().sum();
    (hist.iter().map(|h| h / total).collect(), seconds)
}

/// Finest rise of the coupled dz rungs (d): the reference resolution.
const COUPLED_DZ: f64 = 0.05;

/// The spot model's dz bias, resolved below its statistics by coupling: each spot's horizontal
/// path is one Brownian path, drawn as BN increments `N(0, 2 b COUPLED_DZ)` at the finest rise
/// and summed `m` at a time for the rung `dz = m COUPLED_DZ` (a sum of BN increments is the BN
/// increment of the longer step, so every rung's walk has its exact law). All rungs then move
/// the same spots, and their profiles differ by the discretisation alone. The model's own
/// frozen shift ([`SpotState::shift`], midpoint timing) does the work; only moves whose spot
/// reaches the measured slab are made (frozen particles never move, so the others cannot
/// matter). Returns, per rung `(dz, bias, noise, seconds)`: the bias `||E[P_dz - P_ref]|| /
/// ||P_ref||` (the batch means' squared norm less its noise, so unbiased), its noise (the same
/// norm of the batch standard errors) and the rung's CPU seconds.
pub fn spot_dz_bias(spots_per_batch: u64, batches: u64) -> Vec<(f64, f64, f64, f64)> {
    use rand::RngExt;
    use rand_distr::{Distribution, Normal};
    let height = 15.0;
    let steps = [1usize, 2, 4, 8, 16];
    let (silo, config) = ladder_spot(COUPLED_DZ, true, false);
    let radius = config.radius;
    let SpotWalk::Free(walk) = config.walk else {
        unreachable!("the ladder spot walks freely")
    };
    let mut rng = rng::stream(31, 0, 0);
    let mut state = SpotState::new(config, &silo, None, &mut rng).expect("valid");
    let fine = Normal::new(0.0, walk.sigma).expect("finite sigma");
    let top = height + radius + 1.0;
    let levels = (top / COUPLED_DZ).ceil() as usize + 16;
    // histograms[batch][rung][bin], and each rung's CPU seconds.
    let mut histograms = vec![vec![vec![0.0; 60]; steps.len()]; batches as usize];
    let mut seconds = vec![0.0; steps.len()];
    let mut increments = vec![0.0; levels];
    for batch in histograms.iter_mut() {
        for _ in 0..spots_per_batch {
            let x0 = 27.0 + 6.0 * rng.random::<f64>();
            for h in increments.iter_mut() {
                *h = fine.sample(&mut rng);
            }
            for (r, &m) in steps.iter().enumerate() {
                let dz = m as f64 * COUPLED_DZ;
                let hist = &mut batch[r];
                let ((), cpu_s) = cpu(|| {
                    let (mut x, mut z) = (x0, 0.0);
                    for block in increments.chunks_exact(m) {
                        let to_x = (x + block.iter().sum::<f64>()).clamp(0.0, 60.0);
                        let to_z = z + dz;
                        let mid = [0.5 * (x + to_x), 1.5, 0.5 * (z + to_z)];
                        if (mid[2] - height).abs() < 0.5 + radius + dz {
                            state.shift(mid, [to_x - x, 0.0, dz], |_, from, to| {
                                if (0.5 * (from[2] + to[2]) - height).abs() < 0.5 {
                                    hist[(0.5 * (from[0] + to[0])) as usize] += from[2] - to[2];
                                }
                            });
                        }
                        (x, z) = (to_x, to_z);
                        if z > top {
                            break;
                        }
                    }
                });
                seconds[r] += cpu_s;
            }
        }
    }
    let normalised = |h: &[f64]| -> Vec<f64> {
        let total: f64 = h.iter().sum();
        h.iter().map(|v| v / total).collect()
    };
    let n = batches as f64;
    let reference: Vec<f64> = (0..60)
        .map(|i| histograms.iter().map(|b| normalised(&b[0])[i]).sum::<f64>() / n)
        .collect();
    let norm = reference.iter().map(|v| v * v).sum::<f64>().sqrt();
    steps
        .iter()
        .enumerate()
        .map(|(r, &m)| {
            let diffs: Vec<Vec<f64>> = histograms
                .iter()
                .map(|b| {
                    let (p, q) = (normalised(&b[r]), normalised(&b[0]));
                    p.iter().zip(&q).map(|(a, b)| a - b).collect()
                })
                .collect();
            let (mut bias2, mut noise2) = (0.0, 0.0);
            for i in 0..60 {
                let mean = diffs.iter().map(|d| d[i]).sum::<f64>() / n;
                let var = diffs.iter().map(|d| (d[i] - mean).powi(2)).sum::<f64>() / (n - 1.0);
                bias2 += mean * mean;
                noise2 += var / n;
            }
            // E[mean^2] = bias^2 + var / n per bin: the noise is taken out of the estimate.
            (
                m as f64 * COUPLED_DZ,
                (bias2 - noise2).max(0.0).sqrt() / norm,
                noise2.sqrt() / norm,
                seconds[r],
            )
        })
        .collect()
}

/// The spot-model ladder.
pub fn spot_ladder() -> Vec<Rung> {
    let (reference, _) = spot_profile(0.05, 60_000, 99, true, false);
    let mut rungs = Vec::new();
    for dz in [0.8, 0.4, 0.2, 0.1] {
        let (p, seconds) = spot_profile(dz, 30_000, 1, true, false);
        rungs.push(Rung {
            model: "spot",
            variant: "dz at 3e4 spots".into(),
            setting: format!("dz = {dz} d"),
            seconds,
            error: relative_l2(&p, &reference),
            bias_only: false,
        });
    }
    for spots in [1_000u64, 3_000, 10_000, 30_000] {
        let (p, seconds) = spot_profile(0.2, spots, 2, true, false);
        rungs.push(Rung {
            model: "spot",
            variant: "spots at dz = 0.2 d".into(),
            setting: format!("{spots} spots"),
            seconds,
            error: relative_l2(&p, &reference),
            bias_only: false,
        });
    }
    for (dz, bias, noise, seconds) in spot_dz_bias(20_000, 10).into_iter().skip(1) {
        rungs.push(Rung {
            model: "spot",
            variant: "dz bias, coupled paths".into(),
            setting: format!("dz = {dz} d (noise {noise:.1e})"),
            seconds,
            error: bias,
            bias_only: true,
        });
    }
    rungs.extend(replica_rungs(
        "spot",
        "replicas of 3e3 spots, dz = 0.2 d",
        &reference,
        |seed| spot_profile(0.2, 3_000, 200 + seed, true, false),
    ));
    for (variant, frozen, constant) in [
        ("moving particles", false, false),
        ("constant occupancy", true, true),
    ] {
        let (p, seconds) = spot_profile(0.2, 30_000, 2, frozen, constant);
        rungs.push(Rung {
            model: "spot",
            variant: format!("{variant}, dz = 0.2 d"),
            setting: "30000 spots".into(),
            seconds,
            error: relative_l2(&p, &reference),
            bias_only: false,
        });
    }
    rungs
}

/// Marks the rungs on the Pareto front: no other rung is both cheaper and more accurate.
pub fn pareto(rungs: &[Rung]) -> Vec<bool> {
    rungs
        .iter()
        .map(|r| {
            !r.bias_only
                && !rungs
                    .iter()
                    .any(|o| !o.bias_only && o.seconds < r.seconds && o.error < r.error)
        })
        .collect()
}

/// Runs the ladders for `model` (`ckm`, `void`, `spot` or `all`), writes `ladder.csv` and
/// `ladder.svg` into `out`, and returns the table for stdout.
pub fn ladder(model: &str, out: &Path) -> Result<String> {
    let mut rungs = Vec::new();
    let all = model == "all";
    if !all && !["ckm", "void", "spot"].contains(&model) {
        return Err(Error::Invalid(crate::error::InvalidField::new(
            "--model",
            format!("unknown model {model:?}: use ckm, void, spot or all"),
        )));
    }
    if all || model == "ckm" {
        rungs.extend(ckm_ladder());
    }
    if all || model == "void" {
        rungs.extend(void_ladder());
    }
    if all || model == "spot" {
        rungs.extend(spot_ladder());
    }
    let mut text = String::new();
    let _ = writeln!(
        text,
        "{:>6} {:>34} {:>16} {:>12} {:>12} {:>7}",
        "model", "variant", "setting", "CPU s", "rel L2", "pareto (bias: a bias alone)"
    );
    let mut table = Table::new(
        "ladder",
        &[
            "model",
            "variant",
            "setting",
            "cpu_seconds",
            "error",
            "pareto",
        ],
    );
    let mut series: Vec<Series> = Vec::new();
    for m in ["ckm", "void", "spot"] {
        let of: Vec<Rung> = rungs.iter().filter(|r| r.model == m).cloned().collect();
        if of.is_empty() {
            continue;
        }
        let front = pareto(&of);
        let mut variants: Vec<String> = Vec::new();
        for r in &of {
            if !variants.contains(&r.variant) {
                variants.push(r.variant.clone());
            }
        }
        for v in &variants {
            let points = of
                .iter()
                .filter(|r| &r.variant == v)
                .map(|r| (r.seconds, r.error))
                .collect();
            let short = v
                .replace("crank-nicolson", "CN")
                .replace("backward-euler", "BE")
                .replace(", ", " ");
            let style = STYLES[series.len() % STYLES.len()];
            series.push(Series {
                label: format!("{m} {short}"),
                points,
                style,
                markers_only: false,
            });
        }
        let front_points: Vec<(f64, f64)> = {
            let mut p: Vec<(f64, f64)> = of
                .iter()
                .zip(&front)
                .filter(|(_, f)| **f)
                .map(|(r, _)| (r.seconds, r.error))
                .collect();
            p.sort_by(|a, b| a.0.total_cmp(&b.0));
            p
        };
        series.push(Series {
            label: format!("{m} Pareto front"),
            points: front_points,
            style: crate::report::svg::Style {
                colour: "#000000",
                dash: "1,1",
                marker: 4,
            },
            markers_only: true,
        });
        for (r, f) in of.iter().zip(&front) {
            let _ = writeln!(
                text,
                "{:>6} {:>34} {:>16} {:>12.3e} {:>12.3e} {:>7}",
                r.model,
                r.variant,
                r.setting,
                r.seconds,
                r.error,
                match (r.bias_only, *f) {
                    (true, _) => "bias",
                    (false, true) => "*",
                    (false, false) => "",
                }
            );
            table.rows.push(vec![
                r.model.into(),
                r.variant.clone(),
                r.setting.clone(),
                r.seconds.to_string(),
                r.error.to_string(),
                f.to_string(),
            ]);
        }
        // The cheapest route to each decade of error.
        for target in [1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6] {
            if let Some(best) = of
                .iter()
                .filter(|r| !r.bias_only && r.error <= target)
                .min_by(|a, b| a.seconds.total_cmp(&b.seconds))
            {
                let _ = writeln!(
                    text,
                    "{m}: cheapest to {target:.0e}: {} at {} ({:.3e} s)",
                    best.variant, best.setting, best.seconds
                );
            }
        }
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    crate::driver::write_csv(&out.join("ladder.csv"), &table)?;
    let chart = Chart {
        title: "Run time against error".into(),
        x_label: "CPU seconds".into(),
        y_label: "relative L2 error".into(),
        series,
        log_x: true,
        log_y: true,
    }
    .to_svg();
    let path = out.join("ladder.svg");
    std::fs::write(&path, &chart).map_err(|e| Error::io(&path, e))?;
    let png = crate::report::png::Renderer::new()
        .render(&chart)
        .map_err(|e| Error::io(out.join("ladder.png"), std::io::Error::other(e)))?;
    std::fs::write(out.join("ladder.png"), png)
        .map_err(|e| Error::io(out.join("ladder.png"), e))?;
    Ok(text)
}

/// The shipped thesis-2d scene: all three models, every score.
const SKIPPING_SCENE: &str = include_str!("../comparisons/thesis-2d.toml");

/// `siloflow bench skipping`: the thesis-2d comparison as shipped (mean flow, streamlines,
/// mixing, diffusivity) against the same scene asking for mean flow only, and, for the spot
/// model, mean flow only with spots kept to the top instead of retired above the highest
/// profile height. Writes `skipping.csv` into `out` and returns a table of CPU seconds per
/// model (all replicas) and their ratio to the full scene.
pub fn skipping(out: &Path) -> Result<String> {
    let full = crate::scene::Scene::parse(SKIPPING_SCENE, "thesis-2d.toml", "thesis-2d")?;
    let mut mean_flow = full.clone();
    mean_flow.compare.layer_thickness = None;
    mean_flow.compare.diffusion = None;
    mean_flow.compare.streamline_seeds = None;
    let mut kept = mean_flow.clone();
    for m in &mut kept.models {
        if let crate::scene::ModelConfig::Spot(c) = m {
            c.retire_early = false;
        }
    }
    let variants = [
        ("everything", &full),
        ("mean flow only", &mean_flow),
        ("mean flow only, spots kept to the top", &kept),
    ];
    let mut seconds = Vec::new();
    for (name, scene) in variants {
        let c = crate::compare::compare(scene, scene.seed, 2, false)?;
        let per_model: Vec<(String, f64)> = scene
            .models
            .iter()
            .enumerate()
            .map(|(m, model)| {
                let cpu = c
                    .runs
                    .iter()
                    .filter(|(k, _, _)| *k == m)
                    .map(|(_, _, r)| r.cpu_seconds)
                    .sum();
                (model.name().to_string(), cpu)
            })
            .collect();
        seconds.push((name, per_model));
    }
    let mut text = String::new();
    let _ = writeln!(
        text,
        "{:>8} {:>40} {:>10} {:>10}",
        "model", "asks for", "CPU s", "saving"
    );
    let mut table = Table::new(
        "skipping",
        &["model", "variant", "cpu_seconds", "ratio_to_everything"],
    );
    for (m, (model, everything)) in seconds[0].1.iter().enumerate() {
        for (variant, per_model) in &seconds {
            let cpu = per_model[m].1;
            let is_spot = matches!(full.models[m], crate::scene::ModelConfig::Spot(_));
            if variant.contains("kept") && !is_spot {
                continue;
            }
            let _ = writeln!(
                text,
                "{model:>8} {variant:>40} {cpu:>10.3} {:>9.2}x",
                everything / cpu
            );
            table.rows.push(vec![
                model.clone(),
                variant.to_string(),
                cpu.to_string(),
                (everything / cpu).to_string(),
            ]);
        }
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    crate::driver::write_csv(&out.join("skipping.csv"), &table)?;
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rung(seconds: f64, error: f64) -> Rung {
        Rung {
            model: "ckm",
            variant: "v".into(),
            setting: String::new(),
            seconds,
            error,
            bias_only: false,
        }
    }

    #[test]
    fn pareto_front_keeps_only_undominated_rungs() {
        let rungs = [
            rung(1.0, 1e-2),
            rung(2.0, 1e-3),
            rung(3.0, 2e-3),
            rung(0.5, 5e-2),
        ];
        assert_eq!(pareto(&rungs), vec![true, true, false, true]);
        // A bias-only rung is never on the front and hides no rung.
        let mut with_bias = rungs.to_vec();
        with_bias.push(Rung {
            bias_only: true,
            ..rung(0.1, 1e-6)
        });
        assert_eq!(pareto(&with_bias), vec![true, true, false, true, false]);
    }

    #[test]
    fn coupled_dz_rungs_share_their_paths() {
        // With shared paths the finest rung is its own reference exactly, and a coarse rung's
        // difference is small: the coupling works (a few hundred spots suffice to see it).
        let rungs = spot_dz_bias(300, 4);
        assert_eq!((rungs[0].1, rungs[0].2), (0.0, 0.0));
        for &(dz, bias, noise, _) in &rungs[1..] {
            assert!(
                bias.is_finite() && noise > 0.0 && noise < 0.05,
                "dz {dz}: {bias} {noise}"
            );
        }
    }

    #[test]
    fn unknown_model_is_refused_by_name() {
        let err = ladder("dem", Path::new("unused")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "--model: unknown model \"dem\": use ckm, void, spot or all"
        );
    }
}
