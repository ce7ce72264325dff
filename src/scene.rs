//! Scene files (TOML): the silo, the models to run on it, the probes, and the run's length.
//!
//! Parsing is strict (`deny_unknown_fields`); [`Scene::load`] then validates what serde cannot
//! and turns the file into checked library values. Every error is one line naming the file,
//! the field (or line and column) and the problem.
//!
//! Here: the scene's skeleton, the presets and the model registry. Each model's `[[model]]`
//! table and its validation live in the model's own `settings` module (for example
//! `models::spot::settings`), the `[[probe]]` tables in `scene/probes.rs` and `[compare]` in
//! `scene/compare.rs`; all are re-exported here, so `scene::SpotSpec` and the like still name
//! them.

mod compare;
mod estimate;
mod probes;

pub use crate::models::ckm::settings::{BTableSpec, CkmSpec};
pub use crate::models::spot::settings::SpotSpec;
pub use crate::models::void::settings::VoidSpec;
pub use compare::{
    BFitSpec, BandSpec, CompareSpec, DiffusionSpec, MapSpec, PackingSpec, SCORE_NAMES,
};
pub use probes::{ProbeSpec, ResidenceSpec};

use crate::budget::{Budget, Footprint};
use crate::error::{Error, InvalidField, Result};
use crate::model::Model;
use crate::models::ckm::CkmConfig;
use crate::models::spot::SpotConfig;
use crate::models::void::VoidConfig;
use crate::probe::Probe;
use crate::settings::{ModelSettings, ModelTable, bad, positive_as};
use crate::silo::{Orifice, ShapeKeys, Silo};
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
    /// What `siloflow fit` fits, to what.
    pub fit: Option<crate::fit::FitSpec>,
}

/// `[silo]`: the walls and the orifice, in particle diameters d.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiloSpec {
    /// The walls: `box` (the default), `wedge`, `cone`, `cylinder` or `funnel`.
    pub shape: Option<String>,
    /// Width across x (d): a box's or a wedge's (above its incline); a round silo has
    /// `radius` instead.
    pub width: Option<f64>,
    /// A cone's, cylinder's or funnel's radius (d).
    pub radius: Option<f64>,
    /// A wedge's, cone's or funnel's wall angle to the vertical (degrees).
    pub half_angle: Option<f64>,
    /// The height (d) above which a wedge's or cone's walls are vertical; by default the
    /// inclined walls end at the orifice's edge.
    pub hopper_height: Option<f64>,
    /// A funnel's outlet tube radius (d).
    pub outlet_radius: Option<f64>,
    /// A funnel's outlet tube length (d), 0 by default.
    pub outlet_length: Option<f64>,
    /// A funnel's cone height (d), instead of its `half_angle`.
    pub cone_height: Option<f64>,
    /// Height of the fill (d).
    pub height: f64,
    /// Thickness across y (d); present for a 3D silo.
    pub thickness: Option<f64>,
    /// Whether y is periodic with period `thickness` (a DEM's slab); walls front and back
    /// otherwise.
    #[serde(default)]
    pub periodic_y: bool,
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

