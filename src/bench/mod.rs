//! `siloflow bench ladder`: effort against error for each model on fixed, documented cases,
//! as CSV, a log-log chart with the Pareto front marked, and a table on stdout.
//!
//! - CKM: the foundation benchmark (2D, W = 40 d, b = 1.3 d, 6 d slot, z = 1 -> 40 d) for each
//!   method and grid, Crank-Nicolson also at dz = 2, 4, 8 dx; and a height-varying
//!   b = 1 + 0.02 z d against its exact solution (tau = int b dz). Error: relative L2 at 40 d.
//! - void: the steady 2D profile at 30 rows of a triangular lattice (60 d wide, 6 d slot,
//!   dilute voids, kappa = 20) against the exact CKM with b = d / (4 sqrt 3), for 1e3 to 1e6
//!   voids: the statistical error falls as 1/sqrt(work) onto the lattice's discreteness floor.
//! - spot: frozen BN spots (r_s = 1.5 d, b = 0.8 d, 2D mode in a 3 d slab, 60 d wide) for
//!   dz = 0.8 to 0.05 d and 1e3 to 3e4 spots, against the finest, longest run (the converged
//!   reference): the spot-count rows show the statistics, the dz rows sit at that level; the
//!   dz bias itself comes from coupled rungs ([`spot_dz_bias`]: 2e5 spots on shared Brownian
//!   paths, each rung against dz = 0.05 d), resolved below 1e-3; replica rungs show that R
//!   replicas buy what one R times longer run does; moving particles and the thesis's
//!   constant occupancy at 3e4 spots show what they change.
//! - replicas: void and spot rungs of 1, 2, 4 and 8 replicas averaged.
//!
//! One file per ladder (`ckm.rs`, `void.rs`, `spot.rs`), the run over them with its table,
//! chart and Pareto front in `ladder.rs`, and `siloflow bench skipping` in `skipping.rs`;
//! their items are re-exported here.

mod ckm;
mod ladder;
pub mod rycroft;
mod skipping;
mod spot;
mod void;

pub use ckm::ckm_ladder;
pub use ladder::{ladder, pareto};
pub use skipping::skipping;
pub use spot::{spot_dz_bias, spot_ladder};
pub use void::void_ladder;

use crate::check::ckm::relative_l2;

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

/// `f`'s result and the CPU seconds of the calling thread it took.
fn cpu<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = cpu_time::ThreadTime::now();
    let out = f();
    (out, t.elapsed().as_secs_f64())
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
