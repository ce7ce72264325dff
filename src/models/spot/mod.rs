//! Bazant's spot model: spots of excess free volume rise from the orifice on random walks and
//! move every particle they pass a little, `d_p(i) = -alpha w_i d_s / sum_j w_j`.
//!
//! Done right where the 2003 thesis slipped (see the walk calibrations in [`walk`]): the sum
//! of weights is counted exactly with a cell list (the thesis's constant occupancy
//! `phi (r_s / r_p)^3` is an option only); the particle shift is applied either one step late
//! (thesis) or centred on the midpoint of the spot's move (Rycroft et al.), by name.
//!
//! Each step, in this order (and this order of random draws): every `kappa` steps `1/alpha`
//! spots enter (positions drawn uniformly over the orifice less the wall buffer; the lattice
//! walk picks an occupied orifice site); then every spot moves once in a freshly shuffled
//! order, drawing its walk step, and displaces the particles around it. With `alpha = 1`,
//! `r_s = r_p`, step influence, a lattice walk and particles on that lattice this is exactly
//! the void model (the `vm-limit` check).
//!
//! The configuration is in `config.rs`, the state and its construction in `state.rs`, the step
//! (insertion, spot moves) in `step.rs`, the particle shift and relaxation in `shift.rs` and
//! the [`Model`](crate::model::Model) in `model.rs`; their items are re-exported here.

pub mod cells;
mod config;
mod estimate;
mod model;
pub mod relax;
pub mod settings;
mod shift;
mod state;
mod step;
pub mod walk;

pub use config::{
    Influence, Packing, RelaxConfig, Relaxation, SpotConfig, SpotWalk, Timing, WallRule,
};
pub use model::SpotModel;
pub use state::{ShiftStats, Spot, SpotState};
