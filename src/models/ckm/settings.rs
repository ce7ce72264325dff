//! The kinematic model's scene settings: the `[[model]] type = "ckm"` table and its
//! validation into a [`CkmConfig`].

use super::blaw::BLaw;
use super::fd::FdMethod;
use super::{CkmConfig, CkmMethod, CkmModel, CkmSource};
use crate::budget::{Footprint, RunPlan, Term, count};
use crate::error::InvalidField;
use crate::model::Model;
use crate::settings::{
    ModelSettings, ModelTable, bad, choose, field, num, positive, positive_as, unknown, within,
};
use crate::silo::{Orifice, Silo};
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
    /// `auto`, `exact`, `explicit`, `backward-euler`, `crank-nicolson`, `adi` or `compact`.
    #[serde(default = "default_method")]
    pub method: String,
    /// `orifice` (uniform speed on the orifice) or `point` (a point source at its centre).
    #[serde(default = "default_source")]
    pub source: String,
    /// Width (d) across x of the source's uniform speed, centred on the orifice, instead of
    /// the orifice's own: the effective orifice (DEM and experiments flow narrower than the
    /// opening). Slot and rectangular orifices only.
    pub source_width: Option<f64>,
    /// Depth (d) below the floor at which the source sits: the floor then sees the source
    /// already spread by `b(0) * source_depth` of diffusion time (a virtual point source
    /// below the orifice, Nedderman's picture). 0 by default.
    #[serde(default)]
    pub source_depth: f64,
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
                    "compact",
                ],
            )
        })?;
        let source = choose(
            field(path, "source"),
            "source",
            &c.source,
            &[("orifice", CkmSource::Orifice), ("point", CkmSource::Point)],
        )?;
        let (source_width, source_depth) = source_shape(c, path, silo, source)?;
        if !silo.is_box() {
            check_shaped(c, path, silo, method, source)?;
        }
        // Close packing of discs (2D) or spheres (3D) unless the scene says otherwise.
        let packing_fraction = c.packing_fraction.unwrap_or(if silo.is_3d() {
            std::f64::consts::PI / (3.0 * 2f64.sqrt())
        } else {
            std::f64::consts::PI / (2.0 * 3f64.sqrt())
        });
        // Below 0.1 nothing is a granular solid (and the model's clock runs to infinity).
        if !(0.1..1.0).contains(&packing_fraction) {
            return Err(bad(
                field(path, "packing_fraction"),
                format!("must lie in [0.1, 1) (got {})", num(packing_fraction)),
            ));
        }
        check_grid(c, path, silo)?;
        Ok(CkmConfig {
            name: c.name.clone().unwrap_or(default_name),
            field_path: path.to_string(),
            b,
            method,
            source,
            source_width,
            source_depth,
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

/// What the CKM solves in a silo other than a box (`mapped.rs`, `bessel.rs`): a flow
/// independent of y in a band (the orifice a slot) or of the angle in a disc (a disc
/// orifice on the axis), from the orifice at the floor, by `auto` (the mapped grid refined
/// to the tolerance, or exactly in a cylinder) or `exact` (a cylinder only).
fn check_shaped(
    c: &CkmSpec,
    path: &str,
    silo: &Silo,
    method: CkmMethod,
    source: CkmSource,
) -> Result<(), InvalidField> {
    let shape = silo.shape_name();
    match (method, silo.is_prismatic()) {
        (CkmMethod::Auto, _) | (CkmMethod::Exact, true) => {}
        (CkmMethod::Exact, false) => {
            return Err(bad(
                field(path, "method"),
                format!("a {shape} has no exact solution (a cylinder has); use auto"),
            ));
        }
        _ => {
            return Err(bad(
                field(path, "method"),
                format!(
                    "a {shape} is solved by auto (finite volumes on a grid mapped to its walls, the series in a cylinder) or exact (a cylinder), not by {}",
                    c.method
                ),
            ));
        }
    }
    let unsupported = [
        ("source", source != CkmSource::Orifice),
        ("source_width", c.source_width.is_some()),
        ("source_depth", c.source_depth != 0.0),
        ("start_height", c.start_height != 0.0),
        ("cells_y", c.cells_y.is_some()),
    ];
    if let Some((key, _)) = unsupported.iter().find(|u| u.1) {
        return Err(bad(
            field(path, key),
            format!(
                "not available in a {shape} (the CKM there starts from the orifice at the floor)"
            ),
        ));
    }
    let along_walls = super::mapped::has_the_walls_symmetry(silo);
    if !along_walls {
        return Err(bad(
            format!("{path}.type"),
            format!(
                "the CKM in a {shape} needs a slot (a wedge) or a disc on the axis (a round silo): it solves a flow with the walls' symmetry"
            ),
        ));
    }
    Ok(())
}

/// The source's width (d) and depth below the floor (d), checked: a width only for an
/// orifice source on a slot or rectangle, no wider than the silo; a depth of at most the
/// silo's height.
fn source_shape(
    c: &CkmSpec,
    path: &str,
    silo: &Silo,
    source: CkmSource,
) -> Result<(Option<f64>, f64), InvalidField> {
    if let Some(w) = c.source_width {
        let name = field(path, "source_width");
        if source == CkmSource::Point || matches!(silo.orifice(), Orifice::Disc { .. }) {
            return Err(bad(
                name,
                "applies to an orifice source on a slot or rectangular orifice (this is a point source or a disc)",
            ));
        }
        positive_as(&name, w, "a positive width in d")?;
        let (cx, _) = silo.orifice().center();
        let room = 2.0 * cx.min(silo.width() - cx);
        within(
            &name,
            w,
            (DZ_MIN, room),
            " d (the silo's width about the orifice's centre)",
        )?;
    }
    let depth = c.source_depth;
    if !(depth.is_finite() && (0.0..=silo.height()).contains(&depth)) {
        return Err(bad(
            field(path, "source_depth"),
            format!("must lie in [0, {}] d (got {})", silo.height(), num(depth)),
        ));
    }
    Ok((c.source_width, depth))
}

/// `b(z)` from `b` (and `b_slope`) or `b_table`, exactly one of the two, checked positive
/// over the silo's height.
fn b_law(c: &CkmSpec, path: &str, silo: &Silo) -> Result<BLaw, InvalidField> {
    b_law_from_keys(path, silo, c.b, c.b_slope, c.b_table.as_ref())
}

/// `b(z)` from the keys `b`, `b_slope` and `b_table` of the model at `path` (the CKM's, and
/// the spot walk's): exactly one of `b` (with `b_slope`) and `b_table`, positive and within
/// [[`B_MIN`], [`b_max`]] over the silo's height.
pub(crate) fn b_law_from_keys(
    path: &str,
    silo: &Silo,
    b: Option<f64>,
    b_slope: Option<f64>,
    b_table: Option<&BTableSpec>,
) -> Result<BLaw, InvalidField> {
    let law = match (b, b_slope, b_table) {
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
    let name = field(path, if b_table.is_some() { "b_table" } else { "b" });
    law.validate(&name, silo.height())?;
    check_b_range(&name, &law, silo)?;
    Ok(law)
}

/// Smallest b (d) a model accepts: far below any granular material's (about 1 d), where the
/// flow is a plug over the orifice to round-off.
pub(crate) const B_MIN: f64 = 1e-3;

/// The widest horizontal extent of `silo` (d): a b beyond it spreads the flow over the whole
/// silo within a particle diameter of the floor, so profiles and b fits say nothing.
pub(crate) fn b_max(silo: &Silo) -> f64 {
    silo.width().max(silo.thickness().unwrap_or(0.0))
}

/// `b(z)` within [[`B_MIN`], [`b_max`]] over the silo's height.
fn check_b_range(name: &str, b: &BLaw, silo: &Silo) -> Result<(), InvalidField> {
    let (top, mut low) = (
        b.max_on(0.0, silo.height()),
        b.at(0.0).min(b.at(silo.height())),
    );
    if let BLaw::Table { b: values, .. } = b {
        low = values.iter().copied().fold(low, f64::min);
    }
    if low < B_MIN || top > b_max(silo) {
        return Err(bad(
            name,
            format!(
                "b must lie in [{B_MIN}, {}] d over the silo, its widest extent (got {} to {} d)",
                num(b_max(silo)),
                num(low),
                num(top)
            ),
        ));
    }
    Ok(())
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
        within(field(path, "dz"), dz, (DZ_MIN, silo.height()), " d")?;
    }
    positive(field(path, "tolerance"), c.tolerance)?;
    // Below 1e-12 round-off decides; at 1 or more nothing is asked.
    within(field(path, "tolerance"), c.tolerance, (1e-12, 0.5), "")?;
    if c.rannacher_steps > 1000 {
        return Err(bad(
            field(path, "rannacher_steps"),
            format!("must lie in 0..=1000 (got {})", c.rannacher_steps),
        ));
    }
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

/// Smallest z-step (d) of the finite differences: a thousandth of the default grid's 1/8 d.
pub(crate) const DZ_MIN: f64 = 1e-4;

/// Bytes per grid value, and the work arrays the marcher keeps per cell (a few levels,
/// factors and right-hand sides).
const CELL_BYTES: f64 = 8.0;
const MARCHER_ARRAYS: f64 = 16.0;
/// Updates per grid point per z-step (the tridiagonal sweeps of a split step).
const POINT_UPDATE: f64 = 10.0;
/// Compact z-steps per z-step: one of dz and two of dz / 2, extrapolated.
const COMPACT_MARCHES: f64 = 3.0;
/// Updates per tracer per step: a few Dormand-Prince stages of field samples.
const TRACER_UPDATE: f64 = 50.0;

impl CkmConfig {
    /// The finite-difference grid, its z-step, the number of z-steps a run marches, whether
    /// `auto` refines it and the marches per z-step (3 for the compact scheme's
    /// extrapolation), or none for the exact solution. `auto` without an exact solution is estimated at the
    /// finest grid its refinement may reach.
    fn planned_grid(&self, silo: &Silo, plan: &RunPlan) -> Option<(f64, f64, f64, bool, f64)> {
        let exact =
            !(self.source == CkmSource::Orifice && matches!(silo.orifice(), Orifice::Disc { .. }));
        let (w, t) = (silo.width(), silo.thickness());
        let rise = (plan.top.min(silo.height()) - self.start_height).max(0.0);
        match self.method {
            CkmMethod::Auto | CkmMethod::Exact if exact => None,
            CkmMethod::Auto | CkmMethod::Exact => {
                // Refinement stops at 4096 cells across the shorter side (512 in 3D).
                let shorter = t.map_or(w, |t| t.min(w));
                let h = shorter / if t.is_some() { 512.0 } else { 4096.0 };
                let cells = (w / h).round().max(2.0) * t.map_or(1.0, |t| (t / h).round().max(2.0));
                if silo.periodic_y() {
                    Some((cells, h, (rise / h).ceil(), true, 1.0))
                } else {
                    // The compact scheme at dz = 2 h.
                    Some((
                        cells,
                        2.0 * h,
                        (rise / (2.0 * h)).ceil(),
                        true,
                        COMPACT_MARCHES,
                    ))
                }
            }
            CkmMethod::Compact => {
                let n = |given: Option<usize>, extent: f64| {
                    given.map_or((8.0 * extent).ceil(), |n| n as f64).max(2.0)
                };
                let nx = n(self.cells_x, w);
                let ny = t.map_or(1.0, |t| n(self.cells_y, t));
                let dz = self.dz.unwrap_or(2.0 * w / nx);
                Some((nx * ny, dz, (rise / dz).ceil(), false, COMPACT_MARCHES))
            }
            CkmMethod::Fd(method) => {
                let n = |given: Option<usize>, extent: f64| {
                    given.map_or((8.0 * extent).ceil(), |n| n as f64).max(2.0)
                };
                let nx = n(self.cells_x, w);
                let ny = t.map_or(1.0, |t| n(self.cells_y, t));
                let dx = w / nx;
                let dz = match (self.dz, method) {
                    (Some(dz), _) => dz,
                    (None, FdMethod::Explicit) => {
                        let inv = 1.0 / (dx * dx) + t.map_or(0.0, |t| (ny / t).powi(2));
                        0.9 * 0.5 / (self.b.max_on(0.0, rise + self.start_height) * inv)
                    }
                    (None, _) => dx,
                };
                Some((nx * ny, dz, (rise / dz).ceil(), false, 1.0))
            }
        }
    }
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

    /// The grid's levels (all of them when tracers or paths are asked for) and marching;
    /// the tracers' advection every step.
    fn footprint(&self, silo: &Silo, plan: &RunPlan) -> Result<Footprint, InvalidField> {
        let path = &self.field_path;
        // A step past the whole target advects the tracers over all of it at once.
        if self.drain_per_step > plan.drained {
            return Err(bad(
                field(path, "drain_per_step"),
                format!(
                    "{} V_p is more than the run drains (run.drained = {} V_p)",
                    num(self.drain_per_step),
                    num(plan.drained)
                ),
            ));
        }
        let steps = plan.steps_at(self.drain_per_step);
        let mut fp = Footprint {
            steps,
            steps_why: format!(
                "{} V_p at {} V_p per step (drain_per_step)",
                num(plan.drained),
                num(self.drain_per_step)
            ),
            memory: vec![Term::new(path.clone(), "the model's fixed state", 1e6)],
            work: vec![Term::new(
                "run.drained",
                format!("{} steps", count(steps)),
                steps * (1.0 + plan.tracers * TRACER_UPDATE),
            )],
        };
        if let Some((cells, dz, zsteps, auto, marches)) = self.planned_grid(silo, plan) {
            let cells_field = if auto || self.cells_x.is_none() {
                "silo".to_string()
            } else {
                field(path, "cells")
            };
            let kept = plan.heights as f64 + 2.0 + if plan.every_level { zsteps } else { 0.0 };
            // The refinement holds the previous grid's levels beside the current one's.
            let held = if auto { 2.0 } else { 1.0 };
            // The auto refinement's grid follows from the tolerance, the others' step from dz.
            let step_field = field(path, if auto { "tolerance" } else { "dz" });
            fp.memory.push(Term::new(
                if plan.every_level {
                    step_field.clone()
                } else {
                    cells_field.clone()
                },
                format!("{} grid levels of {} cells", count(kept), count(cells)),
                cells * CELL_BYTES * (kept * held + MARCHER_ARRAYS),
            ));
            fp.work.push(Term::new(
                step_field,
                format!(
                    "{} z-steps of {} d over {} cells",
                    count(zsteps),
                    num(dz),
                    count(cells)
                ),
                // The refinement's coarser grids add at most as much again.
                cells * zsteps * marches * POINT_UPDATE * held,
            ));
        }
        Ok(fp)
    }
}
