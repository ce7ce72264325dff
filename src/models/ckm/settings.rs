//! The kinematic model's scene settings: the `[[model]] type = "ckm"` table and its
//! validation into a [`CkmConfig`].

use super::blaw::BLaw;
use super::{CkmConfig, CkmMethod, CkmModel, CkmSource};
use crate::error::InvalidField;
use crate::model::Model;
use crate::settings::{
    ModelSettings, ModelTable, bad, choose, field, positive, positive_as, unknown,
};
use crate::silo::Silo;
use serde::Deserialize;

/// `[[model]] type = "ckm"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CkmSpec {
    /// Name in outputs; defaults to the type, numbered if repeated.
    pub name: Option<String>,
    /// The kinematic parameter at the floor (d).
    pub b: Option<f64>,
    /// Growth of b with height (d of b per d of height): `b(z) = b + b_slope z`.
    pub b_slope: Option<f64>,
    /// b as a table of heights instead of `b` and `b_slope`.
    pub b_table: Option<BTableSpec>,
    /// `auto`, `exact`, `explicit`, `backward-euler`, `crank-nicolson` or `adi`.
    #[serde(default = "default_method")]
    pub method: String,
    /// `orifice` (uniform speed on the orifice) or `point` (a point source at its centre).
    #[serde(default = "default_source")]
    pub source: String,
    /// Cells across the width (finite differences); 8 per d by default.
    pub cells: Option<usize>,
    /// Cells through the thickness (3D finite differences); 8 per d by default.
    pub cells_y: Option<usize>,
    /// Largest z-step (d); dx by default (0.9 of the stability limit for explicit).
    pub dz: Option<f64>,
    /// Target relative L2 error for `auto` finite differences (dimensionless).
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Initial Crank-Nicolson/ADI steps replaced by two backward-Euler half-steps each.
    #[serde(default = "default_rannacher")]
    pub rannacher_steps: usize,
    /// Height (d) at which finite differences start from the exact solution (0: the floor).
    #[serde(default)]
    pub start_height: f64,
    /// Solid fraction (dimensionless); the lattice value (0.9069 in 2D, 0.7405 in 3D) by default.
    pub packing_fraction: Option<f64>,
    /// Drained volume per step (particle volumes).
    #[serde(default = "default_drain_per_step")]
    pub drain_per_step: f64,
}

/// `b` as a table of heights.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BTableSpec {
    /// Heights (d), increasing.
    pub z: Vec<f64>,
    /// `b` (d) at those heights.
    pub b: Vec<f64>,
}

fn default_method() -> String {
    "auto".into()
}
fn default_source() -> String {
    "orifice".into()
}
fn default_tolerance() -> f64 {
    1e-6
}
fn default_rannacher() -> usize {
    2
}
fn default_drain_per_step() -> f64 {
    1.0
}

impl ModelTable for CkmSpec {
    type Config = CkmConfig;

    fn validate(
        &self,
        path: &str,
        silo: &Silo,
        default_name: String,
    ) -> Result<CkmConfig, InvalidField> {
        let c = self;
        let b = b_law(c, path, silo)?;
        let method = CkmMethod::parse(&c.method).ok_or_else(|| {
            unknown(
                field(path, "method"),
                "method",
                &c.method,
                &[
                    "auto",
                    "exact",
                    "explicit",
                    "backward-euler",
                    "crank-nicolson",
                    "adi",
                ],
            )
        })?;
        let source = choose(
            field(path, "source"),
            "source",
            &c.source,
            &[("orifice", CkmSource::Orifice), ("point", CkmSource::Point)],
        )?;
        // Close packing of discs (2D) or spheres (3D) unless the scene says otherwise.
        let packing_fraction = c.packing_fraction.unwrap_or(if silo.is_3d() {
            std::f64::consts::PI / (3.0 * 2f64.sqrt())
        } else {
            std::f64::consts::PI / (2.0 * 3f64.sqrt())
        });
        if !(packing_fraction > 0.0 && packing_fraction < 1.0) {
            return Err(bad(
                field(path, "packing_fraction"),
                format!("must lie in (0, 1) (got {packing_fraction})"),
            ));
        }
        check_grid(c, path, silo)?;
        Ok(CkmConfig {
            name: c.name.clone().unwrap_or(default_name),
            field_path: path.to_string(),
            b,
            method,
            source,
            cells_x: c.cells,
            cells_y: c.cells_y,
            dz: c.dz,
            tolerance: c.tolerance,
            rannacher_steps: c.rannacher_steps,
            start_height: c.start_height,
            packing_fraction,
            drain_per_step: c.drain_per_step,
        })
    }
}

/// `b(z)` from `b` (and `b_slope`) or `b_table`, exactly one of the two, checked positive
/// over the silo's height.
fn b_law(c: &CkmSpec, path: &str, silo: &Silo) -> Result<BLaw, InvalidField> {
    let b = match (c.b, c.b_slope, &c.b_table) {
        (Some(_), _, Some(_)) | (None, Some(_), Some(_)) => {
            return Err(bad(
                field(path, "b_table"),
                "give either b (and b_slope) or b_table, not both",
            ));
        }
        (None, _, None) => return Err(bad(field(path, "b"), "missing: give b (d) or b_table")),
        (Some(b), None, None) => BLaw::Constant(b),
        (Some(b), Some(slope), None) => BLaw::Linear { at_floor: b, slope },
        (None, None, Some(t)) => BLaw::Table {
            z: t.z.clone(),
            b: t.b.clone(),
        },
    };
    b.validate(
        &field(path, if c.b_table.is_some() { "b_table" } else { "b" }),
        silo.height(),
    )?;
    Ok(b)
}

/// The finite-difference settings: grid sizes, step, tolerance, start height and the volume
/// drained per step.
fn check_grid(c: &CkmSpec, path: &str, silo: &Silo) -> Result<(), InvalidField> {
    for (name, cells) in [("cells", c.cells), ("cells_y", c.cells_y)] {
        if cells.is_some_and(|n| n < 2) {
            return Err(bad(field(path, name), "needs at least 2 cells"));
        }
    }
    if c.cells_y.is_some() && !silo.is_3d() {
        return Err(bad(
            field(path, "cells_y"),
            "only a 3D silo (with a thickness) has cells through the thickness",
        ));
    }
    if let Some(dz) = c.dz {
        positive_as(field(path, "dz"), dz, "a positive length in d")?;
    }
    positive(field(path, "tolerance"), c.tolerance)?;
    if !(c.start_height >= 0.0 && c.start_height < silo.height()) {
        return Err(bad(
            field(path, "start_height"),
            format!(
                "must lie in [0, {}) d (got {})",
                silo.height(),
                c.start_height
            ),
        ));
    }
    positive_as(
        field(path, "drain_per_step"),
        c.drain_per_step,
        "a positive volume",
    )?;
    Ok(())
}

impl ModelSettings for CkmConfig {
    fn name(&self) -> &str {
        &self.name
    }

    /// b at the floor.
    fn nominal_b(&self) -> f64 {
        self.b.at(0.0)
    }

    fn build(&self) -> Box<dyn Model> {
        Box::new(CkmModel::new(self.clone()))
    }
}
