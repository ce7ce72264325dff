//! The CKM's configuration: `b(z)`, the solution method, the floor data, grid and tolerance
//! settings.

use super::blaw::BLaw;
use super::fd::FdMethod;
use crate::error::{Error, InvalidField};

/// How the field is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CkmMethod {
    /// Exact where it applies, else the cheapest finite-difference run that meets the tolerance.
    Auto,
    /// The exact solution; an error where it does not apply (disc orifice).
    Exact,
    /// A finite-difference method on a given grid.
    Fd(FdMethod),
    /// The fourth-order compact scheme (`compact.rs`) on a given grid, started from the exact
    /// solution (by quadrature over a disc) once the floor's edges have spread.
    Compact,
}

impl CkmMethod {
    /// Parses the scene's `method` string.
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "auto" => CkmMethod::Auto,
            "exact" => CkmMethod::Exact,
            "explicit" => CkmMethod::Fd(FdMethod::Explicit),
            "backward-euler" => CkmMethod::Fd(FdMethod::BackwardEuler),
            "crank-nicolson" => CkmMethod::Fd(FdMethod::CrankNicolson),
            "adi" => CkmMethod::Fd(FdMethod::Adi),
            "compact" => CkmMethod::Compact,
            _ => return None,
        })
    }
}

/// What feeds the flow at the floor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CkmSource {
    /// The silo's orifice with uniform speed on it.
    Orifice,
    /// A point source at the orifice centre (the idealisation with parabolic streamlines).
    Point,
}

/// Everything a CKM model needs besides the silo.
#[derive(Debug, Clone, PartialEq)]
pub struct CkmConfig {
    /// Name in the scene.
    pub name: String,
    /// Field path for error messages, e.g. `model[0]`.
    pub field_path: String,
    /// The kinematic parameter `b(z)` (d).
    pub b: BLaw,
    /// Solution method.
    pub method: CkmMethod,
    /// Floor data.
    pub source: CkmSource,
    /// Width (d) of an orifice source's uniform speed across x, when not the orifice's own.
    pub source_width: Option<f64>,
    /// Depth (d) of the source below the floor (0: at the floor).
    pub source_depth: f64,
    /// Cells across the width (finite differences); `None` picks a default.
    pub cells_x: Option<usize>,
    /// Cells through the thickness (3D finite differences); `None` picks a default.
    pub cells_y: Option<usize>,
    /// Largest z-step (d); `None` picks a default.
    pub dz: Option<f64>,
    /// Target relative L2 error of `auto` finite differences.
    pub tolerance: f64,
    /// Initial Crank-Nicolson / ADI steps replaced by two backward-Euler half-steps each.
    pub rannacher_steps: usize,
    /// Height (d) from which finite differences start from the exact solution (0: the floor).
    pub start_height: f64,
    /// Solid fraction of the packing (dimensionless), to turn flux into drained particle volumes.
    pub packing_fraction: f64,
    /// Drained volume per step (particle volumes).
    pub drain_per_step: f64,
}

impl CkmConfig {
    /// Diffusion time (d^2) the flow has had at height `z` (d): `int_0^z b dz'`, plus
    /// `b(0) * source_depth` spent below the floor by a sunken source.
    pub fn tau(&self, z: f64) -> f64 {
        self.b.tau(z) + self.b.at(0.0) * self.source_depth
    }
}

/// Length tolerance (d) of tracer and streamline integration per step.
pub const TRACER_TOLERANCE: f64 = 1e-10;

impl CkmConfig {
    /// The error that this model's scene field `field` (e.g. `start_height`) is invalid.
    pub(super) fn invalid(&self, field: &str, problem: impl Into<String>) -> Error {
        Error::Invalid(InvalidField::new(
            format!("{}.{field}", self.field_path),
            problem,
        ))
    }
}
