//! `siloflow check lattices`: for every lattice, the diffusion length b from the geometry, from
//! 10^5 void walks (with a 95 % confidence interval; target within 2 %), and fitted from the
//! steady velocity profiles of the void model far from walls and orifice, with dilute voids
//! (one every 20 steps: the single-void limit, checked) and with dense ones (one per step, as
//! the shipped presets run: reported, since voids queueing behind voids and competing for
//! particles widen the flow, on the 2D lattice by about a fifth in this geometry).

use super::CheckReport;
use crate::models::void::lattice::{Lattice, LatticeKind};
use crate::models::void::{Regime, VoidState};
use crate::rng;
use crate::silo::{Orifice, Silo};
use rand::RngExt;
use std::fmt::Write;

/// Walks per lattice.
pub const WALKS: usize = 100_000;
/// Layers each walk climbs.
pub const WALK_LAYERS: usize = 30;

fn box_for(kind: LatticeKind, width: f64, height: f64, orifice_half: f64) -> Silo {
    let orifice = if kind.is_3d() {
        Orifice::Disc {
            center_x: width / 2.0,
            center_y: width / 2.0,
            radius: orifice_half,
        }
    } else {
        Orifice::Slot {
            center_x: width / 2.0,
            half_width: orifice_half,
        }
    };
    Silo::new(width, kind.is_3d().then_some(width), height, orifice).expect("valid check silo")
}

/// b (d) from `walks` lone-void walks of `WALK_LAYERS` layers from the bottom site nearest the
/// floor's centre, and the half-width of its 95 % confidence interval (d).
pub fn b_from_walks(kind: LatticeKind, walks: usize, seed: u64) -> (f64, f64) {
    let height = 1.0 + (WALK_LAYERS as f64 + 0.5) * kind.layer_spacing();
    let lattice =
        Lattice::build(kind, &box_for(kind, 40.0, height, 1.0), "check").expect("check lattice");
    let start = lattice.orifice_sites[lattice.orifice_sites.len() / 2];
    let origin = lattice.positions[start as usize];
    let mut rng = rng::stream(seed, 0, 0);
    let (mut sum, mut sum2) = (0.0, 0.0);
    for _ in 0..walks {
        let mut site = start;
        for _ in 0..WALK_LAYERS {
            let ups = lattice.up(site);
            site = ups[rng.random_range(0..ups.len())];
        }
        let p = lattice.positions[site as usize];
        let r2 = (p[0] - origin[0]).powi(2) + (p[1] - origin[1]).powi(2);
        sum += r2;
        sum2 += r2 * r2;
    }
    let n = walks as f64;
    let mean = sum / n;
    let sd = ((sum2 / n - mean * mean) * n / (n - 1.0)).sqrt();
    let dh = if kind.is_3d() { 2.0 } else { 1.0 };
    let scale = 1.0 / (2.0 * dh * WALK_LAYERS as f64 * kind.layer_spacing());
    (mean * scale, 1.96 * sd / n.sqrt() * scale)
}

/// The silo of the profile fits: 33 layers (layers 8..=28 fitted), 40 d wide in 2D and
/// 24 x 24 d in 3D, an orifice of half-width 1.5 d in the middle of the floor.
pub fn profile_silo(kind: LatticeKind) -> Silo {
    let height = 1.0 + 32.5 * kind.layer_spacing();
    let width = if kind.is_3d() { 24.0 } else { 40.0 };
    box_for(kind, width, height, 1.5)
}

/// b (d) fitted from the steady void model's flux profiles: the per-axis variance of the
/// landing-site distribution in layers 8..=28, least squares `sigma^2 = 2 b z + c`.
/// `voids` enter one every 20 steps (dilute, so the single-void limit applies).
pub fn b_from_profiles(kind: LatticeKind, voids: u64, seed: u64) -> f64 {
    b_from_profiles_at(kind, voids, seed, DILUTE_KAPPA)
}

/// Steps between voids in the dilute profile fit.
pub const DILUTE_KAPPA: u64 = 20;
/// Seed of the dense (kappa = 1) profile fit of the first lattice; lattice `k` of
/// [`LatticeKind::ALL`] uses `DENSE_SEED + k` (tests compare against the same number).
pub const DENSE_SEED: u64 = 300;
/// Voids in each profile fit.
pub const PROFILE_VOIDS: u64 = 200_000;

