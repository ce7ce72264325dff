//! `siloflow check walks`: every spot walk and calibration against its target b, measured
//! from 10^5 free spot paths (no walls), with a 95 % confidence interval; and the thesis's
//! settings shown to give b/3 (CD) and 3b (CBN at gamma = 0.5, step-variance calibration).

use super::CheckReport;
use crate::models::spot::walk::{Calibration, Walk, WalkKind};
use crate::rng;
use std::fmt::Write;

/// Paths per walk.
pub const PATHS: usize = 400_000;

/// b (d) measured from `paths` free paths of `walk` and the half-width of its 95 % CI (d).
/// From the mean squared displacement after `n` steps, `MSD = 2 axes b dz n - offset`, where a
/// stationary AR(1) has the known start-up offset `2 gamma (1 - gamma^n) / (1 - gamma)^2
/// sigma^2` per axis (zero for uncorrelated walks); `n` is 40 or 20 correlation times.
pub fn measure(walk: &Walk, paths: usize, seed: u64) -> (f64, f64) {
    let gamma = match walk.kind {
        WalkKind::Cbn { gamma } => gamma,
        _ => 0.0,
    };
    let steps = if gamma > 0.0 {
        (20.0 / (1.0 - gamma)).ceil() as usize
    } else {
        40
    };
    let mut rng = rng::stream(seed, 0, 0);
    let (mut sum, mut sum2) = (0.0, 0.0);
    for _ in 0..paths {
        let mut h = walk.first(&mut rng);
        let mut pos = h;
        for _ in 1..steps {
            h = walk.next(h, &mut rng);
            pos = [pos[0] + h[0], pos[1] + h[1]];
        }
        let r2 = pos[0].powi(2) + pos[1].powi(2);
        sum += r2;
        sum2 += r2 * r2;
    }
    let n = paths as f64;
    let mean = sum / n;
    let sd = ((sum2 / n - mean * mean) * n / (n - 1.0)).sqrt();
    let offset = if gamma > 0.0 {
        let s2 = walk.sigma * walk.sigma;
        walk.axes as f64 * 2.0 * gamma * (1.0 - gamma.powi(steps as i32)) / (1.0 - gamma).powi(2)
            * s2
    } else {
        0.0
    };
    let scale = 1.0 / (2.0 * walk.axes as f64 * steps as f64 * walk.dz);
    ((mean + offset) * scale, 1.96 * sd / n.sqrt() * scale)
}

/// Runs the check.
pub fn run() -> CheckReport {
    let mut out = String::new();
    let b = 0.65;
    let dz = 1.0 / 6.0;
    let _ = writeln!(
        out,
        "spot walks against their target b, {PATHS} free paths each (95 % CI); dz = {dz:.4} d unless stated; pass: within 2 % and 5 SE"
    );
    let _ = writeln!(
        out,
        "{:>36} {:>5} {:>10} {:>10} {:>22} {:>9}",
        "walk", "axes", "aimed b", "target b", "measured b", "deviation"
    );
    let cases: Vec<(String, Walk, f64, f64)> = {
        let mut v = Vec::new();
        for axes in [1usize, 2] {
            for (label, kind, cal, factor) in [
                ("BN", WalkKind::Bn, Calibration::LongRun, 1.0),
                (
                    "CD, corrected rho = sqrt(12 b dz)",
                    WalkKind::Cd,
                    Calibration::LongRun,
                    1.0,
                ),
                (
                    "CD, thesis rho = sqrt(4 b dz)",
                    WalkKind::Cd,
                    Calibration::Thesis,
                    1.0 / 3.0,
                ),
                (
                    "CBN 0.5, long-run calibration",
                    WalkKind::Cbn { gamma: 0.5 },
                    Calibration::LongRun,
                    1.0,
                ),
                (
                    "CBN 0.5, thesis step variance",
                    WalkKind::Cbn { gamma: 0.5 },
                    Calibration::StepVariance,
                    3.0,
                ),
                (
                    "CBN 0.9, long-run calibration",
                    WalkKind::Cbn { gamma: 0.9 },
                    Calibration::LongRun,
                    1.0,
                ),
            ] {
                v.push((
                    label.to_string(),
                    Walk::calibrated(kind, b, dz, cal, axes),
                    b,
                    b * factor,
                ));
            }
        }
        // A correlation length instead of gamma: gamma = exp(-dz / l_c) with l_c = 0.5 d.
        let lc_walk = Walk::calibrated(
            WalkKind::Cbn {
                gamma: (-0.05f64 / 0.5).exp(),
            },
            b,
            0.05,
            Calibration::LongRun,
            2,
        );
        v.push(("CBN, l_c = 0.5 d at dz = 0.05 d".into(), lc_walk, b, b));
        let rycroft = Walk::rycroft_2010();
        v.push((
            "discrete (+-0.676, +-0.676, 0.1) d".into(),
            rycroft,
            f64::NAN,
            0.676 * 0.676 / 0.2,
        ));
        v
    };
    let mut passed = true;
    let mut worst: f64 = 0.0;
    for (k, (label, walk, aimed, target)) in cases.iter().enumerate() {
        let (measured, ci) = measure(walk, PATHS, 300 + k as u64);
        let dev = (measured - target) / target;
        let model = (walk.b_long_run() - target).abs() / target;
        // Within 2 %, and consistent with the target to 5 standard errors (the SE is ~0.2 %
        // in 1D with 4e5 paths, so a true calibration fails either with p < 1e-6).
        let ok = dev.abs() < 0.02 && dev.abs() * target < 5.0 * ci / 1.96 && model < 1e-12;
        passed &= ok;
        worst = worst.max(dev.abs());
        let aimed = if aimed.is_nan() {
            "-".to_string()
        } else {
            format!("{aimed:.5}")
        };
        let _ = writeln!(
            out,
            "{label:>36} {:>5} {aimed:>10} {target:>10.5} {measured:>11.5} +- {ci:.5} {:>8.2}%{}",
            walk.axes,
            100.0 * dev,
            if ok { "" } else { "  <- off" }
        );
    }
    let _ = writeln!(
        out,
        "(target = what the calibration gives: the thesis's CD settings give b/3 and its step-variance CBN at gamma = 0.5 gives 3b)"
    );
    let _ = writeln!(
        out,
        "\n{} walks: {} walks, largest deviation from target {:.2} %",
        if passed { "PASS" } else { "FAIL" },
        cases.len(),
        100.0 * worst
    );
    CheckReport { text: out, passed }
}
