//! `siloflow check ckm`: the finite-difference methods against the exact solution.
//!
//! The benchmark case (issue 2): 2D, W = 40 d, b = 1.3 d, a 6 d slot in the middle, started
//! from the exact solution at z = 1 d, error = relative L2 at z = 40 d; and 3D, 40 x 40 d with
//! a 6 x 6 d orifice. Orders are measured against the right reference: space order against
//! the exact solution using the grid's own time-exact (semi-discrete) solution, so no z-error
//! enters; z orders against that semi-discrete solution, so no space error enters.

use super::CheckReport;
use crate::models::ckm::blaw::BLaw;
use crate::models::ckm::exact::{ExactProfile, Source1d};
use crate::models::ckm::fd::{FdMethod, Grid, Implicit1d, Marcher, evolve_semidiscrete};
use crate::models::ckm::orifice_cell_averages;
use crate::silo::{Orifice, Silo};
use std::fmt::Write;
use std::time::Instant;

/// Width of the benchmark silo (d).
pub const WIDTH: f64 = 40.0;
/// Kinematic parameter of the benchmark (d).
pub const B: f64 = 1.3;
/// Orifice width of the benchmark (d).
pub const ORIFICE: f64 = 6.0;
/// Start height of the benchmark (d).
pub const Z_START: f64 = 1.0;
/// Height at which the error is measured (d).
pub const Z_END: f64 = 40.0;

/// The exact benchmark solution, 2D or (with `three_d`) the 40 x 40 d box.
pub fn case_profile(three_d: bool) -> ExactProfile {
    let interval = Source1d::Interval {
        lo: 0.5 * (WIDTH - ORIFICE),
        hi: 0.5 * (WIDTH + ORIFICE),
    };
    ExactProfile {
        x: interval,
        y: if three_d { interval } else { Source1d::Uniform },
        width: WIDTH,
        thickness: WIDTH,
        scale: 1.0,
    }
}

/// A square-celled grid with `n` cells across (and through, in 3D) the benchmark box.
pub fn case_grid(n: usize, three_d: bool) -> Grid {
    let h = WIDTH / n as f64;
    Grid {
        nx: n,
        ny: if three_d { n } else { 1 },
        dx: h,
        dy: if three_d { h } else { 1.0 },
    }
}

/// The exact solution at the cell centres of `grid` at height `z` (d).
pub fn exact_on(grid: Grid, profile: &ExactProfile, z: f64) -> Vec<f64> {
    let xs: Vec<f64> = (0..grid.nx).map(|i| grid.x(i)).collect();
    let ys: Vec<f64> = (0..grid.ny).map(|j| grid.y(j)).collect();
    profile.on_grid(&xs, &ys, B * z)
}

