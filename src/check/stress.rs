//! `siloflow check stress-field`: the limit-state stress field of a quasi-2D slab (phi = 30, phi_w =
//! 20 degrees) against its known cases: Janssen's saturated state in closed form, kept by the
//! method of characteristics with its order of convergence measured; a march from a free
//! surface under a small surcharge that saturates to it, beside Janssen's slice balance; and
//! the weight balance (walls' shear plus the level's vertical stress carry the column) at every
//! depth, which holds for any correct solution.

use super::CheckReport;
use crate::models::sfr::stress::{
    LimitState, Material, Mohr, march, rankine_active, saturated, saturated_mean_vertical_stress,
};
use std::fmt::Write;

/// The material of the check: phi = 30 degrees, phi_w = 20 degrees (design.md 3.1).
fn material() -> Material {
    Material::from_degrees(30.0, 20.0).expect("the check's material is valid")
}

/// Runs the check.
pub fn run() -> CheckReport {
    let m = material();
    let mut text = String::new();
    let mut passed = true;
    let _ = writeln!(
        text,
        "limit-state stress of a quasi-2D slab, phi = 30 deg, phi_w = 20 deg, stresses in rho_b g d, active state"
    );
    saturated_closed_form(&m, &mut text);
    let (kept, worst_order, finest) = march_keeps_saturation(&m, &mut text);
    passed &= kept;
    // The free surface in the march's 10 d slab.
    passed &= from_free_surface(&m, 10.0, &mut text);
    let _ = writeln!(
        text,
        "{} stress-field: the saturated state kept at order {worst_order:.2} (criterion 1.8) to {:.1e} in P at 80 cells",
        if passed { "PASS" } else { "FAIL" },
        finest.0
    );
    CheckReport { text, passed }
}

/// Part 1: Janssen's saturated state in closed form (W = 40 d, the DEM's silo), into `text`.
fn saturated_closed_form(m: &Material, text: &mut String) {
    let mu_w = m.wall_friction.tan();
    let w = 40.0;
    let centre = m.components(saturated(m, LimitState::Active, w, 0.5 * w).expect("yield"));
    let wall = saturated(m, LimitState::Active, w, 0.0).expect("yield");
    let mean = saturated_mean_vertical_stress(m, w);
    let k_eff = centre[0] / mean;
    let _ = writeln!(
        text,
        "Janssen's saturated state, W = {w} d: s_xx = W/(2 mu_w) = {:.3}, s_zz centre {:.3}, wall {:.3}, mean {:.3} (K_eff {:.4}; Janssen sigma_inf = W/(2 mu_w K_eff) = {:.3}); psi at the wall {:.2} deg (wall friction rule {:.2} deg)",
        centre[0],
        centre[1],
        m.components(wall)[1],
        mean,
        k_eff,
        w / (2.0 * mu_w * k_eff),
        wall.psi.to_degrees(),
        m.wall_psi(LimitState::Active, true).to_degrees()
    );
}

/// Part 2: the march keeps the saturated state; its error and order over grids, into
/// `text`. Returns whether it is kept, the worst observed order and the finest grid's errors
/// `(P, s)`.
fn march_keeps_saturation(m: &Material, text: &mut String) -> (bool, f64, (f64, f64)) {
    let (w, depth) = (10.0, 20.0);
    let _ = writeln!(
        text,
        "the saturated state marched {depth} d down a {w} d slab (dz = dx): largest error at the last level"
    );
    let _ = writeln!(
        text,
        "{:>8} {:>14} {:>8} {:>14} {:>8}",
        "cells", "P (relative)", "order", "psi (rad)", "order"
    );
    let mut previous: Option<(f64, f64)> = None;
    let mut failed = false;
    let mut worst_order = f64::INFINITY;
    let mut finest = (0.0, 0.0);
    for cells in [10, 20, 40, 80] {
        let exact = |x| saturated(m, LimitState::Active, w, x).expect("yield");
        let field = match march(m, w, cells, w / cells as f64, depth, exact) {
            Ok(f) => f,
            Err(e) => {
                let _ = writeln!(text, "{cells:>8} march failed: {e}");
                failed = true;
                continue;
            }
        };
        let last = field.levels.last().expect("levels");
        let (ep, es) = field
            .x
            .iter()
            .zip(last)
            .fold((0.0f64, 0.0f64), |(ep, es), (&x, got)| {
                let want = exact(x);
                (
                    ep.max((got.p / want.p - 1.0).abs()),
                    es.max((got.psi - want.psi).abs()),
                )
            });
        let orders = previous.map(|(pp, ps)| ((pp / ep).log2(), (ps / es).log2()));
        if let Some((op, os)) = orders {
            worst_order = worst_order.min(op).min(os);
        }
        let show = |o: Option<f64>| o.map_or("".into(), |v| format!("{v:.2}"));
        let _ = writeln!(
            text,
            "{cells:>8} {ep:>14.3e} {:>8} {es:>14.3e} {:>8}",
            show(orders.map(|o| o.0)),
            show(orders.map(|o| o.1))
        );
        previous = Some((ep, es));
        finest = (ep, es);
    }
    let kept = worst_order > 1.8 && finest.0 < 1e-4 && finest.1 < 1e-4;
    (kept && !failed, worst_order, finest)
}

