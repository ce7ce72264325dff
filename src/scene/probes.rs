//! `[[probe]]` tables: what each probe records, its checks against the silo, and the probe
//! built from it. Seed points are checked here for `[compare]`'s streamline seeds too.

use crate::error::InvalidField;
use crate::probe::Probe;
use crate::probe::profile::VelocityProfile;
use crate::probe::residence::{Release, Residence};
use crate::probe::snapshots::{Every, Snapshots};
use crate::probe::streamline::Streamlines;
use crate::probe::tracers::Tracers;
use crate::probe::velocity_map::{MapGrid, VelocityMap};
use crate::settings::{bad, num, positive_as, within};

/// Finest profile bin and streamline spacing (d).
pub(super) const MIN_BIN: f64 = 0.01;
use crate::silo::Silo;
use nalgebra::Point3;
use serde::Deserialize;

/// The default bin width across x (d) of velocity profiles, and so of the packing's
/// solid-fraction maps, which are drawn on the same grid.
pub(super) fn default_bin() -> f64 {
    1.0
}
fn default_spacing() -> f64 {
    0.5
}
fn default_end_height() -> f64 {
    0.5
}
pub(super) fn default_every() -> u64 {
    1
}
fn default_release_layer() -> f64 {
    1.0
}
fn default_radius_bin() -> f64 {
    2.0
}
fn default_snapshot_layer() -> f64 {
    6.0
}

/// Where residence times are released: a `[[probe]]` of `type = "residence"` and
/// `[compare] residence` alike.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ResidenceSpec {
    /// Release heights (d).
    pub heights: Vec<f64>,
    /// Thickness (d) of the layer about each height whose particles a particle model releases.
    #[serde(default = "default_release_layer")]
    pub layer: f64,
    /// Spacing (d) of the CKM's tracer grid across the width (and the thickness, for a
    /// rectangular or disc orifice).
    #[serde(default = "default_spacing")]
    pub spacing: f64,
    /// Width (d) of the radius bins the distributions are given in.
    #[serde(default = "default_radius_bin")]
    pub radius_bin: f64,
}

impl ResidenceSpec {
    /// Checks the release against the silo; `path` names the table.
    pub(super) fn validate(&self, path: &str, silo: &Silo) -> Result<(), InvalidField> {
        check_heights(&format!("{path}.heights"), silo, &self.heights)?;
        within(
            format!("{path}.layer"),
            self.layer,
            (MIN_BIN, silo.height()),
            " d",
        )?;
        let widest = silo.width().max(silo.thickness().unwrap_or(0.0));
        within(
            format!("{path}.spacing"),
            self.spacing,
            (MIN_BIN.max(widest / 1e4), widest),
            " d",
        )?;
        within(
            format!("{path}.radius_bin"),
            self.radius_bin,
            (MIN_BIN, widest),
            " d",
        )
        .map(|_| ())
    }

    /// The probe releasing as this says.
    pub fn probe(&self, silo: &Silo) -> Residence {
        Residence::new(
            silo,
            Release {
                heights: self.heights.clone(),
                layer: self.layer,
                spacing: self.spacing,
            },
        )
    }
}

/// Checks a velocity map's cell sizes (d) against the silo: `cell` across and up, `cell_y`
/// through a 3D silo's thickness; and its sampling interval `every` (steps).
pub(super) fn check_map_cells(
    path: &str,
    silo: &Silo,
    cell: f64,
    cell_y: Option<f64>,
    every: u64,
) -> Result<(), InvalidField> {
    if every == 0 {
        return Err(bad(
            format!("{path}.every"),
            "must be at least 1 (sample every this many steps)",
        ));
    }
    // Cells finer than a profile bin resolve nothing, and the grid must hold a cell.
    within(
        format!("{path}.cell"),
        cell,
        (
            MIN_BIN.max(silo.width().max(silo.height()) / 1e4),
            silo.width().min(silo.height()),
        ),
        " d",
    )?;
    match (cell_y, silo.thickness()) {
        (Some(_), None) => Err(bad(
            format!("{path}.cell_y"),
            "a 2D silo has no thickness to divide: leave cell_y out",
        )),
        (Some(c), Some(t)) => {
            within(format!("{path}.cell_y"), c, (MIN_BIN.max(t / 1e3), t), " d").map(|_| ())
        }
        (None, _) => Ok(()),
    }
}

