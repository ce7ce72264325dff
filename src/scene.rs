//! Scene files (TOML): the silo, the models to run on it, the probes, and the run's length.
//!
//! Parsing is strict (`deny_unknown_fields`); [`Scene::load`] then validates what serde cannot
//! and turns the file into checked library values. Every error is one line naming the file,
//! the field (or line and column) and the problem.

use crate::error::{Error, InvalidField, Result};
use crate::models::ckm::blaw::BLaw;
use crate::models::ckm::{CkmConfig, CkmMethod, CkmSource};
use crate::models::spot::walk::{Calibration, Walk, WalkKind};
use crate::models::spot::{
    Influence, Packing, RelaxConfig, Relaxation, SpotConfig, SpotWalk, Timing, WallRule,
};
use crate::models::void::lattice::LatticeKind;
use crate::models::void::{Regime, VoidConfig};
use crate::probe::Probe;
use crate::probe::profile::VelocityProfile;
use crate::probe::streamline::Streamlines;
use crate::probe::tracers::Tracers;
use crate::silo::{Orifice, Silo};
use nalgebra::Point3;
use serde::Deserialize;
use std::path::Path;

/// The scene file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Scene format version; this program reads 1.
    pub version: u32,
    /// Output directory name; defaults to the file's stem.
    pub name: Option<String>,
    /// Seed of every random stream of the run.
    pub seed: u64,
    /// The silo.
    pub silo: SiloSpec,
    /// The models, `[[model]]` tables.
    #[serde(default, rename = "model")]
    pub models: Vec<ModelSpec>,
    /// The probes, `[[probe]]` tables.
    #[serde(default, rename = "probe")]
    pub probes: Vec<ProbeSpec>,
    /// How long to run.
    pub run: RunSpec,
    /// What `siloflow compare` scores, against what, with which bands.
    pub compare: Option<CompareSpec>,
}

fn default_replicas() -> usize {
    1
}
fn default_fit_from() -> f64 {
    1.0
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
    pub model_references: std::collections::BTreeMap<String, String>,
    /// Replicas per model name where they should differ (cheap models can afford more).
    #[serde(default)]
    pub model_replicas: std::collections::BTreeMap<String, usize>,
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
}

fn default_packing_snapshots() -> usize {
    4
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
    /// Lower bound.
    pub min: Option<f64>,
    /// Upper bound.
    pub max: Option<f64>,
}

/// `[silo]`: the box, in particle diameters d.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiloSpec {
    /// Width across x (d).
    pub width: f64,
    /// Height of the fill (d).
    pub height: f64,
    /// Thickness across y (d); present for a 3D silo.
    pub thickness: Option<f64>,
    /// The orifice.
    pub orifice: OrificeSpec,
}

/// `[silo.orifice]`, chosen by `type`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum OrificeSpec {
    /// A slot across the whole thickness.
    Slot {
        /// Full width (d).
        width: f64,
        /// Centre across x (d); the silo's middle by default.
        center: Option<f64>,
    },
    /// A rectangle (3D).
    Rect {
        /// Full extent across x (d).
        width: f64,
        /// Full extent across y (d).
        depth: f64,
        /// Centre `[x, y]` (d); the floor's middle by default.
        center: Option<[f64; 2]>,
    },
    /// A disc (3D).
    Disc {
        /// Radius (d).
        radius: f64,
        /// Centre `[x, y]` (d); the floor's middle by default.
        center: Option<[f64; 2]>,
    },
}

/// A `[[model]]` table, chosen by `type`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum ModelSpec {
    /// The continuum kinematic model.
    Ckm(CkmSpec),
    /// The Caram-Hong void model.
    Void(VoidSpec),
    /// Bazant's spot model.
    Spot(SpotSpec),
}

fn default_packing() -> String {
    "fcc001".into()
}
fn default_walk() -> String {
    "bn".into()
}
fn default_calibration() -> String {
    "long-run".into()
}
fn default_influence() -> String {
    "step".into()
}
fn default_timing() -> String {
    "midpoint".into()
}
fn default_walls() -> String {
    "truncate".into()
}
fn default_wall_buffer() -> f64 {
    1.0
}
fn default_mode() -> String {
    "3d".into()
}

