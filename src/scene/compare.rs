//! `[compare]`: what `siloflow compare` scores, against what and with which bands, and its
//! checks against the scene's models and silo.

use super::ModelConfig;
use super::probes::{ResidenceSpec, check_map_cells, default_bin, default_every, seeds_of};
use crate::error::InvalidField;
use crate::settings::{bad, num};
use crate::silo::Silo;
use serde::Deserialize;
use std::collections::BTreeMap;

/// Every score a comparison can report, as in `scores.csv` (a band must name one of them;
/// `tests/compare.rs` checks that the shipped comparisons report no other).
pub const SCORE_NAMES: [&str; 26] = [
    "mean_flow_l2",
    "data_l2",
    "data_chi2",
    "b_fit",
    "flow_index",
    "residence_l2",
    "b_p",
    "b_p_ratio",
    "b_p_cell",
    "b",
    "interface_thickness",
    "layers_distinguishable",
    "badness",
    "badness_start",
    "close_pairs",
    "close_pairs_start",
    "kept",
    "solid_fraction",
    "solid_fraction_start",
    "g_max_below_0.99",
    "parabola_spread",
    "streamline_distance",
    "velocity_map_l2",
    "temperature_slope",
    "temperature_linear_slope",
    "cpu_seconds",
];

fn default_replicas() -> usize {
    1
}
fn default_fit_from() -> f64 {
    1.0
}
fn default_packing_snapshots() -> usize {
    4
}

/// `[compare]`: the comparison driver's settings.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CompareSpec {
    /// Model whose mean flow and streamlines are the reference; the first CKM by default.
    pub reference: Option<String>,
    /// Independent replicas of each stochastic model (confidence intervals need 2 or more).
    #[serde(default = "default_replicas")]
    pub replicas: usize,
    /// Reference model per model name where it should differ from `reference` (a model's
    /// own-b CKM, say).
    #[serde(default)]
    pub model_references: BTreeMap<String, String>,
    /// Replicas per model name where they should differ (cheap models can afford more).
    #[serde(default)]
    pub model_replicas: BTreeMap<String, usize>,
    /// Thickness (d) of the coloured horizontal layers for the mixing score; none: no mixing.
    pub layer_thickness: Option<f64>,
    /// Region and fit window of the diffusivity score; none: no diffusivity.
    pub diffusion: Option<DiffusionSpec>,
    /// Seed points `[x, z]` / `[x, y, z]` (d) of the streamline score; none: no streamlines.
    pub streamline_seeds: Option<Vec<Vec<f64>>>,
    /// Directory (relative to the scene file) of measured or DEM data in the documented CSV
    /// format, scored like a model.
    pub reference_data: Option<String>,
    /// Packing structure (badness, g(r), solid-fraction maps, neighbours kept); none: not scored.
    pub packing: Option<PackingSpec>,
    /// The heights b_fit fits; every profile height by default.
    pub b_fit: Option<BFitSpec>,
    /// Velocity and granular-temperature maps (the thesis's Figs. 8, 11, 12); none: not mapped.
    pub velocity_map: Option<MapSpec>,
    /// Residence times of particles released at heights; none: not measured.
    pub residence: Option<ResidenceSpec>,
    /// Score bands a test holds the scene to.
    #[serde(default, rename = "band")]
    pub bands: Vec<BandSpec>,
}

/// `[compare.diffusion]`: where b_p is measured.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffusionSpec {
    /// Particles starting with x in this range (d).
    pub x: [f64; 2],
    /// ... and z in this range (d).
    pub z: [f64; 2],
    /// The fit starts at this drop (d), past the super-diffusive start (Choi et al. 2004).
    #[serde(default = "default_fit_from")]
    pub fit_from: f64,
    /// The fit ends at this drop (d); no end by default.
    pub fit_to: Option<f64>,
    /// Start cells whose mean drift is removed: width in x and height in z (d).
    #[serde(default = "default_start_cell")]
    pub cell: [f64; 2],
    /// Only particles now at or above this height (d) count.
    #[serde(default)]
    pub above: f64,
}

fn default_start_cell() -> [f64; 2] {
    [1.0, 2.0]
}

/// `b_fit = { z = [lo, hi] }`: the heights whose profiles b is fitted from, so that plug-flow
/// heights, where no kinematic fit means anything, can be left out.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BFitSpec {
    /// Profile heights from `z[0]` to `z[1]` (d, both included) are fitted.
    pub z: [f64; 2],
}

