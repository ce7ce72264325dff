//! The CKM ladder: finite-difference methods and grids on the foundation benchmark
//! (Crank-Nicolson on cells and dz multiples finer than powers of two, the fourth-order
//! compact scheme), and Crank-Nicolson with a height-varying `b` against its exact solution.

use super::Rung;
use crate::check::ckm::{
    B, Z_END, Z_START, case_grid, case_profile, exact_on, median_seconds, relative_l2, run_case,
    run_compact,
};
use crate::models::ckm::blaw::BLaw;
use crate::models::ckm::fd::{FdMethod, Grid, Marcher};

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
    // Cells on a grid of ratio ~2^(1/4) (not only powers of two: the cheapest route to an
    // error usually falls between them), dz on a finer grid of multiples of dx too.
    const CELLS: [usize; 25] = [
        50, 60, 70, 85, 100, 120, 140, 170, 200, 240, 280, 340, 400, 480, 560, 680, 800, 940, 1130,
        1350, 1600, 1900, 2260, 2700, 3200,
    ];
    for n in CELLS {
        let grid = case_grid(n, false);
        let power_of_two = (n / 50).is_power_of_two() && n % 50 == 0;
        for k in [1.0, 2.0, 3.0, 4.0, 6.0, 8.0] {
            push(
                format!("crank-nicolson, dz = {k} dx"),
                format!("{n} cells"),
                FdMethod::CrankNicolson,
                grid,
                k * grid.dx,
            );
        }
        if !power_of_two {
            continue;
        }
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
    }
    // The fourth-order compact scheme with Richardson-extrapolated Crank-Nicolson steps.
    for n in [
        10, 12, 14, 17, 20, 24, 28, 34, 40, 48, 56, 68, 80, 96, 112, 136, 160, 200,
    ] {
        let grid = case_grid(n, false);
        for k in [1.0, 2.0, 4.0, 8.0] {
            let dz = k * grid.dx;
            let (v, _) = run_compact(grid, dz);
            let error = relative_l2(&v, &exact_on(grid, &profile, Z_END));
            let seconds = median_seconds(|| {
                std::hint::black_box(run_compact(grid, dz));
            });
            rungs.push(Rung {
                model: "ckm",
                variant: format!("compact-4, dz = {k} dx"),
                setting: format!("{n} cells"),
                seconds,
                error,
                bias_only: false,
            });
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