/// `[[model]] type = "spot"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpotSpec {
    /// Name in outputs; defaults to the type, numbered if repeated.
    pub name: Option<String>,
    /// Initial packing: a lattice, `fcc001` (default), `fcc111`, `bcc001`, `triangular` (2D),
    /// or `random` (a loose fill compacted by gravity-like relaxation).
    #[serde(default = "default_packing")]
    pub packing: String,
    /// Spot radius r_s (d).
    pub radius: f64,
    /// Excess volume a spot carries (particle volumes).
    pub alpha: f64,
    /// Spots enter every kappa steps.
    #[serde(default = "default_kappa")]
    pub kappa: u64,
    /// Rise per step (d); the lattice walk rises a layer per step instead.
    pub dz: Option<f64>,
    /// `bn`, `cd`, `cbn`, `discrete` or `lattice`.
    #[serde(default = "default_walk")]
    pub walk: String,
    /// Target diffusion length b of the walk (d); not used by `discrete` and `lattice`.
    pub b: Option<f64>,
    /// `long-run` (default), `step-variance` (the thesis's CBN) or `thesis` (the thesis's CD radius).
    #[serde(default = "default_calibration")]
    pub calibration: String,
    /// CBN step correlation in [0, 1).
    pub gamma: Option<f64>,
    /// CBN correlation length l_c (d): gamma = exp(-dz / l_c).
    pub correlation_length: Option<f64>,
    /// Discrete walk step across x (d).
    pub dx: Option<f64>,
    /// Discrete walk step across y (d).
    pub dy: Option<f64>,
    /// `step` (thesis) or `bump` (smooth, compact).
    #[serde(default = "default_influence")]
    pub influence: String,
    /// Range of the `bump` influence (d); 1.5 r_s by default.
    pub cutoff: Option<f64>,
    /// The thesis's constant occupancy phi (r_s/r_p)^3 with phi = 0.74 instead of the exact count.
    #[serde(default)]
    pub constant_occupancy: bool,
    /// `midpoint` (Rycroft et al.) or `late` (thesis: one step late).
    #[serde(default = "default_timing")]
    pub timing: String,
    /// `truncate` (Rycroft: wall buffer, moves truncated) or `incompressible` (thesis).
    #[serde(default = "default_walls")]
    pub walls: String,
    /// Wall buffer d_w (d) for `truncate`.
    #[serde(default = "default_wall_buffer")]
    pub wall_buffer: f64,
    /// `steady` or `draining`.
    #[serde(default = "default_regime")]
    pub regime: String,
    /// Particles stay put; velocity probes get their would-be displacements.
    #[serde(default)]
    pub frozen: bool,
    /// `3d`, or `2d`: spots keep to the slab's mid-plane and never move in y (thesis 4.4.4).
    #[serde(default = "default_mode")]
    pub mode: String,
    /// Packing relaxation after spot moves (Rycroft et al. 2006): `off` (default), `every`
    /// move, or `random`: each move with probability 1 / `relax_one_in`.
    #[serde(default = "default_relaxation")]
    pub relaxation: String,
    /// k of Rycroft's "1 in k" for `relaxation = "random"`.
    pub relax_one_in: Option<u32>,
    /// Fraction of each overlap a relaxation pass removes (dimensionless; Rycroft: 0.8).
    #[serde(default = "default_relax_push")]
    pub relax_push: f64,
    /// In a scene that asks only for mean flow, spots retire above the highest profile height
    /// plus their range, since nothing below depends on them (default); `false` keeps them.
    #[serde(default = "default_true")]
    pub retire_early: bool,
}

fn default_true() -> bool {
    true
}

fn default_relaxation() -> String {
    "off".into()
}
fn default_relax_push() -> f64 {
    0.8
}

fn default_regime() -> String {
    "steady".into()
}
fn default_kappa() -> u64 {
    1
}

/// `[[model]] type = "void"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoidSpec {
    /// Name in outputs; defaults to the type, numbered if repeated.
    pub name: Option<String>,
    /// `triangular` (2D), `fcc111`, `fcc001` or `bcc001` (3D).
    pub lattice: String,
    /// `steady` (drained particles return on top) or `draining`.
    #[serde(default = "default_regime")]
    pub regime: String,
    /// One void enters every `kappa` steps.
    #[serde(default = "default_kappa")]
    pub kappa: u64,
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
    /// Target relative L2 error for `auto` finite differences.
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

fn default_bin() -> f64 {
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

/// `[run]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Drained volume (particle volumes) at which the run ends.
    pub drained: f64,
    /// Safety cap on steps per model; none by default.
    pub max_steps: Option<u64>,
}

/// A model ready to be built, with its validated configuration.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelConfig {
    /// The kinematic model.
    Ckm(CkmConfig),
    /// The void model.
    Void(VoidConfig),
    /// The spot model.
    Spot(SpotConfig),
}

