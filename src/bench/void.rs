//! The void-model ladder: the steady 2D profile from 1e3 to 1e6 voids against the exact CKM
//! with the lattice's geometric `b`, and replicas.

use super::{Rung, cpu, replica_rungs};
use crate::check::ckm::relative_l2;
use crate::models::ckm::exact::Source1d;
use crate::models::void::lattice::{Lattice, LatticeKind};
use crate::models::void::{Regime, VoidState};
use crate::rng;
use crate::silo::{Orifice, Silo};

/// Flux-normalised histogram (1 d bins over 60 d) of drops landing in row 30, after 1,000
/// voids of warm-up, and the CPU seconds it took; `seed` picks the random stream.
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