/// Part 3: from a free surface (the Rankine active state under q = 0.5) to saturation in a
/// slab `w` (d) wide, into `text`. Returns whether it passed.
fn from_free_surface(m: &Material, w: f64, text: &mut String) -> bool {
    let mu_w = m.wall_friction.tan();
    let mut passed = true;
    let (cells, dz, q, depth) = (40, 0.25, 0.5, 400.0);
    let sigma_inf = saturated_mean_vertical_stress(m, w);
    let k =
        m.components(saturated(m, LimitState::Active, w, 0.5 * w).expect("yield"))[0] / sigma_inf;
    let length = w / (2.0 * mu_w * k);
    let _ = writeln!(
        text,
        "from a free surface: W = {w} d, {cells} cells, dz = {dz} d, surcharge q = {q}; Janssen: sigma(h) = sigma_inf + (q - sigma_inf) exp(-h/L), L = W/(2 mu_w K_eff) = {length:.2} d, sigma_inf = {sigma_inf:.4}"
    );
    let _ = writeln!(
        text,
        "{:>10} {:>12} {:>12} {:>10} {:>16}",
        "depth (d)", "mean s_zz", "Janssen", "ratio", "weight balance"
    );
    match march(m, w, cells, dz, depth, |_| rankine_active(m, q)) {
        Ok(field) => {
            let mut wall_load = 0.0;
            let (mut worst_balance, mut worst_top) = (0.0f64, 0.0f64);
            // Both walls' shear holding the material up: s_xz at the left, -s_xz at the right.
            let shear = |level: &[Mohr]| {
                m.components(level[0])[2] - m.components(level[level.len() - 1])[2]
            };
            for j in 1..field.levels.len() {
                let h = field.depth[j] - field.depth[j - 1];
                wall_load += 0.5 * h * (shear(&field.levels[j - 1]) + shear(&field.levels[j]));
                let mean = field.mean_vertical_stress(m, j);
                let balance = (mean * w + wall_load) / (w * field.depth[j] + q * w) - 1.0;
                let d = field.depth[j];
                // The top corners, where the wall's psi meets the surface's, are a stress
                // discontinuity the grid smears over the first cells: judged below 2 d.
                if d >= 2.0 {
                    worst_balance = worst_balance.max(balance.abs());
                } else {
                    worst_top = worst_top.max(balance.abs());
                }
                if [5.0, 10.0, 20.0, 40.0, 80.0, 160.0, 400.0].contains(&d) {
                    let janssen = sigma_inf + (q - sigma_inf) * (-d / length).exp();
                    let _ = writeln!(
                        text,
                        "{d:>10.1} {mean:>12.4} {janssen:>12.4} {:>10.4} {balance:>16.2e}",
                        mean / janssen
                    );
                }
            }
            let last = field.mean_vertical_stress(m, field.levels.len() - 1);
            let saturates = (last / sigma_inf - 1.0).abs() < 1e-3;
            let balanced = worst_balance < 1e-3;
            let _ = writeln!(
                text,
                "saturated to {:.2e} of sigma_inf at {depth} d (criterion 1e-3); weight balance within {worst_balance:.2e} at every level below 2 d (criterion 1e-3; {worst_top:.2e} above, by the top corners' discontinuity)",
                (last / sigma_inf - 1.0).abs()
            );
            passed &= saturates && balanced;
        }
        Err(e) => {
            let _ = writeln!(text, "the march from the surface failed: {e}");
            passed = false;
        }
    }
    passed
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_stress_check_passes() {
        let report = super::run();
        assert!(report.passed, "{}", report.text);
        assert!(report.text.contains("Janssen's saturated state, W = 40 d"));
    }
}