/// The model registry. Each line gives a model's `type` in scenes, its `[[model]]` table (a
/// [`ModelTable`]) and its validated configuration (a [`ModelSettings`]), and generates the
/// model's [`ModelSpec`] and [`ModelConfig`] variants and the dispatch over them. Adding a
/// model is its folder plus one line in the invocation below.
///
/// A macro rather than trait objects because both must stay plain enums: serde picks the
/// variant by `type`, and other modules match on `ModelConfig` to read a model's settings.
macro_rules! model_registry {
    ($($(#[$doc:meta])* $variant:ident = $kind:literal: $table:ty => $config:ty,)+) => {
        /// A `[[model]]` table, chosen by `type`.
        #[derive(Debug, Clone, Deserialize)]
        #[serde(tag = "type")]
        pub enum ModelSpec {
            $($(#[$doc])* #[serde(rename = $kind)] $variant($table),)+
        }

        /// A model ready to be built, with its validated configuration.
        #[derive(Debug, Clone, PartialEq)]
        pub enum ModelConfig {
            $($(#[$doc])* $variant($config),)+
        }

        impl ModelSpec {
            /// The model's kind, as written in scenes.
            fn kind(&self) -> &'static str {
                match self {
                    $(ModelSpec::$variant(_) => $kind,)+
                }
            }

            /// Validates the table at `path` (`model[k]`) into the model's configuration.
            fn to_config(
                &self,
                path: &str,
                silo: &Silo,
                default_name: String,
            ) -> Result<ModelConfig, InvalidField> {
                match self {
                    $(ModelSpec::$variant(t) => {
                        t.validate(path, silo, default_name).map(ModelConfig::$variant)
                    })+
                }
            }
        }

        impl ModelConfig {
            /// The model's kind, as written in scenes.
            pub fn kind(&self) -> &'static str {
                match self {
                    $(ModelConfig::$variant(_) => $kind,)+
                }
            }

            /// The configuration's model-independent face.
            fn settings(&self) -> &dyn ModelSettings {
                match self {
                    $(ModelConfig::$variant(c) => c,)+
                }
            }
        }
    };
}

model_registry! {
    /// The continuum kinematic model (Nedderman and Tuzun).
    Ckm = "ckm": CkmSpec => CkmConfig,
    /// The Caram-Hong void model.
    Void = "void": VoidSpec => VoidConfig,
    /// Bazant's spot model.
    Spot = "spot": SpotSpec => SpotConfig,
    /// A DEM dump replayed snapshot by snapshot.
    Dem = "dem": crate::models::dem::settings::DemSpec => crate::models::dem::DemConfig,
}

impl ModelConfig {
    /// The diffusion length the model is built with (d): the CKM's b at the floor, the void
    /// lattice's, the spot walk's long-run b (or its lattice's).
    pub fn nominal_b(&self) -> f64 {
        self.settings().nominal_b()
    }

    /// The model's name.
    pub fn name(&self) -> &str {
        self.settings().name()
    }

    /// The model this configuration describes, ready for `setup`.
    pub fn build(&self) -> Box<dyn Model> {
        self.settings().build()
    }

    /// What one run of the model is estimated to cost (see [`crate::budget`]).
    pub fn footprint(
        &self,
        silo: &Silo,
        plan: &crate::budget::RunPlan,
    ) -> Result<Footprint, InvalidField> {
        self.settings().footprint(silo, plan)
    }

    /// Whether one run of the model uses more than one thread ([`ModelSettings::threaded`]).
    pub fn threaded(&self) -> bool {
        self.settings().threaded()
    }
}

/// Largest scene file read (bytes): a scene is a page of settings, and a larger file is a
/// mistake (a data file given as the scene) that would take long to be refused.
pub const MAX_SCENE_BYTES: u64 = 1 << 20;

/// `[run]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Drained volume (particle volumes) at which the run ends.
    pub drained: f64,
    /// Safety cap on steps per model; none by default.
    pub max_steps: Option<u64>,
    /// The warm start before the clock starts: `"transit"` (the default), `"none"`, or a
    /// drained volume (particle volumes).
    pub warm_up: Option<toml::Value>,
}

/// How a particle model reaches steady flow before the clock starts (`[run] warm_up`).
///
/// Models start at rest: no void or spot is in flight, so the material high in the silo does
/// not move until the first carriers reach it, and a drained volume counted from rest is a
/// smaller mean drop there than near the orifice (issue 33). A warm start runs the model
/// unobserved until the carriers' population is steady, then starts the clock: drained
/// volume, steps, particles' origins and the tracers' particles all count from there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WarmUp {
    /// The model's own transit: the steps its carriers take to cross the silo
    /// ([`crate::model::Model::transit_steps`]); nothing for the CKM and replayed data.
    Transit,
    /// Until this drained volume (particle volumes; 0: no warm start).
    Volume(f64),
}

impl WarmUp {
    /// `[run] warm_up` as written, or the default.
    fn parse(value: Option<&toml::Value>) -> std::result::Result<Self, InvalidField> {
        let wrong = || {
            bad(
                "run.warm_up",
                "must be \"transit\", \"none\" or a drained volume in particle volumes (0 or more)",
            )
        };
        match value {
            None => Ok(WarmUp::Transit),
            Some(toml::Value::String(s)) if s == "transit" => Ok(WarmUp::Transit),
            Some(toml::Value::String(s)) if s == "none" => Ok(WarmUp::Volume(0.0)),
            Some(v) => {
                let volume = v
                    .as_float()
                    .or_else(|| v.as_integer().map(|i| i as f64))
                    .ok_or_else(wrong)?;
                if volume.is_finite() && volume >= 0.0 {
                    Ok(WarmUp::Volume(volume))
                } else {
                    Err(wrong())
                }
            }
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
    /// The warm start before each particle model's clock starts.
    pub warm_up: WarmUp,
    /// The scene's text as read, for the manifest.
    pub text: String,
    /// The file it was read from, as given (names it in errors).
    pub file: String,
    /// The comparison settings (defaults when the scene has no `[compare]`).
    pub compare: CompareSpec,
    /// `compare.reference_data` resolved against the scene file's directory.
    pub reference_dir: Option<std::path::PathBuf>,
    /// Each model's estimated cost per job, in the models' order (held to the budget the
    /// scene was loaded with).
    pub footprints: Vec<Footprint>,
    /// The `[fit]` table, checked against the models and the comparison.
    pub fit: Option<crate::fit::FitSpec>,
}

/// Converts a byte offset into 1-based line and column.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

impl Scene {
    /// Reads and validates the scene at `path` against the machine's default [`Budget`].
    pub fn load(path: &Path) -> Result<Scene> {
        Scene::load_with(path, &Budget::default())
    }

    /// Reads and validates the scene at `path`, its estimate held to `budget`. A file that is
    /// missing, a directory, larger than [`MAX_SCENE_BYTES`] or not UTF-8 is bad input.
    pub fn load_with(path: &Path, budget: &Budget) -> Result<Scene> {
        let file = path.display().to_string();
        let refuse = |problem: String| Error::Invalid(InvalidField::new(file.clone(), problem));
        let meta = std::fs::metadata(path).map_err(|e| {
            refuse(match e.kind() {
                std::io::ErrorKind::NotFound => "no such scene file".to_string(),
                _ => format!("cannot read the scene file: {e}"),
            })
        })?;
        if meta.is_dir() {
            return Err(refuse("is a directory, not a scene file".into()));
        }
        if meta.len() > MAX_SCENE_BYTES {
            return Err(refuse(format!(
                "is {} bytes, more than a scene file's limit of {MAX_SCENE_BYTES} (1 MiB)",
                meta.len()
            )));
        }
        let bytes =
            std::fs::read(path).map_err(|e| refuse(format!("cannot read the scene file: {e}")))?;
        let text = String::from_utf8(bytes).map_err(|e| {
            refuse(format!(
                "is not a text (UTF-8) scene file: invalid byte at offset {}",
                e.utf8_error().valid_up_to()
            ))
        })?;
        let stem = path
            .file_stem()
            .map_or("scene".into(), |s| s.to_string_lossy().into_owned());
        Scene::parse_with(&text, &file, &stem, budget)
    }

    /// Parses and validates scene `text` against the default [`Budget`]; `file` names it in
    /// errors, `stem` is the default name.
    pub fn parse(text: &str, file: &str, stem: &str) -> Result<Scene> {
        Scene::parse_with(text, file, stem, &Budget::default())
    }

    /// [`Scene::parse`] with the estimate held to `budget`.
    pub fn parse_with(text: &str, file: &str, stem: &str, budget: &Budget) -> Result<Scene> {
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
            return Scene::validate(raw, text, file, stem, budget).map_err(|source| {
                Error::SceneInvalid {
                    file: file.to_string(),
                    source,
                }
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
        Scene::validate(raw, text, file, stem, budget).map_err(|source| Error::SceneInvalid {
            file: file.to_string(),
            source,
        })
    }

    /// Checks what serde cannot, in the file's order: version, name, silo, models, probes,
    /// comparison, run, and last the resource estimate; the first problem found is the one
    /// reported.
    fn validate(
        raw: SceneFile,
        text: &str,
        file: &str,
        stem: &str,
        budget: &Budget,
    ) -> Result<Scene, InvalidField> {
        if raw.version != 1 {
            return Err(bad(
                "version",
                format!("this siloflow reads version 1 scenes (got {})", raw.version),
            ));
        }
        let name = scene_name(raw.name.clone().unwrap_or_else(|| stem.to_string()))?;
        let silo = raw.silo.to_silo()?;
        let mut models = models_of(&raw.models, &silo)?;
        // A DEM dump is named relative to the scene file, as reference data is.
        let dir = Path::new(file).parent().unwrap_or(Path::new(""));
        for m in &mut models {
            if let ModelConfig::Dem(c) = m {
                c.resolve(dir)?;
                c.check_periodicity(&silo)?;
            }
        }
        for (k, probe) in raw.probes.iter().enumerate() {
            probe.validate(&format!("probe[{k}]"), &silo)?;
        }
        // Snapshots go to a folder per model, named by the model.
        if raw.probes.iter().any(ProbeSpec::writes_files) {
            for (k, m) in models.iter().enumerate() {
                folder_name(&format!("model[{k}].name"), m.name())?;
            }
        }
        let compare = raw.compare.clone().unwrap_or(CompareSpec {
            replicas: 1,
            ..CompareSpec::default()
        });
        compare.validate(&models, &silo)?;
        if let Some(fit) = &raw.fit {
            let heights = raw.probes.iter().find_map(|p| match p {
                ProbeSpec::VelocityProfile { heights, .. } => Some(heights.as_slice()),
                _ => None,
            });
            fit.validate(&models, &compare, heights.unwrap_or(&[]))?;
        }
        positive_as(
            "run.drained",
            raw.run.drained,
            "a positive volume in particle volumes",
        )?;
        if raw.run.max_steps == Some(0) {
            return Err(bad("run.max_steps", "must be at least 1 (got 0)"));
        }
        let warm_up = WarmUp::parse(raw.run.warm_up.as_ref())?;
        let plan = estimate::plan(
            &silo,
            &raw.probes,
            &compare,
            raw.run.drained,
            raw.run.max_steps,
        );
        let footprints = estimate::check(&models, &silo, &raw.probes, &compare, &plan, budget)?;
        Ok(Scene {
            fit: raw.fit,
            footprints,
            name,
            seed: raw.seed,
            silo,
            models,
            probes: raw.probes,
            drained: raw.run.drained,
            max_steps: raw.run.max_steps,
            warm_up,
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
            .map(|spec| spec.build(&self.silo))
            .collect()
    }
}

/// The scene's name, which names its output directory: letters, digits, `-`, `_`, `.`, and
/// not hidden.
fn scene_name(name: String) -> Result<String, InvalidField> {
    folder_name("name", &name)?;
    Ok(name)
}

/// A name that names an output folder: letters, digits, '-', '_' or '.', not starting with '.'.
fn folder_name(field: &str, name: &str) -> Result<(), InvalidField> {
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        || name.starts_with('.')
    {
        return Err(bad(
            field,
            format!(
                "{name:?} must be letters, digits, '-', '_' or '.' (it names the output directory)"
            ),
        ));
    }
    Ok(())
}

impl SiloSpec {
    /// The silo, its orifice centred on the floor unless the scene places it.
    fn to_silo(&self) -> Result<Silo, InvalidField> {
        let s = self;
        let keys = ShapeKeys {
            shape: s.shape.clone(),
            radius: s.radius,
            half_angle: s.half_angle,
            hopper_height: s.hopper_height,
            outlet_radius: s.outlet_radius,
            outlet_length: s.outlet_length,
            cone_height: s.cone_height,
        };
        let (box_width, thickness) = keys.bounding_box(s.width, s.thickness)?;
        let mid_y = thickness.unwrap_or(0.0) / 2.0;
        let orifice = match s.orifice {
            OrificeSpec::Slot { width, center } => Orifice::Slot {
                center_x: center.unwrap_or(box_width / 2.0),
                half_width: width / 2.0,
            },
            OrificeSpec::Rect {
                width,
                depth,
                center,
            } => {
                let [cx, cy] = center.unwrap_or([box_width / 2.0, mid_y]);
                Orifice::Rect {
                    center_x: cx,
                    center_y: cy,
                    half_x: width / 2.0,
                    half_y: depth / 2.0,
                }
            }
            OrificeSpec::Disc { radius, center } => {
                let [cx, cy] = center.unwrap_or([box_width / 2.0, mid_y]);
                Orifice::Disc {
                    center_x: cx,
                    center_y: cy,
                    radius,
                }
            }
        };
        Silo::new(box_width, thickness, s.height, orifice)?
            .with_shape(&keys)?
            .with_periodic_y(s.periodic_y)
    }
}

/// Validates the `[[model]]` tables in order, naming the unnamed and refusing a name twice.
fn models_of(specs: &[ModelSpec], silo: &Silo) -> Result<Vec<ModelConfig>, InvalidField> {
    if specs.is_empty() {
        return Err(bad("model", "a scene needs at least one [[model]] table"));
    }
    let mut models: Vec<ModelConfig> = Vec::new();
    for (k, spec) in specs.iter().enumerate() {
        let path = format!("model[{k}]");
        // Unnamed models are called by their type, numbered by position if that is taken.
        let kind = spec.kind();
        let default_name = if models.iter().any(|m| m.name() == kind) {
            format!("{kind}{k}")
        } else {
            kind.to_string()
        };
        let config = spec.to_config(&path, silo, default_name)?;
        if models.iter().any(|m| m.name() == config.name()) {
            return Err(bad(
                format!("{path}.name"),
                format!("{:?} is used by an earlier model", config.name()),
            ));
        }
        models.push(config);
    }
    Ok(models)
}