/// [`b_from_profiles`] with a void entering every `kappa` steps (`kappa = 1`: dense voids,
/// as the shipped presets run).
pub fn b_from_profiles_at(kind: LatticeKind, voids: u64, seed: u64, kappa: u64) -> f64 {
    let lattice = Lattice::build(kind, &profile_silo(kind), "check").expect("check lattice");
    let layers: Vec<usize> = (8..=28).collect();
    let layer_start = lattice.layer_start.clone();
    let positions = lattice.positions.clone();
    let mut state = VoidState::full(lattice, Regime::Steady);
    let mut rng = rng::stream(seed, 0, 0);
    // Per layer: count, sum x, sum y, sum x^2, sum y^2.
    let mut acc = vec![[0.0f64; 5]; layers.len()];
    for step in 0..voids * kappa {
        let warm = step < 2_000 * kappa;
        state.step(&mut rng, kappa, |_, _, to| {
            if warm {
                return;
            }
            let k = layer_start.partition_point(|&s| s <= to) - 1;
            if let Some(i) = k.checked_sub(layers[0]).filter(|&i| i < layers.len()) {
                let p = positions[to as usize];
                let a = &mut acc[i];
                a[0] += 1.0;
                a[1] += p[0];
                a[2] += p[1];
                a[3] += p[0] * p[0];
                a[4] += p[1] * p[1];
            }
        });
    }
    let dh = if kind.is_3d() { 2.0 } else { 1.0 };
    let points: Vec<(f64, f64)> = layers
        .iter()
        .zip(&acc)
        .map(|(&k, a)| {
            let var_x = a[3] / a[0] - (a[1] / a[0]).powi(2);
            let var_y = a[4] / a[0] - (a[2] / a[0]).powi(2);
            (k as f64 * kind.layer_spacing(), (var_x + var_y) / dh)
        })
        .collect();
    let n = points.len() as f64;
    let (mz, ms) = (
        points.iter().map(|p| p.0).sum::<f64>() / n,
        points.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let slope = points.iter().map(|p| (p.0 - mz) * (p.1 - ms)).sum::<f64>()
        / points.iter().map(|p| (p.0 - mz).powi(2)).sum::<f64>();
    slope / 2.0
}

/// Runs the check.
pub fn run() -> CheckReport {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "diffusion length b of each lattice (d): geometry, {WALKS} void walks of {WALK_LAYERS} layers (95 % CI), steady-profile fit (layers 8..28) with dilute voids (kappa = {DILUTE_KAPPA}) and dense ones (kappa = 1, not a pass criterion)"
    );
    let _ = writeln!(
        out,
        "{:>11} {:>10} {:>10} {:>20} {:>8} {:>12} {:>8} {:>12} {:>8}",
        "lattice", "geometry", "graph", "walks", "dev", "profile fit", "dev", "dense fit", "dev"
    );
    let mut passed = true;
    let mut worst: f64 = 0.0;
    for (k, kind) in LatticeKind::ALL.into_iter().enumerate() {
        let target = kind.b_geometric();
        let lattice =
            Lattice::build(kind, &box_for(kind, 12.0, 8.0, 1.5), "check").expect("check lattice");
        let graph = lattice.b_from_graph();
        let (walk, ci) = b_from_walks(kind, WALKS, 100 + k as u64);
        let fit = b_from_profiles(kind, PROFILE_VOIDS, 200 + k as u64);
        let dense = b_from_profiles_at(kind, PROFILE_VOIDS, DENSE_SEED + k as u64, 1);
        let dev = (walk - target) / target;
        let fit_dev = (fit - target) / target;
        // Within 2 % including the confidence interval, and the profile fit within 5 %.
        let ok = dev.abs() + ci / target < 0.02
            && fit_dev.abs() < 0.05
            && ((graph - target) / target).abs() < 1e-12;
        passed &= ok;
        worst = worst.max(dev.abs());
        let _ = writeln!(
            out,
            "{:>11} {target:>10.5} {graph:>10.5} {walk:>11.5} +- {ci:.5} {:>7.2}% {fit:>12.5} {:>7.2}% {dense:>12.5} {:>7.2}%{}",
            kind.name(),
            100.0 * dev,
            100.0 * fit_dev,
            100.0 * (dense - target) / target,
            if ok { "" } else { "  <- off" }
        );
    }
    let _ = writeln!(
        out,
        "(the thesis's BCC value r_p / (2 sqrt 2) = 0.177 d is the FCC [001] one; BCC [001] measures d / (2 sqrt 3) = 0.289 d)"
    );
    let _ = writeln!(
        out,
        "\n{} lattices: 4 lattices, largest walk deviation {:.2} %",
        if passed { "PASS" } else { "FAIL" },
        100.0 * worst
    );
    CheckReport { text: out, passed }
}