impl ModelConfig {
    /// The model's kind, as written in scenes.
    pub fn kind(&self) -> &'static str {
        match self {
            ModelConfig::Ckm(_) => "ckm",
            ModelConfig::Void(_) => "void",
            ModelConfig::Spot(_) => "spot",
        }
    }

    /// The diffusion length the model is built with (d): the CKM's b at the floor, the void
    /// lattice's, the spot walk's long-run b (or its lattice's).
    pub fn nominal_b(&self) -> f64 {
        match self {
            ModelConfig::Ckm(c) => c.b.at(0.0),
            ModelConfig::Void(c) => c.lattice.b_geometric(),
            ModelConfig::Spot(c) => match c.walk {
                SpotWalk::Free(w) => w.b_long_run(),
                SpotWalk::Lattice => match c.packing {
                    Packing::Lattice(kind) => kind.b_geometric(),
                    // Refused at validation: the lattice walk needs a lattice.
                    Packing::Random => f64::NAN,
                },
            },
        }
    }

    /// The model's name.
    pub fn name(&self) -> &str {
        match self {
            ModelConfig::Ckm(c) => &c.name,
            ModelConfig::Void(c) => &c.name,
            ModelConfig::Spot(c) => &c.name,
        }
    }
}

/// Model presets shipped in `models/`, by name (`preset = "void-triangular"` in a scene).
pub const PRESETS: [(&str, &str); 6] = [
    (
        "spot-thesis-2003",
        include_str!("../models/spot-thesis-2003.toml"),
    ),
    (
        "spot-rycroft-2010",
        include_str!("../models/spot-rycroft-2010.toml"),
    ),
    (
        "spot-rycroft-2010-relaxed",
        include_str!("../models/spot-rycroft-2010-relaxed.toml"),
    ),
    ("ckm", include_str!("../models/ckm.toml")),
    (
        "void-triangular",
        include_str!("../models/void-triangular.toml"),
    ),
    ("void-fcc", include_str!("../models/void-fcc.toml")),
];

/// Replaces `preset = "name"` in each `[[model]]` by the preset's keys (the scene's own keys
/// win). Returns `None` when no model names a preset, so the text can be parsed with spans.
fn expand_presets(text: &str) -> Result<Option<toml::Table>, InvalidField> {
    let Ok(mut table) = text.parse::<toml::Table>() else {
        return Ok(None);
    };
    let Some(toml::Value::Array(models)) = table.get_mut("model") else {
        return Ok(None);
    };
    let mut any = false;
    for (k, model) in models.iter_mut().enumerate() {
        let Some(model) = model.as_table_mut() else {
            continue;
        };
        let Some(name) = model.remove("preset") else {
            continue;
        };
        any = true;
        let name = name.as_str().unwrap_or_default().to_string();
        let (_, preset) = PRESETS.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            let known: Vec<&str> = PRESETS.iter().map(|(n, _)| *n).collect();
            bad(
                format!("model[{k}].preset"),
                format!("unknown preset {name:?}: available: {}", known.join(", ")),
            )
        })?;
        let preset: toml::Table = preset.parse().expect("shipped presets parse");
        for (key, value) in preset {
            model.entry(key).or_insert(value);
        }
    }
    Ok(any.then_some(table))
}

/// A loaded, validated scene.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Output directory name.
    pub name: String,
    /// Seed of the run.
    pub seed: u64,
    /// The silo.
    pub silo: Silo,
    /// The models.
    pub models: Vec<ModelConfig>,
    /// The probe specifications (built into probes per model by [`Scene::probes`]).
    pub probes: Vec<ProbeSpec>,
    /// Drained volume target (particle volumes).
    pub drained: f64,
    /// Step cap per model.
    pub max_steps: Option<u64>,
    /// The scene's text as read, for the manifest.
    pub text: String,
    /// The file it was read from, as given (names it in errors).
    pub file: String,
    /// The comparison settings (defaults when the scene has no `[compare]`).
    pub compare: CompareSpec,
    /// `compare.reference_data` resolved against the scene file's directory.
    pub reference_dir: Option<std::path::PathBuf>,
}

/// Converts a byte offset into 1-based line and column.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

fn bad(field: impl Into<String>, problem: impl Into<String>) -> InvalidField {
    InvalidField::new(field, problem)
}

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

impl Scene {
    /// Reads and validates the scene at `path`.
    pub fn load(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let stem = path
            .file_stem()
            .map_or("scene".into(), |s| s.to_string_lossy().into_owned());
        Scene::parse(&text, &path.display().to_string(), &stem)
    }