/// A `[[probe]]` table, chosen by `type`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ProbeSpec {
    /// Flux-normalised `v_z(x)` at heights.
    VelocityProfile {
        /// Heights (d).
        heights: Vec<f64>,
        /// Bin width across x (d).
        #[serde(default = "default_bin")]
        bin: f64,
    },
    /// Streamlines from seed points.
    Streamlines {
        /// Seed points `[x, z]` (2D) or `[x, y, z]` (3D), in d.
        seeds: Vec<Vec<f64>>,
        /// Output spacing in height (d).
        #[serde(default = "default_spacing")]
        spacing: f64,
        /// Height (d) at which streamlines end.
        #[serde(default = "default_end_height")]
        end_height: f64,
    },
    /// Tracer positions against drained volume.
    Tracers {
        /// Seed points `[x, z]` (2D) or `[x, y, z]` (3D), in d.
        seeds: Vec<Vec<f64>>,
        /// Record every this many steps.
        #[serde(default = "default_every")]
        every: u64,
    },
    /// The velocity field on a grid: per cell mean v_x, v_z and their standard deviations.
    VelocityMap {
        /// Cell size across and up (d).
        #[serde(default = "default_bin")]
        cell: f64,
        /// Cell size through a 3D silo's thickness (d); the whole thickness by default.
        cell_y: Option<f64>,
        /// Sample every this many steps (the first, then every `every`-th).
        #[serde(default = "default_every")]
        every: u64,
    },
    /// Residence times of particles released at heights.
    Residence(ResidenceSpec),
    /// Every particle every `every` steps or `every_drained` particle volumes, as a LAMMPS
    /// dump and VTK PolyData with a `.pvd` series.
    Snapshots {
        /// Steps between snapshots.
        every: Option<u64>,
        /// Drained volume between snapshots (particle volumes).
        every_drained: Option<f64>,
        /// Layer thickness (d) of the colours written as the atom type.
        #[serde(default = "default_snapshot_layer")]
        layer: f64,
        /// Gzip the dump (`snapshots.dump.gz`).
        #[serde(default)]
        gzip: bool,
    },
}

impl ProbeSpec {
    /// Checks the table at `path` (`probe[k]`) against the silo.
    pub(super) fn validate(&self, path: &str, silo: &Silo) -> Result<(), InvalidField> {
        match self {
            ProbeSpec::VelocityProfile { heights, bin } => {
                check_heights(&format!("{path}.heights"), silo, heights)?;
                // Bins finer than 0.01 d resolve nothing a particle model moves.
                if !(bin.is_finite() && *bin >= MIN_BIN && *bin <= silo.width()) {
                    return Err(bad(
                        format!("{path}.bin"),
                        format!(
                            "must be a length from {MIN_BIN} d up to the width, {} d (got {})",
                            num(silo.width()),
                            num(*bin)
                        ),
                    ));
                }
            }
            ProbeSpec::Streamlines {
                seeds,
                spacing,
                end_height,
            } => {
                seeds_of(&format!("{path}.seeds"), silo, seeds)?;
                positive_as(
                    format!("{path}.spacing"),
                    *spacing,
                    "a positive length in d",
                )?;
                within(
                    format!("{path}.spacing"),
                    *spacing,
                    (MIN_BIN, silo.height()),
                    " d",
                )?;
                positive_as(
                    format!("{path}.end_height"),
                    *end_height,
                    "a positive height in d",
                )?;
                within(
                    format!("{path}.end_height"),
                    *end_height,
                    (0.0, silo.height()),
                    " d",
                )?;
            }
            ProbeSpec::Tracers { seeds, every } => {
                seeds_of(&format!("{path}.seeds"), silo, seeds)?;
                if *every == 0 {
                    return Err(bad(
                        format!("{path}.every"),
                        "must be at least 1 (record every this many steps)",
                    ));
                }
            }
            ProbeSpec::VelocityMap {
                cell,
                cell_y,
                every,
            } => {
                check_map_cells(path, silo, *cell, *cell_y, *every)?;
            }
            ProbeSpec::Residence(spec) => spec.validate(path, silo)?,
            ProbeSpec::Snapshots {
                every,
                every_drained,
                layer,
                ..
            } => {
                match (every, every_drained) {
                    (Some(_), Some(_)) | (None, None) => {
                        return Err(bad(
                            path,
                            "give one of every (steps) and every_drained (particle volumes)",
                        ));
                    }
                    (Some(0), _) => {
                        return Err(bad(
                            format!("{path}.every"),
                            "must be at least 1 (a snapshot every this many steps)",
                        ));
                    }
                    (_, Some(v)) => {
                        positive_as(
                            format!("{path}.every_drained"),
                            *v,
                            "a positive volume in particle volumes",
                        )?;
                    }
                    _ => {}
                }
                within(format!("{path}.layer"), *layer, (1.0, silo.height()), " d")?;
            }
        }
        Ok(())
    }