/// Relative L2 distance `|a - b| / |b|`.
pub fn relative_l2(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

/// One benchmark run: the solution at `Z_END` and the number of z-steps.
pub fn run_case(method: FdMethod, grid: Grid, dz: f64) -> (Vec<f64>, u64) {
    let mut v = exact_on(grid, &case_profile(grid.is_3d()), Z_START);
    let mut marcher = Marcher::new(grid, method, 0).expect("method matches dimension");
    let work = marcher
        .march(
            &mut v,
            &BLaw::Constant(B),
            Z_START,
            Z_END,
            dz,
            false,
            |_, _| {},
        )
        .expect("dz is stable for the method");
    (v, work.steps)
}

/// One benchmark run of the fourth-order compact scheme with Richardson-extrapolated
/// Crank-Nicolson steps ([`crate::models::ckm::compact`]): the solution at `Z_END` and the
/// z-steps taken in all (three marches: `n` steps of `dz` and `2 n` of `dz / 2`). The exact
/// start data are included, as in [`run_case`].
pub fn run_compact(grid: Grid, dz: f64) -> (Vec<f64>, u64) {
    let mut v = exact_on(grid, &case_profile(grid.is_3d()), Z_START);
    let steps = ((Z_END - Z_START) / dz).ceil().max(1.0) as usize;
    crate::models::ckm::compact::march(&mut v, grid, false, B * (Z_END - Z_START), steps);
    (v, 3 * steps as u64)
}

/// Median wall time (s) of `f`, over at least 5 runs and at least 50 ms in total.
pub fn median_seconds(mut f: impl FnMut()) -> f64 {
    let mut times = Vec::new();
    let begun = Instant::now();
    while times.len() < 5 || (begun.elapsed().as_secs_f64() < 0.05 && times.len() < 1000) {
        let t = Instant::now();
        f();
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

fn order(coarse: f64, fine: f64, ratio: f64) -> f64 {
    (coarse / fine).ln() / ratio.ln()
}

/// The z-step each method uses in the run-time table: the explicit method at 0.9 of its
/// stability limit, the implicit ones at `dz = dx`.
pub fn table_dz(method: FdMethod, grid: Grid) -> f64 {
    match method {
        FdMethod::Explicit => 0.9 * Marcher::explicit_limit(grid, B),
        _ => grid.dx,
    }
}

/// Measured figures of the check, for tests and benchmarks to read.
#[derive(Debug, Clone, Default)]
pub struct CkmFigures {
    /// Observed space order (finest pair).
    pub space_order: f64,
    /// Observed z order of backward Euler (finest pair).
    pub be_order: f64,
    /// Observed z order of Crank-Nicolson (finest pair).
    pub cn_order: f64,
    /// Observed order of 3D ADI at dz = dx (finest pair).
    pub adi_order: f64,
    /// Largest relative flux drift over 10^4 steps, any method.
    pub flux_drift: f64,
    /// Smallest value from backward Euler on top-hat data with a large step.
    pub be_min: f64,
    /// Crank-Nicolson undershoot on the top-hat without / with the Rannacher start-up.
    pub cn_undershoot: [f64; 2],
    /// Whether the explicit method refused an unstable step, naming the limit.
    pub explicit_refused: bool,
    /// Observed order of the mapped finite volumes in the cylinder against the series
    /// (finest pair).
    pub cylinder_order: f64,
    /// Observed order against the hoppers' similarity solution (the cone's finest pair, the
    /// wedge's before it).
    pub hopper_order: f64,
    /// Largest relative discharge drift of the mapped finite volumes, any shape.
    pub shape_flux_drift: f64,
}

/// Runs the whole check. `quick` skips the timing table (for tests).
pub fn run(quick: bool) -> (CheckReport, CkmFigures) {
    let mut out = String::new();
    let mut fig = CkmFigures::default();
    space_order(&mut out, &mut fig);
    z_orders(&mut out, &mut fig);
    flux_drift_2d(&mut out, &mut fig);
    flux_drift_3d(&mut out, &mut fig);
    top_hats(&mut out, &mut fig);
    explicit_refusal(&mut out, &mut fig);
    adi_3d(&mut out, &mut fig, quick);
    super::ckm_shapes::run(&mut out, &mut fig);
    if !quick {
        timing_table(&mut out);
    }
    let passed = verdict(&mut out, &fig);
    (CheckReport { text: out, passed }, fig)
}

/// The 2D benchmark's slot silo (100 d high), centred, `half_width` (d) each side.
fn slot_silo(half_width: f64) -> Silo {
    Silo::new(
        WIDTH,
        None,
        100.0,
        Orifice::Slot {
            center_x: 20.0,
            half_width,
        },
    )
    .expect("valid")
}

/// Space order: the grid's time-exact solution against the exact one.
fn space_order(out: &mut String, fig: &mut CkmFigures) {
    let profile = case_profile(false);
    let reference_2d = |n: usize| exact_on(case_grid(n, false), &profile, Z_END);
    let _ = writeln!(
        out,
        "space order (semi-discrete, exact in z) at z = {Z_END} d, 2D W = {WIDTH} d, b = {B} d, orifice {ORIFICE} d, from the exact solution at z = {Z_START} d"
    );
    let _ = writeln!(out, "{:>8} {:>12} {:>8}", "cells", "rel L2", "order");
    let mut prev: Option<f64> = None;
    for n in [50, 100, 200, 400, 800] {
        let grid = case_grid(n, false);
        let mut v = exact_on(grid, &profile, Z_START);
        evolve_semidiscrete(&mut v, grid, B * (Z_END - Z_START));
        let e = relative_l2(&v, &reference_2d(n));
        let o = prev.map_or(f64::NAN, |p| order(p, e, 2.0));
        fig.space_order = o;
        let _ = writeln!(out, "{n:>8} {e:>12.3e} {o:>8.3}");
        prev = Some(e);
    }
}

/// z orders of backward Euler and Crank-Nicolson against the semi-discrete solution on
/// one grid.
fn z_orders(out: &mut String, fig: &mut CkmFigures) {
    let profile = case_profile(false);
    let n = 400;
    let grid = case_grid(n, false);
    let mut semi = exact_on(grid, &profile, Z_START);
    evolve_semidiscrete(&mut semi, grid, B * (Z_END - Z_START));
    let _ = writeln!(
        out,
        "\nz order against the semi-discrete solution, {n} cells"
    );
    let _ = writeln!(
        out,
        "{:>16} {:>8} {:>12} {:>8}",
        "method", "dz [d]", "rel L2", "order"
    );
    for method in [FdMethod::BackwardEuler, FdMethod::CrankNicolson] {
        let mut prev: Option<f64> = None;
        for dz in [1.0, 0.5, 0.25, 0.125] {
            let e = relative_l2(&run_case(method, grid, dz).0, &semi);
            let o = prev.map_or(f64::NAN, |p| order(p, e, 2.0));
            if method == FdMethod::BackwardEuler {
                fig.be_order = o;
            } else {
                fig.cn_order = o;
            }
            let _ = writeln!(out, "{:>16} {dz:>8} {e:>12.3e} {o:>8.3}", method.name());
            prev = Some(e);
        }
    }
}

/// Flux over 10^4 steps from the discontinuous orifice data, 2D methods.
fn flux_drift_2d(out: &mut String, fig: &mut CkmFigures) {
    let silo = slot_silo(3.0);
    let grid = case_grid(400, false);
    let _ = writeln!(
        out,
        "\nflux drift over 10^4 steps from the orifice (400 cells)"
    );
    for method in [
        FdMethod::Explicit,
        FdMethod::BackwardEuler,
        FdMethod::CrankNicolson,
    ] {
        let mut v = orifice_cell_averages(&silo, grid);
        let q0 = grid.flux(&v);
        let dz = match method {
            FdMethod::Explicit => 0.9 * Marcher::explicit_limit(grid, B),
            _ => 0.01,
        };
        let mut m = Marcher::new(grid, method, 2).expect("2D method");
        m.march(
            &mut v,
            &BLaw::Constant(B),
            0.0,
            1e4 * dz,
            dz,
            true,
            |_, _| {},
        )
        .expect("stable");
        let drift = ((grid.flux(&v) - q0) / q0).abs();
        fig.flux_drift = fig.flux_drift.max(drift);
        let _ = writeln!(
            out,
            "{:>16} dz = {dz:.3e} d: |dQ/Q| = {drift:.2e}",
            method.name()
        );
    }
}

/// Flux over 10^4 steps from the discontinuous orifice data, 3D methods.
fn flux_drift_3d(out: &mut String, fig: &mut CkmFigures) {
    let grid3 = case_grid(40, true);
    let silo3 = Silo::new(
        WIDTH,
        Some(WIDTH),
        100.0,
        Orifice::Rect {
            center_x: 20.0,
            center_y: 20.0,
            half_x: 3.0,
            half_y: 3.0,
        },
    )
    .expect("valid");
    for method in [FdMethod::BackwardEuler, FdMethod::Adi] {
        let mut v = orifice_cell_averages(&silo3, grid3);
        let q0 = grid3.flux(&v);
        let mut m = Marcher::new(grid3, method, 2).expect("3D method");
        m.march(
            &mut v,
            &BLaw::Constant(B),
            0.0,
            1e4 * 0.05,
            0.05,
            true,
            |_, _| {},
        )
        .expect("stable");
        let drift = ((grid3.flux(&v) - q0) / q0).abs();
        fig.flux_drift = fig.flux_drift.max(drift);
        let _ = writeln!(
            out,
            "{:>16} 3D 40x40, dz = 0.05 d: |dQ/Q| = {drift:.2e}",
            method.name()
        );
    }
}

/// Positivity and ringing on top-hats with large steps: a 6 d orifice on 100 cells and a
/// 0.2 d one (two cells) on 400, at r = b dz / dx^2 of 2, 10 and 100, 20 steps each.
fn top_hats(out: &mut String, fig: &mut CkmFigures) {
    let _ = writeln!(
        out,
        "\ntop-hat orifice, 20 steps: smallest v (negative = undershoot), in units of v0"
    );
    let _ = writeln!(
        out,
        "{:>8} {:>10} {:>6} {:>14} {:>14} {:>14}",
        "cells", "orifice", "r", "BE", "CN", "CN+Rannacher"
    );
    fig.be_min = f64::INFINITY;
    for (cells, orifice) in [(100usize, 6.0), (400, 0.2)] {
        let grid = case_grid(cells, false);
        let slot = slot_silo(0.5 * orifice);
        let top_hat = orifice_cell_averages(&slot, grid);
        for r in [2.0, 10.0, 100.0] {
            let dz = r * grid.dx * grid.dx / B;
            let min_after = |method: FdMethod, rannacher: usize| {
                let mut v = top_hat.clone();
                let mut m = Marcher::new(grid, method, rannacher).expect("2D method");
                let mut lowest = f64::INFINITY;
                m.march(
                    &mut v,
                    &BLaw::Constant(B),
                    0.0,
                    20.0 * dz,
                    dz,
                    true,
                    |_, v| {
                        lowest = lowest.min(v.iter().copied().fold(f64::INFINITY, f64::min));
                    },
                )
                .expect("implicit");
                lowest
            };
            let be = min_after(FdMethod::BackwardEuler, 0);
            let cn = min_after(FdMethod::CrankNicolson, 0);
            let rannacher = min_after(FdMethod::CrankNicolson, 2);
            fig.be_min = fig.be_min.min(be);
            fig.cn_undershoot[0] = fig.cn_undershoot[0].max(-cn);
            fig.cn_undershoot[1] = fig.cn_undershoot[1].max(-rannacher);
            let _ = writeln!(
                out,
                "{cells:>8} {orifice:>8} d {r:>6} {be:>14.3e} {cn:>14.3e} {rannacher:>14.3e}"
            );
        }
    }
    let _ = writeln!(
        out,
        "  worst undershoot: {:.3e} v0 without the start-up, {:.3e} v0 with it (2 steps of 2 BE half-steps)",
        fig.cn_undershoot[0], fig.cn_undershoot[1]
    );
}

/// The explicit method asked for a step past its stability limit must refuse it.
fn explicit_refusal(out: &mut String, fig: &mut CkmFigures) {
    let silo = slot_silo(3.0);
    let grid = case_grid(400, false);
    let top_hat = orifice_cell_averages(&silo, grid);

    let mut m = Marcher::new(grid, FdMethod::Explicit, 0).expect("2D");
    let refusal = m.march(
        &mut top_hat.clone(),
        &BLaw::Constant(B),
        0.0,
        1.0,
        0.1,
        true,
        |_, _| {},
    );
    fig.explicit_refused = refusal
        .as_ref()
        .is_err_and(|e| e.problem.contains("largest stable step is"));
    let _ = writeln!(
        out,
        "  explicit with dz = 0.1 d: {}",
        refusal.err().map_or("accepted (wrong)".into(), |e| format!(
            "refused: {}",
            e.problem
        ))
    );
}

/// 3D ADI against the exact rectangular-orifice solution; `quick` skips its timings.
fn adi_3d(out: &mut String, fig: &mut CkmFigures, quick: bool) {
    let profile3 = case_profile(true);
    let _ = writeln!(
        out,
        "\n3D 40 x 40 d, 6 x 6 d orifice, ADI (Peaceman-Rachford), dz = dx, error at z = {Z_END} d"
    );
    let _ = writeln!(
        out,
        "{:>8} {:>12} {:>8} {:>10} {:>14}",
        "cells", "rel L2", "order", "ms", "ns/pt/step"
    );
    let mut prev: Option<f64> = None;
    for n in [25, 50, 100, 200] {
        let grid = case_grid(n, true);
        let dz = grid.dx;
        let (v, steps) = run_case(FdMethod::Adi, grid, dz);
        let e = relative_l2(&v, &exact_on(grid, &profile3, Z_END));
        let o = prev.map_or(f64::NAN, |p| order(p, e, 2.0));
        fig.adi_order = o;
        let secs = if quick {
            f64::NAN
        } else {
            median_seconds(|| {
                run_case(FdMethod::Adi, grid, dz);
            })
        };
        let _ = writeln!(
            out,
            "{n:>8} {e:>12.3e} {o:>8.3} {:>10.3} {:>14.2}",
            secs * 1e3,
            secs * 1e9 / (steps as f64 * grid.len() as f64)
        );
        prev = Some(e);
    }
}

/// Writes the verdict line and returns whether every criterion held.
fn verdict(out: &mut String, fig: &CkmFigures) -> bool {
    let checks = [
        ("space order 2", (fig.space_order - 2.0).abs() < 0.1),
        ("backward Euler z order 1", (fig.be_order - 1.0).abs() < 0.1),
        ("Crank-Nicolson z order 2", (fig.cn_order - 2.0).abs() < 0.1),
        ("ADI order 2", (fig.adi_order - 2.0).abs() < 0.1),
        ("flux conserved to 1e-12", fig.flux_drift < 1e-12),
        ("backward Euler non-negative", fig.be_min >= 0.0),
        (
            "Rannacher bounds the undershoot below 1e-6",
            fig.cn_undershoot[1] < 1e-6,
        ),
        ("explicit refuses an unstable step", fig.explicit_refused),
        (
            "cylinder order 2 against the series",
            (fig.cylinder_order - 2.0).abs() < 0.1,
        ),
        (
            "hoppers' order 2 against the similarity solution",
            (fig.hopper_order - 2.0).abs() < 0.1,
        ),
        (
            "discharge kept to 1e-12 in every shape",
            fig.shape_flux_drift < 1e-12,
        ),
    ];
    let failed: Vec<&str> = checks.iter().filter(|c| !c.1).map(|c| c.0).collect();
    let passed = failed.is_empty();
    let _ = writeln!(
        out,
        "\n{} ckm space order {:.3}, BE {:.3}, CN {:.3}, ADI {:.3}, flux drift {:.1e}, cylinder order {:.3}, hoppers {:.3}, shapes' discharge drift {:.1e}{}",
        if passed { "PASS" } else { "FAIL" },
        fig.space_order,
        fig.be_order,
        fig.cn_order,
        fig.adi_order,
        fig.flux_drift,
        fig.cylinder_order,
        fig.hopper_order,
        fig.shape_flux_drift,
        if passed {
            String::new()
        } else {
            format!("; failed: {}", failed.join(", "))
        }
    );
    passed
}

/// Run time against error for each method on the 2D case, and the Thomas-sweep floor.
fn timing_table(out: &mut String) {
    let profile = case_profile(false);
    let _ = writeln!(
        out,
        "\nrun time against error, 2D case (median wall time, release build)"
    );
    let _ = writeln!(
        out,
        "{:>16} {:>7} {:>10} {:>8} {:>12} {:>10} {:>12}",
        "method", "cells", "dz [d]", "steps", "rel L2", "ms", "ns/pt/step"
    );
    for method in [
        FdMethod::Explicit,
        FdMethod::BackwardEuler,
        FdMethod::CrankNicolson,
    ] {
        for n in [50, 100, 200, 400, 800, 1600, 3200] {
            if method == FdMethod::Explicit && n > 1600 {
                continue;
            }
            let grid = case_grid(n, false);
            let dz = table_dz(method, grid);
            let (v, steps) = run_case(method, grid, dz);
            let e = relative_l2(&v, &exact_on(grid, &profile, Z_END));
            let secs = median_seconds(|| {
                std::hint::black_box(run_case(method, grid, dz));
            });
            let _ = writeln!(
                out,
                "{:>16} {n:>7} {dz:>10.3e} {steps:>8} {e:>12.3e} {:>10.3} {:>12.2}",
                method.name(),
                secs * 1e3,
                secs * 1e9 / (steps as f64 * n as f64)
            );
        }
    }
    let n = 3200;
    let solver = Implicit1d::new(n, 0.5 * B * 0.0125 / (0.0125 * 0.0125));
    let mut v = exact_on(case_grid(n, false), &profile, Z_START);
    let reps = 200;
    let thomas = median_seconds(|| {
        for _ in 0..reps {
            solver.solve(&mut v);
        }
    });
    let mut scratch = vec![0.0; n];
    let cn = median_seconds(|| {
        for _ in 0..reps {
            solver.apply(&mut v, B / 0.0125, &mut scratch);
        }
    });
    let _ = writeln!(
        out,
        "\nfloor, {n} cells: Thomas sweep {:.2} ns/pt, Crank-Nicolson step {:.2} ns/pt ({:.2}x the sweep)",
        thomas * 1e9 / (reps * n) as f64,
        cn * 1e9 / (reps * n) as f64,
        cn / thomas
    );
}