impl BFitSpec {
    /// Whether profile height `h` (d) is fitted.
    pub fn contains(&self, h: f64) -> bool {
        (self.z[0]..=self.z[1]).contains(&h)
    }
}

/// `[compare.packing]`: when and how finely the packing's structure is measured.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PackingSpec {
    /// Snapshots after the start, evenly spaced in drained volume (the last at the end).
    #[serde(default = "default_packing_snapshots")]
    pub snapshots: usize,
    /// Cell width of the solid-fraction maps (d); the velocity grid's 1 d by default.
    #[serde(default = "default_bin")]
    pub bin: f64,
}

fn default_min_samples() -> f64 {
    100.0
}

/// `[compare.velocity_map]`: the grid of the velocity and temperature maps and which cells
/// the std(v_x) against v_z fit takes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSpec {
    /// Cell size across and up (d).
    #[serde(default = "default_bin")]
    pub cell: f64,
    /// Cell size through a 3D silo's thickness (d); the whole thickness by default.
    pub cell_y: Option<f64>,
    /// Particle-steps a cell needs (all replicas together) to enter the fit.
    #[serde(default = "default_min_samples")]
    pub min_samples: f64,
    /// Sample every this many steps (the first, then every `every`-th).
    #[serde(default = "default_every")]
    pub every: u64,
}

/// `[[compare.band]]`: a score must lie in `[min, max]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BandSpec {
    /// Score name, as in `scores.csv`.
    pub score: String,
    /// Model name.
    pub model: String,
    /// Height (d) for per-height scores.
    pub height: Option<f64>,
    /// Lower bound (in the score's own unit).
    pub min: Option<f64>,
    /// Upper bound (in the score's own unit).
    pub max: Option<f64>,
}

impl CompareSpec {
    /// Checks the settings against the scene's validated models and silo: first the
    /// replicas and the model names, then the regions, then the bands.
    pub(super) fn validate(&self, models: &[ModelConfig], silo: &Silo) -> Result<(), InvalidField> {
        self.check_models(models)?;
        self.check_regions(silo)?;
        for (k, band) in self.bands.iter().enumerate() {
            // "data" is the reference data, scored like a model.
            if !models.iter().any(|m| m.name() == band.model) && band.model != "data" {
                return Err(bad(
                    format!("compare.band[{k}].model"),
                    format!("{:?} names no model of the scene", band.model),
                ));
            }
            if band.min.is_none() && band.max.is_none() {
                return Err(bad(format!("compare.band[{k}]"), "give min, max or both"));
            }
            if !SCORE_NAMES.contains(&band.score.as_str()) {
                return Err(bad(
                    format!("compare.band[{k}].score"),
                    format!(
                        "unknown score {:?}: the scores are {}",
                        band.score,
                        SCORE_NAMES.join(", ")
                    ),
                ));
            }
            for (name, value) in [
                ("min", band.min),
                ("max", band.max),
                ("height", band.height),
            ] {
                if let Some(v) = value
                    && !v.is_finite()
                {
                    return Err(bad(
                        format!("compare.band[{k}].{name}"),
                        format!("must be a finite number (got {v})"),
                    ));
                }
            }
            if let (Some(lo), Some(hi)) = (band.min, band.max)
                && lo > hi
            {
                return Err(bad(
                    format!("compare.band[{k}]"),
                    format!("min {lo} is above max {hi}: no score can meet it"),
                ));
            }
        }
        Ok(())
    }

    /// Replica counts, and every model name the settings use.
    fn check_models(&self, models: &[ModelConfig]) -> Result<(), InvalidField> {
        let known = |name: &str| models.iter().any(|m| m.name() == name);
        if self.replicas == 0 || self.replicas > 1000 {
            return Err(bad(
                "compare.replicas",
                format!("must lie in 1..=1000 (got {})", self.replicas),
            ));
        }
        for (name, &n) in &self.model_replicas {
            if !known(name) {
                return Err(bad(
                    "compare.model_replicas",
                    format!("{name:?} names no model of the scene"),
                ));
            }
            if n == 0 || n > 1000 {
                return Err(bad(
                    format!("compare.model_replicas.{name}"),
                    format!("must lie in 1..=1000 (got {n})"),
                ));
            }
        }
        for (name, r) in &self.model_references {
            if name == r {
                return Err(bad(
                    "compare.model_references",
                    format!("{name:?} cannot be its own reference"),
                ));
            }
            for n in [name, r] {
                if !known(n) {
                    return Err(bad(
                        "compare.model_references",
                        format!("{n:?} names no model of the scene"),
                    ));
                }
            }
        }
        if let Some(r) = &self.reference
            && !known(r)
        {
            return Err(bad(
                "compare.reference",
                format!("{r:?} names no model of the scene"),
            ));
        }
        Ok(())
    }