    /// Whether the probe writes files into the models' folders (so model names must be
    /// folder names).
    pub fn writes_files(&self) -> bool {
        matches!(self, ProbeSpec::Snapshots { .. })
    }

    /// How many snapshots a run of `steps` steps draining `drained` takes (at most), and the
    /// field that sets it; none for other probes.
    pub(super) fn snapshots(&self, steps: f64, drained: f64) -> Option<(&'static str, f64)> {
        match self {
            ProbeSpec::Snapshots { every: Some(n), .. } => Some(("every", steps / *n as f64 + 2.0)),
            ProbeSpec::Snapshots {
                every_drained: Some(v),
                ..
            } => Some(("every_drained", drained / v + 2.0)),
            _ => None,
        }
    }

    /// A fresh probe for one model; the table was validated on load.
    pub(super) fn build(&self, silo: &Silo) -> Box<dyn Probe> {
        match self {
            ProbeSpec::VelocityProfile { heights, bin } => Box::new(VelocityProfile::new(
                heights.clone(),
                silo.width(),
                silo.thickness(),
                *bin,
            )),
            ProbeSpec::Streamlines {
                seeds,
                spacing,
                end_height,
            } => Box::new(Streamlines::new(
                seeds_of("", silo, seeds).expect("validated on load"),
                *spacing,
                *end_height,
            )),
            ProbeSpec::Tracers { seeds, every } => Box::new(Tracers::new(
                seeds_of("", silo, seeds).expect("validated on load"),
                *every,
            )),
            ProbeSpec::VelocityMap {
                cell,
                cell_y,
                every,
            } => Box::new(VelocityMap::new(
                silo,
                MapGrid::new(silo, *cell, *cell_y),
                *every,
            )),
            ProbeSpec::Residence(spec) => Box::new(spec.probe(silo)),
            ProbeSpec::Snapshots {
                every,
                every_drained,
                layer,
                gzip,
            } => Box::new(Snapshots::new(
                silo,
                match (every, every_drained) {
                    (Some(n), _) => Every::Steps(*n),
                    (None, v) => Every::Drained(v.expect("validated on load")),
                },
                *layer,
                *gzip,
            )),
        }
    }
}

/// A velocity profile's heights: at least one, none twice, all inside the fill.
fn check_heights(field: &str, silo: &Silo, heights: &[f64]) -> Result<(), InvalidField> {
    if heights.is_empty() {
        return Err(bad(field, "give at least one height"));
    }
    if let Some(h) = heights
        .iter()
        .enumerate()
        .find(|(i, h)| heights[..*i].contains(h))
        .map(|(_, h)| h)
    {
        return Err(bad(field, format!("{h} d is given twice")));
    }
    if let Some(h) = heights
        .iter()
        .find(|h| !(**h > 0.0 && **h <= silo.height()))
    {
        return Err(bad(
            field,
            format!(
                "{} d is outside the fill (0, {}] d",
                num(*h),
                num(silo.height())
            ),
        ));
    }
    // A profile's height names its chart file, and nothing is resolved below a bin's width.
    if let Some(h) = heights.iter().find(|h| **h < MIN_BIN) {
        return Err(bad(
            field,
            format!(
                "{} d is below the lowest profile height, {MIN_BIN} d",
                num(*h)
            ),
        ));
    }
    Ok(())
}

/// The seed points of `field`: at least one, each inside the silo.
pub(super) fn seeds_of(
    field: &str,
    silo: &Silo,
    seeds: &[Vec<f64>],
) -> Result<Vec<Point3<f64>>, InvalidField> {
    if seeds.is_empty() {
        return Err(bad(field, "give at least one seed point"));
    }
    seeds.iter().map(|s| point(field, silo, s)).collect()
}

/// One seed point: `[x, z]` in a 2D silo (y = 0), `[x, y, z]` in a 3D one, inside the silo
/// and above the floor.
fn point(field: &str, silo: &Silo, coords: &[f64]) -> Result<Point3<f64>, InvalidField> {
    let p = match (coords, silo.is_3d()) {
        ([x, z], false) => Point3::new(*x, 0.0, *z),
        ([x, y, z], true) => Point3::new(*x, *y, *z),
        (_, false) => {
            return Err(bad(
                field,
                format!("a 2D seed is [x, z] (got {} numbers)", coords.len()),
            ));
        }
        (_, true) => {
            return Err(bad(
                field,
                format!("a 3D seed is [x, y, z] (got {} numbers)", coords.len()),
            ));
        }
    };
    if !silo.contains(p.x, p.y, p.z) || p.z <= 0.0 || p.z > silo.height() {
        return Err(bad(
            field,
            format!("seed {coords:?} d lies outside the silo"),
        ));
    }
    Ok(p)
}
