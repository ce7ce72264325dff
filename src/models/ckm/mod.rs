//! The continuum kinematic model (Nedderman and Tuzun 1979): `dv/dz = b lap_h v`.
//!
//! Solved once, in `setup`, either exactly ([`exact`]) where the orifice is a slot or rectangle
//! (any `b(z)`), or by finite differences otherwise or on request: above a disc orifice the
//! fourth-order compact scheme ([`compact`]) from the exact solution by quadrature ([`disc`]),
//! the second-order methods of [`fd`] by name or in a silo periodic in y. `step` then advects
//! tracers through the steady field ([`tracer`]) for the time in which one step's volume drains.
//!
//! The configuration is in `config.rs`, the fields in `field.rs`, how they are computed
//! (including `auto`'s choice) in `solve.rs` and the [`Model`](crate::model::Model) in
//! `model.rs`; their items are re-exported here.

pub mod bessel;
pub mod blaw;
pub mod compact;
mod config;
pub mod disc;
pub mod exact;
pub mod fd;
mod field;
pub mod mapped;
mod model;
pub mod settings;
mod solve;
pub mod tracer;
pub mod tridiagonal;

pub use config::{CkmConfig, CkmMethod, CkmSource, TRACER_TOLERANCE};
pub use field::{ExactField, GridField, exact_profile};
pub use model::CkmModel;
pub use solve::{kinematic_field, orifice_cell_averages};
