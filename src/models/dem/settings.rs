//! The DEM model's scene settings: the `[[model]] type = "dem"` table, its validation into a
//! [`DemConfig`], and the pass that resolves the dump against the scene file's directory and
//! reads its first snapshot (for the default diameter and whether radii are there), which the
//! scene runs after the models are validated because only it knows the file.

use super::{DemConfig, DemModel, DumpInfo, Window};
use crate::budget::{Footprint, RunPlan, Term};
use crate::dump;
use crate::error::InvalidField;
use crate::model::Model;
use crate::settings::{ModelSettings, ModelTable, bad, field, positive_as};
use crate::silo::Silo;
use serde::Deserialize;
use std::path::Path;

/// `[[model]] type = "dem"`: a DEM dump replayed as a model.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemSpec {
    /// Name in outputs; defaults to the type, numbered if repeated.
    pub name: Option<String>,
    /// The dump file, or a glob of files (`*`, `?` in the file name), relative to the scene
    /// file.
    pub dump: String,
    /// The particle diameter d in dump length units; twice the mean radius of the dump's
    /// first snapshot by default.
    pub diameter: Option<f64>,
    /// Dump coordinates (dump length units) of the silo's corner at x = y = z = 0.
    #[serde(default)]
    pub origin: [f64; 3],
    /// The steady window: `{ skip = N }` snapshots, `{ from_step = T }` timesteps or
    /// `{ from_time = t }` (dump time units, with `timestep`); the whole dump by default.
    #[serde(default)]
    pub window: WindowSpec,
    /// Particles of diameter d (so particle volumes) drained per snapshot, for dumps whose
    /// ids cannot be followed out through the floor; counted from the ids by default.
    pub flow_rate: Option<f64>,
    /// The DEM's integration time step (dump time units per timestep, LAMMPS `timestep`).
    /// With it, a dump with `vx vy vz` gives the velocity profiles from its velocities (each
    /// particle's velocity times the time between snapshots is its move), and the window can
    /// start `from_time`; without it, moves are displacements between snapshots.
    pub timestep: Option<f64>,
}

/// `window = { skip = N }`, `{ from_step = T }` or `{ from_time = t }` (needs `timestep`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindowSpec {
    /// Snapshots to skip before the window starts.
    pub skip: Option<usize>,
    /// The first timestep (integration steps) of the window.
    pub from_step: Option<u64>,
    /// The first time (dump time units) of the window: timestep `from_time / timestep`.
    pub from_time: Option<f64>,
}

impl ModelTable for DemSpec {
    type Config = DemConfig;

    fn validate(
        &self,
        path: &str,
        _silo: &Silo,
        default_name: String,
    ) -> Result<DemConfig, InvalidField> {
        // The dump is read by `DemConfig::resolve`, once the scene file's directory is known,
        // and checked against the silo when the model is set up.
        if self.dump.trim().is_empty() {
            return Err(bad(field(path, "dump"), "must name a dump file or glob"));
        }
        if let Some(d) = self.diameter {
            positive_as(
                field(path, "diameter"),
                d,
                "a positive length in dump units",
            )?;
        }
        if let Some(q) = self.flow_rate {
            positive_as(
                field(path, "flow_rate"),
                q,
                "a positive number of particles per snapshot",
            )?;
        }
        if self.origin.iter().any(|v| !v.is_finite()) {
            return Err(bad(
                field(path, "origin"),
                format!("must be three finite numbers (got {:?})", self.origin),
            ));
        }
        if let Some(dt) = self.timestep {
            positive_as(
                field(path, "timestep"),
                dt,
                "a positive time in dump time units per integration step",
            )?;
        }
        let w = &self.window;
        let given = [
            w.skip.is_some(),
            w.from_step.is_some(),
            w.from_time.is_some(),
        ];
        if given.iter().filter(|&&g| g).count() > 1 {
            return Err(bad(
                field(path, "window"),
                "give only one of skip (snapshots), from_step (a timestep) and from_time (dump time units)",
            ));
        }
        let window = match (w.skip, w.from_step, w.from_time) {
            (Some(n), _, _) => Window::Skip(n),
            (_, Some(t), _) => Window::FromStep(t),
            (_, _, Some(t)) => {
                let Some(dt) = self.timestep else {
                    return Err(bad(
                        field(path, "window.from_time"),
                        "needs timestep (dump time units per integration step) to find the timestep it starts at",
                    ));
                };
                if !(t.is_finite() && t >= 0.0) {
                    return Err(bad(
                        field(path, "window.from_time"),
                        format!("must be a finite time >= 0 (got {t})"),
                    ));
                }
                // The first timestep at or after t; the slack absorbs t / dt rounding.
                Window::FromStep((t / dt - 1e-9).ceil().max(0.0) as u64)
            }
            _ => Window::Skip(0),
        };
        Ok(DemConfig {
            name: self.name.clone().unwrap_or(default_name),
            field_path: path.to_string(),
            dump: self.dump.clone(),
            diameter: self.diameter,
            origin: self.origin,
            window,
            flow_rate: self.flow_rate,
            timestep: self.timestep,
            data: None,
        })
    }
}