    /// Parses and validates scene `text`; `file` names it in errors, `stem` is the default name.
    pub fn parse(text: &str, file: &str, stem: &str) -> Result<Scene> {
        let expanded = expand_presets(text).map_err(|source| Error::SceneInvalid {
            file: file.to_string(),
            source,
        })?;
        if let Some(table) = expanded {
            let raw = SceneFile::deserialize(table).map_err(|e| Error::SceneSyntax {
                file: file.to_string(),
                line: 0,
                column: 0,
                message: format!("after expanding presets: {}", e.message().trim()),
            })?;
            return Scene::validate(raw, text, file, stem).map_err(|source| Error::SceneInvalid {
                file: file.to_string(),
                source,
            });
        }
        let raw: SceneFile = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map_or((0, 0), |s| line_column(text, s.start));
            Error::SceneSyntax {
                file: file.to_string(),
                line,
                column,
                message: e.message().trim().to_string(),
            }
        })?;
        Scene::validate(raw, text, file, stem).map_err(|source| Error::SceneInvalid {
            file: file.to_string(),
            source,
        })
    }

    fn validate(raw: SceneFile, text: &str, file: &str, stem: &str) -> Result<Scene, InvalidField> {
        if raw.version != 1 {
            return Err(bad(
                "version",
                format!("this siloflow reads version 1 scenes (got {})", raw.version),
            ));
        }
        let name = raw.name.clone().unwrap_or_else(|| stem.to_string());
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
            || name.starts_with('.')
        {
            return Err(bad(
                "name",
                format!(
                    "{name:?} must be letters, digits, '-', '_' or '.' (it names the output directory)"
                ),
            ));
        }
        let s = &raw.silo;
        let mid_y = s.thickness.unwrap_or(0.0) / 2.0;
        let orifice = match s.orifice {
            OrificeSpec::Slot { width, center } => Orifice::Slot {
                center_x: center.unwrap_or(s.width / 2.0),
                half_width: width / 2.0,
            },
            OrificeSpec::Rect {
                width,
                depth,
                center,
            } => {
                let [cx, cy] = center.unwrap_or([s.width / 2.0, mid_y]);
                Orifice::Rect {
                    center_x: cx,
                    center_y: cy,
                    half_x: width / 2.0,
                    half_y: depth / 2.0,
                }
            }
            OrificeSpec::Disc { radius, center } => {
                let [cx, cy] = center.unwrap_or([s.width / 2.0, mid_y]);
                Orifice::Disc {
                    center_x: cx,
                    center_y: cy,
                    radius,
                }
            }
        };
        let silo = Silo::new(s.width, s.thickness, s.height, orifice)?;
        if raw.models.is_empty() {
            return Err(bad("model", "a scene needs at least one [[model]] table"));
        }
        let mut models = Vec::new();
        for (k, spec) in raw.models.iter().enumerate() {
            let path = format!("model[{k}]");
            // Unnamed models are called by their type, numbered by position if that is taken.
            let kind = match spec {
                ModelSpec::Ckm(_) => "ckm",
                ModelSpec::Void(_) => "void",
                ModelSpec::Spot(_) => "spot",
            };
            let default_name = if models.iter().any(|m: &ModelConfig| m.name() == kind) {
                format!("{kind}{k}")
            } else {
                kind.to_string()
            };
            let config = match spec {
                ModelSpec::Ckm(c) => ModelConfig::Ckm(ckm_config(c, &path, &silo, default_name)?),
                ModelSpec::Void(v) => ModelConfig::Void(void_config(v, &path, default_name)?),
                ModelSpec::Spot(v) => {
                    ModelConfig::Spot(spot_config(v, &path, &silo, default_name)?)
                }
            };
            if models
                .iter()
                .any(|m: &ModelConfig| m.name() == config.name())
            {
                return Err(bad(
                    format!("{path}.name"),
                    format!("{:?} is used by an earlier model", config.name()),
                ));
            }
            models.push(config);
        }
        for (k, probe) in raw.probes.iter().enumerate() {
            let path = format!("probe[{k}]");
            match probe {
                ProbeSpec::VelocityProfile { heights, bin } => {
                    if heights.is_empty() {
                        return Err(bad(format!("{path}.heights"), "give at least one height"));
                    }
                    if let Some(h) = heights
                        .iter()
                        .enumerate()
                        .find(|(i, h)| heights[..*i].contains(h))
                        .map(|(_, h)| h)
                    {
                        return Err(bad(
                            format!("{path}.heights"),
                            format!("{h} d is given twice"),
                        ));
                    }
                    if let Some(h) = heights
                        .iter()
                        .find(|h| !(**h > 0.0 && **h <= silo.height()))
                    {
                        return Err(bad(
                            format!("{path}.heights"),
                            format!("{h} d is outside the fill (0, {}] d", silo.height()),
                        ));
                    }
                    if !(bin.is_finite() && *bin > 0.0 && *bin <= silo.width()) {
                        return Err(bad(
                            format!("{path}.bin"),
                            format!("must be a positive length up to the width (got {bin})"),
                        ));
                    }
                }
                ProbeSpec::Streamlines {
                    seeds,
                    spacing,
                    end_height,
                } => {
                    seeds_of(&format!("{path}.seeds"), &silo, seeds)?;
                    if !(spacing.is_finite() && *spacing > 0.0) {
                        return Err(bad(
                            format!("{path}.spacing"),
                            format!("must be a positive length in d (got {spacing})"),
                        ));
                    }
                    if !(end_height.is_finite() && *end_height > 0.0) {
                        return Err(bad(
                            format!("{path}.end_height"),
                            format!("must be a positive height in d (got {end_height})"),
                        ));
                    }
                }
                ProbeSpec::Tracers { seeds, .. } => {
                    seeds_of(&format!("{path}.seeds"), &silo, seeds)?;
                }
            }
        }
        let compare = raw.compare.clone().unwrap_or(CompareSpec {
            replicas: 1,
            ..CompareSpec::default()
        });
        validate_compare(&compare, &models, &silo)?;
        if !(raw.run.drained.is_finite() && raw.run.drained > 0.0) {
            return Err(bad(
                "run.drained",
                format!(
                    "must be a positive volume in particle volumes (got {})",
                    raw.run.drained
                ),
            ));
        }
        Ok(Scene {
            name,
            seed: raw.seed,
            silo,
            models,
            probes: raw.probes,
            drained: raw.run.drained,
            max_steps: raw.run.max_steps,
            text: text.to_string(),
            file: file.to_string(),
            reference_dir: compare
                .reference_data
                .as_ref()
                .map(|d| Path::new(file).parent().unwrap_or(Path::new("")).join(d)),
            compare,
        })
    }

    /// Attributes a field error found while building a model to this scene's file.
    pub fn attribute(&self, error: Error) -> Error {
        match error {
            Error::Invalid(source) => Error::SceneInvalid {
                file: self.file.clone(),
                source,
            },
            other => other,
        }
    }

    /// Fresh probe instances for one model.
    pub fn probes(&self) -> Vec<Box<dyn Probe>> {
        self.probes
            .iter()
            .map(|spec| -> Box<dyn Probe> {
                match spec {
                    ProbeSpec::VelocityProfile { heights, bin } => Box::new(VelocityProfile::new(
                        heights.clone(),
                        self.silo.width(),
                        self.silo.thickness(),
                        *bin,
                    )),
                    ProbeSpec::Streamlines {
                        seeds,
                        spacing,
                        end_height,
                    } => Box::new(Streamlines::new(
                        seeds_of("", &self.silo, seeds).expect("validated on load"),
                        *spacing,
                        *end_height,
                    )),
                    ProbeSpec::Tracers { seeds, every } => Box::new(Tracers::new(
                        seeds_of("", &self.silo, seeds).expect("validated on load"),
                        *every,
                    )),
                }
            })
            .collect()
    }
}