    /// Layers, packing maps, the diffusion window and the streamline seeds, against the silo.
    fn check_regions(&self, silo: &Silo) -> Result<(), InvalidField> {
        // A coloured layer holds at least a particle's diameter.
        if let Some(l) = self.layer_thickness
            && !(l.is_finite() && l >= 1.0 && l < silo.height())
        {
            return Err(bad(
                "compare.layer_thickness",
                format!("must lie in [1, {}) d (got {})", num(silo.height()), num(l)),
            ));
        }
        if let Some(p) = &self.packing {
            if p.snapshots == 0 || p.snapshots > 1000 {
                return Err(bad(
                    "compare.packing.snapshots",
                    format!("must lie in 1..=1000 (got {})", p.snapshots),
                ));
            }
            if !(p.bin.is_finite() && p.bin >= 0.1 && p.bin <= silo.width().min(silo.height())) {
                return Err(bad(
                    "compare.packing.bin",
                    format!(
                        "must lie between 0.1 d and the silo's width and height (got {} d)",
                        p.bin
                    ),
                ));
            }
        }
        if let Some(d) = &self.diffusion {
            if !(d.x[0] < d.x[1]
                && d.z[0] < d.z[1]
                && d.x[0] >= 0.0
                && d.x[1] <= silo.width()
                && d.z[0] >= 0.0
                && d.z[1] <= silo.height())
            {
                return Err(bad(
                    "compare.diffusion",
                    format!(
                        "the window x = {:?}, z = {:?} d must be increasing ranges inside the silo",
                        d.x, d.z
                    ),
                ));
            }
            if !(d.fit_from.is_finite() && d.fit_from >= 0.0 && d.fit_from < silo.height()) {
                return Err(bad(
                    "compare.diffusion.fit_from",
                    format!(
                        "must be a drop in [0, {}) d, below the silo's height (got {})",
                        silo.height(),
                        d.fit_from
                    ),
                ));
            }
            if let Some(to) = d.fit_to
                && !(to.is_finite() && to > d.fit_from)
            {
                return Err(bad(
                    "compare.diffusion.fit_to",
                    format!(
                        "must be a finite drop in d above fit_from = {} (got {to})",
                        d.fit_from
                    ),
                ));
            }
            // Cells under 0.1 d hold one particle each: nothing to take a drift from.
            if !d.cell.iter().all(|c| c.is_finite() && *c >= 0.1) {
                return Err(bad(
                    "compare.diffusion.cell",
                    format!(
                        "must be [width, height] of at least 0.1 d each (got {:?})",
                        d.cell
                    ),
                ));
            }
            if !(d.above.is_finite() && (0.0..silo.height()).contains(&d.above)) {
                return Err(bad(
                    "compare.diffusion.above",
                    format!(
                        "must be a height in d from 0 to the silo's {} (got {})",
                        silo.height(),
                        d.above
                    ),
                ));
            }
        }
        if let Some(seeds) = &self.streamline_seeds {
            seeds_of("compare.streamline_seeds", silo, seeds)?;
        }
        if let Some(m) = &self.velocity_map {
            check_map_cells("compare.velocity_map", silo, m.cell, m.cell_y, m.every)?;
            if !(m.min_samples.is_finite() && (1.0..=1e12).contains(&m.min_samples)) {
                return Err(bad(
                    "compare.velocity_map.min_samples",
                    format!(
                        "must lie in [1, 1e12] particle-steps (got {})",
                        m.min_samples
                    ),
                ));
            }
        }
        if let Some(r) = &self.residence {
            r.validate("compare.residence", silo)?;
        }
        if let Some(BFitSpec { z }) = &self.b_fit
            && !(z[0].is_finite() && z[1].is_finite() && 0.0 <= z[0] && z[0] < z[1])
        {
            return Err(bad(
                "compare.b_fit.z",
                format!("must be heights [lo, hi] in d with 0 <= lo < hi (got {z:?})"),
            ));
        }
        Ok(())
    }
}