/// The first snapshot of the dump `files` once every snapshot has passed [`dump::check`].
/// A fit re-reads its scene at every evaluation: a dump already checked, its files unchanged
/// (same sizes and modification times), is not read again.
fn checked(files: &[std::path::PathBuf]) -> crate::error::Result<Option<dump::Snapshot>> {
    use std::collections::HashMap;
    use std::sync::Mutex;
    type Key = Vec<(std::path::PathBuf, u64, Option<std::time::SystemTime>)>;
    static CHECKED: Mutex<Option<HashMap<Key, dump::Snapshot>>> = Mutex::new(None);
    let key: Key = files
        .iter()
        .map(|f| {
            let meta = std::fs::metadata(f).ok();
            (
                f.clone(),
                meta.as_ref().map_or(0, |m| m.len()),
                meta.and_then(|m| m.modified().ok()),
            )
        })
        .collect();
    if let Some(first) = CHECKED
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .get_or_insert_with(HashMap::new)
        .get(&key)
    {
        return Ok(Some(first.clone()));
    }
    let Some(c) = dump::check(files.to_vec())? else {
        return Ok(None);
    };
    CHECKED
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .get_or_insert_with(HashMap::new)
        .insert(key, c.first.clone());
    Ok(Some(c.first))
}

impl DemConfig {
    /// Finds the dump's files relative to `scene_dir` (the scene file's directory), checks
    /// every snapshot ([`dump::check`]) and reads the first: the diameter when none is
    /// given, and whether radii are dumped.
    /// Errors name the dump as written in the scene, so they read the same wherever the scene
    /// is run from.
    pub fn resolve(&mut self, scene_dir: &Path) -> Result<(), InvalidField> {
        let dump_field = field(&self.field_path, "dump");
        let files = dump::files(&scene_dir.join(&self.dump), &dump_field).map_err(|_| {
            let problem = if self.dump.contains(['*', '?']) {
                format!(
                    "no file matches {:?} (relative to the scene file)",
                    self.dump
                )
            } else {
                format!("{:?} is not a file (relative to the scene file)", self.dump)
            };
            bad(&dump_field, problem)
        })?;
        // Every snapshot is checked now, before any work: damage far into a dump is found
        // here rather than mid-run.
        let first = match checked(&files) {
            Ok(Some(s)) => s,
            Ok(None) => {
                return Err(bad(
                    &dump_field,
                    format!("{:?} holds no snapshot", self.dump),
                ));
            }
            Err(e) => return Err(bad(&dump_field, e.to_string())),
        };
        let radii = first.radius.as_ref().filter(|r| !r.is_empty());
        let diameter = match (self.diameter, radii) {
            (Some(d), _) => d,
            (None, Some(r)) => 2.0 * r.iter().sum::<f64>() / r.len() as f64,
            (None, None) => {
                return Err(bad(
                    field(&self.field_path, "diameter"),
                    "the dump has no radius or diameter column: give diameter (d in dump length units)",
                ));
            }
        };
        if !(diameter.is_finite() && diameter > 0.0) {
            return Err(bad(
                field(&self.field_path, "diameter"),
                format!("the dump's mean radius gives no positive diameter (got {diameter})"),
            ));
        }
        let [ylo, yhi] = first.bounds[1];
        self.data = Some(DumpInfo {
            files,
            diameter,
            radii: radii.is_some(),
            periodic_y: (first.periodic[1], yhi - ylo),
        });
        Ok(())
    }

    /// Holds a silo periodic in y to the dump's box: the DEM must have been periodic there
    /// too, with the same period (else the models would run another geometry than the DEM's,
    /// and the replay would wrap with another period). A walled silo against a dump periodic
    /// in y is allowed: it is the quasi-2D approximation a scene may choose (the manifest's
    /// description says so). Call after [`DemConfig::resolve`].
    pub fn check_periodicity(&self, silo: &Silo) -> Result<(), InvalidField> {
        let (Some(data), Some(t)) = (&self.data, silo.period_y()) else {
            return Ok(());
        };
        let (periodic, length) = data.periodic_y;
        if !periodic {
            return Err(bad(
                "silo.periodic_y",
                format!(
                    "the DEM dump {:?} has walls in y (its box is not pp in y), so the silo cannot be periodic there",
                    self.dump
                ),
            ));
        }
        let period = length / data.diameter;
        if (period - t).abs() > 1e-6 * t {
            return Err(bad(
                "silo.thickness",
                format!(
                    "{} d, but the DEM dump {:?} is periodic in y with a period of {period:.6} d (its box length over diameter): a periodic silo must have the DEM's period",
                    crate::settings::num(t),
                    self.dump
                ),
            ));
        }
        Ok(())
    }
}

impl ModelSettings for DemConfig {
    fn name(&self) -> &str {
        &self.name
    }

    /// None: a DEM has no diffusion-length parameter (NaN, so that no ratio pretends to one).
    fn nominal_b(&self) -> f64 {
        f64::NAN
    }

    fn build(&self) -> Box<dyn Model> {
        Box::new(DemModel::new(self.clone()))
    }

    /// A replay cannot run longer than its dump: its steps are the dump's snapshots, bounded
    /// by the data (so no step estimate is charged). Memory: at most two snapshots, bounded by
    /// eight times the largest dump file (a gzipped text line expands about fourfold, and a
    /// particle held costs about what its text line does); work: every byte read once.
    fn footprint(&self, _silo: &Silo, _plan: &RunPlan) -> Result<Footprint, InvalidField> {
        let sizes: Vec<f64> = self.data.as_ref().map_or(Vec::new(), |d| {
            d.files
                .iter()
                .map(|f| std::fs::metadata(f).map_or(0.0, |m| m.len() as f64))
                .collect()
        });
        let largest = sizes.iter().copied().fold(0.0, f64::max);
        let dump = field(&self.field_path, "dump");
        Ok(Footprint {
            steps: 0.0,
            steps_why: "one step per dump snapshot, as many as the dump holds".into(),
            memory: vec![Term::new(
                dump.clone(),
                "two snapshots of the dump at most",
                8.0 * largest,
            )],
            work: vec![Term::new(
                dump,
                "the dump read once",
                sizes.iter().sum::<f64>(),
            )],
        })
    }
}