fn seeds_of(
    field: &str,
    silo: &Silo,
    seeds: &[Vec<f64>],
) -> Result<Vec<Point3<f64>>, InvalidField> {
    if seeds.is_empty() {
        return Err(bad(field, "give at least one seed point"));
    }
    seeds.iter().map(|s| point(field, silo, s)).collect()
}

fn validate_compare(
    c: &CompareSpec,
    models: &[ModelConfig],
    silo: &Silo,
) -> Result<(), InvalidField> {
    if c.replicas == 0 || c.replicas > 1000 {
        return Err(bad(
            "compare.replicas",
            format!("must lie in 1..=1000 (got {})", c.replicas),
        ));
    }
    for (name, &n) in &c.model_replicas {
        if !models.iter().any(|m| m.name() == name) {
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
    for (name, r) in &c.model_references {
        if name == r {
            return Err(bad(
                "compare.model_references",
                format!("{name:?} cannot be its own reference"),
            ));
        }
        for n in [name, r] {
            if !models.iter().any(|m| m.name() == n) {
                return Err(bad(
                    "compare.model_references",
                    format!("{n:?} names no model of the scene"),
                ));
            }
        }
    }
    if let Some(r) = &c.reference
        && !models.iter().any(|m| m.name() == r)
    {
        return Err(bad(
            "compare.reference",
            format!("{r:?} names no model of the scene"),
        ));
    }
    if let Some(l) = c.layer_thickness
        && !(l.is_finite() && l > 0.0 && l < silo.height())
    {
        return Err(bad(
            "compare.layer_thickness",
            format!("must lie in (0, {}) d (got {l})", silo.height()),
        ));
    }
    if let Some(p) = &c.packing {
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
    if let Some(d) = &c.diffusion {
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
        if d.fit_from.is_nan() || d.fit_from < 0.0 {
            return Err(bad(
                "compare.diffusion.fit_from",
                format!("must be a non-negative drop in d (got {})", d.fit_from),
            ));
        }
    }
    if let Some(seeds) = &c.streamline_seeds {
        seeds_of("compare.streamline_seeds", silo, seeds)?;
    }
    for (k, band) in c.bands.iter().enumerate() {
        if !models.iter().any(|m| m.name() == band.model) && band.model != "data" {
            return Err(bad(
                format!("compare.band[{k}].model"),
                format!("{:?} names no model of the scene", band.model),
            ));
        }
        if band.min.is_none() && band.max.is_none() {
            return Err(bad(format!("compare.band[{k}]"), "give min, max or both"));
        }
    }
    Ok(())
}

fn spot_config(
    v: &SpotSpec,
    path: &str,
    silo: &Silo,
    default_name: String,
) -> Result<SpotConfig, InvalidField> {
    let field = |f: &str| format!("{path}.{f}");
    let packing = if v.packing == "random" {
        Packing::Random
    } else {
        Packing::Lattice(LatticeKind::parse(&v.packing).ok_or_else(|| {
            bad(
                field("packing"),
                format!(
                    "unknown packing {:?}: use fcc001, fcc111, bcc001, triangular or random",
                    v.packing
                ),
            )
        })?)
    };
    let positive = |name: &str, value: f64| {
        if value.is_finite() && value > 0.0 {
            Ok(value)
        } else {
            Err(bad(field(name), format!("must be positive (got {value})")))
        }
    };
    let radius = positive("radius", v.radius)?;
    if !(v.alpha > 0.0 && v.alpha <= 1.0) {
        return Err(bad(
            field("alpha"),
            format!("must lie in (0, 1] particle volumes (got {})", v.alpha),
        ));
    }
    if v.kappa == 0 {
        return Err(bad(
            field("kappa"),
            "must be at least 1 (spots enter every kappa steps)",
        ));
    }
    let planar = match v.mode.as_str() {
        "3d" => false,
        "2d" if silo.is_3d() && matches!(silo.orifice(), Orifice::Slot { .. }) => true,
        "2d" if silo.is_3d() => {
            return Err(bad(
                field("mode"),
                "2d mode is the quasi-2D slot silo: the orifice must be a slot",
            ));
        }
        "2d" => {
            return Err(bad(
                field("mode"),
                "2d mode runs in a 3D slab: give silo.thickness (the thesis used 2 r_s)",
            ));
        }
        other => {
            return Err(bad(
                field("mode"),
                format!("unknown mode {other:?}: use 3d or 2d"),
            ));
        }
    };
    let axes = if silo.is_3d() && !planar { 2 } else { 1 };
    let calibration = match v.calibration.as_str() {
        "long-run" => Calibration::LongRun,
        "step-variance" => Calibration::StepVariance,
        "thesis" => Calibration::Thesis,
        other => {
            return Err(bad(
                field("calibration"),
                format!("unknown calibration {other:?}: use long-run, step-variance or thesis"),
            ));
        }
    };
    let walk = if v.walk == "lattice" {
        SpotWalk::Lattice
    } else {
        let dz = positive(
            "dz",
            v.dz.ok_or_else(|| bad(field("dz"), "missing: the rise per step in d"))?,
        )?;
        let kind = match v.walk.as_str() {
            "bn" => WalkKind::Bn,
            "cd" => WalkKind::Cd,
            "cbn" => {
                let gamma = match (v.gamma, v.correlation_length) {
                    (Some(_), Some(_)) => {
                        return Err(bad(
                            field("correlation_length"),
                            "give gamma or correlation_length, not both",
                        ));
                    }
                    (Some(g), None) => g,
                    (None, Some(l)) => (-dz / positive("correlation_length", l)?).exp(),
                    (None, None) => {
                        return Err(bad(
                            field("gamma"),
                            "missing: a cbn walk needs gamma or correlation_length",
                        ));
                    }
                };
                if !(0.0..1.0).contains(&gamma) {
                    return Err(bad(
                        field("gamma"),
                        format!("must lie in [0, 1) (got {gamma})"),
                    ));
                }
                WalkKind::Cbn { gamma }
            }
            "discrete" => WalkKind::Discrete {
                dx: positive(
                    "dx",
                    v.dx.ok_or_else(|| {
                        bad(
                            field("dx"),
                            "missing: the discrete walk's step across x in d",
                        )
                    })?,
                )?,
                dy: v.dy.map_or(Ok(0.0), |d| positive("dy", d))?,
            },
            other => {
                return Err(bad(
                    field("walk"),
                    format!("unknown walk {other:?}: use bn, cd, cbn, discrete or lattice"),
                ));
            }
        };
        let b = match kind {
            WalkKind::Discrete { .. } => 1.0,
            _ => positive(
                "b",
                v.b.ok_or_else(|| {
                    bad(
                        field("b"),
                        "missing: the walk's target diffusion length in d",
                    )
                })?,
            )?,
        };
        SpotWalk::Free(Walk::calibrated(kind, b, dz, calibration, axes))
    };
    let influence = match v.influence.as_str() {
        "step" => Influence::Step,
        "bump" => Influence::Bump {
            cutoff: positive("cutoff", v.cutoff.unwrap_or(1.5 * radius))?,
        },
        other => {
            return Err(bad(
                field("influence"),
                format!("unknown influence {other:?}: use step or bump"),
            ));
        }
    };
    if v.constant_occupancy && influence != Influence::Step {
        return Err(bad(
            field("constant_occupancy"),
            "the thesis's constant occupancy is defined for the step influence only",
        ));
    }
    let timing = match v.timing.as_str() {
        "midpoint" => Timing::Midpoint,
        "late" => Timing::Late,
        other => {
            return Err(bad(
                field("timing"),
                format!("unknown timing {other:?}: use midpoint or late"),
            ));
        }
    };
    if timing == Timing::Late && walk == SpotWalk::Lattice {
        return Err(bad(
            field("timing"),
            "the lattice walk moves its particle with its own move (midpoint); one step late, a spot leaving the surface would find its last site still full",
        ));
    }
    let walls = match v.walls.as_str() {
        "truncate" => WallRule::Truncate {
            buffer: positive("wall_buffer", v.wall_buffer).or_else(|e| {
                if v.wall_buffer == 0.0 {
                    Ok(0.0)
                } else {
                    Err(e)
                }
            })?,
        },
        "incompressible" => WallRule::Incompressible,
        other => {
            return Err(bad(
                field("walls"),
                format!("unknown walls {other:?}: use truncate or incompressible"),
            ));
        }
    };
    let regime = match v.regime.as_str() {
        "steady" => Regime::Steady,
        "draining" => Regime::Draining,
        other => {
            return Err(bad(
                field("regime"),
                format!("unknown regime {other:?}: use steady or draining"),
            ));
        }
    };
    let when = match (v.relaxation.as_str(), v.relax_one_in) {
        ("off", None) => Relaxation::Off,
        ("every", None) => Relaxation::Every,
        ("random", Some(k)) if k >= 1 => Relaxation::OneIn(k),
        ("random", Some(_)) => {
            return Err(bad(
                field("relax_one_in"),
                "must be at least 1 (1 relaxes every move)",
            ));
        }
        ("random", None) => {
            return Err(bad(
                field("relax_one_in"),
                "missing: relaxation = \"random\" relaxes 1 in relax_one_in moves",
            ));
        }
        ("off" | "every", Some(_)) => {
            return Err(bad(
                field("relax_one_in"),
                "only meaningful with relaxation = \"random\"",
            ));
        }
        (other, _) => {
            return Err(bad(
                field("relaxation"),
                format!("unknown relaxation {other:?}: use off, every or random"),
            ));
        }
    };
    if !(v.relax_push > 0.0 && v.relax_push <= 1.0) {
        return Err(bad(
            field("relax_push"),
            format!(
                "must lie in (0, 1]: the fraction of an overlap removed (got {})",
                v.relax_push
            ),
        ));
    }
    if when != Relaxation::Off && v.frozen {
        return Err(bad(
            field("relaxation"),
            "a frozen packing does not move, so there is nothing to relax",
        ));
    }
    if when != Relaxation::Off && walk == SpotWalk::Lattice {
        return Err(bad(
            field("relaxation"),
            "the lattice walk needs its particles on lattice sites, which relaxation moves them off",
        ));
    }
    if packing == Packing::Random && walk == SpotWalk::Lattice {
        return Err(bad(
            field("packing"),
            "the lattice walk hops between lattice sites: it needs a lattice packing",
        ));
    }
    Ok(SpotConfig {
        name: v.name.clone().unwrap_or(default_name),
        field_path: path.to_string(),
        packing,
        radius,
        alpha: v.alpha,
        kappa: v.kappa,
        walk,
        influence,
        constant_occupancy: v.constant_occupancy.then(|| 0.74 * (radius / 0.5).powi(3)),
        timing,
        walls,
        regime,
        frozen: v.frozen,
        planar,
        relax: RelaxConfig {
            when,
            push: v.relax_push,
        },
        retire_early: v.retire_early,
    })
}

fn void_config(v: &VoidSpec, path: &str, default_name: String) -> Result<VoidConfig, InvalidField> {
    let lattice = LatticeKind::parse(&v.lattice).ok_or_else(|| {
        bad(
            format!("{path}.lattice"),
            format!(
                "unknown lattice {:?}: use triangular, fcc111, fcc001 or bcc001",
                v.lattice
            ),
        )
    })?;
    let regime = match v.regime.as_str() {
        "steady" => Regime::Steady,
        "draining" => Regime::Draining,
        other => {
            return Err(bad(
                format!("{path}.regime"),
                format!("unknown regime {other:?}: use steady or draining"),
            ));
        }
    };
    if v.kappa == 0 {
        return Err(bad(
            format!("{path}.kappa"),
            "must be at least 1 (one void every kappa steps)",
        ));
    }
    Ok(VoidConfig {
        name: v.name.clone().unwrap_or(default_name),
        field_path: path.to_string(),
        lattice,
        regime,
        kappa: v.kappa,
    })
}

fn ckm_config(
    c: &CkmSpec,
    path: &str,
    silo: &Silo,
    default_name: String,
) -> Result<CkmConfig, InvalidField> {
    let field = |f: &str| format!("{path}.{f}");
    let b = match (c.b, c.b_slope, &c.b_table) {
        (Some(_), _, Some(_)) | (None, Some(_), Some(_)) => {
            return Err(bad(
                field("b_table"),
                "give either b (and b_slope) or b_table, not both",
            ));
        }
        (None, _, None) => return Err(bad(field("b"), "missing: give b (d) or b_table")),
        (Some(b), None, None) => BLaw::Constant(b),
        (Some(b), Some(slope), None) => BLaw::Linear { at_floor: b, slope },
        (None, None, Some(t)) => BLaw::Table {
            z: t.z.clone(),
            b: t.b.clone(),
        },
    };
    b.validate(
        &field(if c.b_table.is_some() { "b_table" } else { "b" }),
        silo.height(),
    )?;
    let method = CkmMethod::parse(&c.method).ok_or_else(|| {
        bad(field("method"), format!("unknown method {:?}: use auto, exact, explicit, backward-euler, crank-nicolson or adi", c.method))
    })?;
    let source = match c.source.as_str() {
        "orifice" => CkmSource::Orifice,
        "point" => CkmSource::Point,
        other => {
            return Err(bad(
                field("source"),
                format!("unknown source {other:?}: use orifice or point"),
            ));
        }
    };
    let packing_fraction = c.packing_fraction.unwrap_or(if silo.is_3d() {
        std::f64::consts::PI / (3.0 * 2f64.sqrt())
    } else {
        std::f64::consts::PI / (2.0 * 3f64.sqrt())
    });
    if !(packing_fraction > 0.0 && packing_fraction < 1.0) {
        return Err(bad(
            field("packing_fraction"),
            format!("must lie in (0, 1) (got {packing_fraction})"),
        ));
    }
    for (name, cells) in [("cells", c.cells), ("cells_y", c.cells_y)] {
        if cells.is_some_and(|n| n < 2) {
            return Err(bad(field(name), "needs at least 2 cells"));
        }
    }
    if c.cells_y.is_some() && !silo.is_3d() {
        return Err(bad(
            field("cells_y"),
            "only a 3D silo (with a thickness) has cells through the thickness",
        ));
    }
    if let Some(dz) = c.dz
        && !(dz.is_finite() && dz > 0.0)
    {
        return Err(bad(
            field("dz"),
            format!("must be a positive length in d (got {dz})"),
        ));
    }
    if !(c.tolerance.is_finite() && c.tolerance > 0.0) {
        return Err(bad(
            field("tolerance"),
            format!("must be positive (got {})", c.tolerance),
        ));
    }
    if !(c.start_height >= 0.0 && c.start_height < silo.height()) {
        return Err(bad(
            field("start_height"),
            format!(
                "must lie in [0, {}) d (got {})",
                silo.height(),
                c.start_height
            ),
        ));
    }
    if !(c.drain_per_step.is_finite() && c.drain_per_step > 0.0) {
        return Err(bad(
            field("drain_per_step"),
            format!("must be a positive volume (got {})", c.drain_per_step),
        ));
    }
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
