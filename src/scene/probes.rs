//! `[[probe]]` tables: what each probe records, its checks against the silo, and the probe
//! built from it. Seed points are checked here for `[compare]`'s streamline seeds too.

use crate::error::InvalidField;
use crate::probe::Probe;
use crate::probe::profile::VelocityProfile;
use crate::probe::streamline::Streamlines;
use crate::probe::tracers::Tracers;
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
fn default_every() -> u64 {
    1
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
        }
        Ok(())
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
