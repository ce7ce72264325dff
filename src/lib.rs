//! siloflow: granular drainage from a silo by three models side by side — the continuum
//! kinematic model (Nedderman and Tuzun), the Caram-Hong void model and Bazant's spot model —
//! on the same silo, with probes that score them on the same observables.
//!
//! Lengths are in particle diameters `d`; `x` is across the width, `y` through the thickness
//! (3D), `z` up from the floor. The common clock is drained volume in particle volumes.

pub mod bench;
pub mod budget;
pub mod build;
pub mod check;
pub mod compare;
pub mod driver;
pub mod dump;
pub mod error;
pub mod fit;
pub mod model;
pub mod models;
pub mod probe;
pub mod report;
pub mod rng;
pub mod scene;
pub mod settings;
pub mod shard;
pub mod silo;
pub mod slurm;

pub use error::{Error, InvalidField, Result};
pub use model::{Model, Needs, Request, StepInfo, StopReason, View};
pub use scene::Scene;
pub use silo::{Orifice, Silo};
