//! One evaluation of a fit: the scene with the parameters written into the fitted model's
//! table, reduced to the reference and the fitted model, the fitted model's jobs run (the
//! reference's once, cached), scored as `siloflow compare` scores them, and the objective
//! summed from the scores the `[fit]` table names.

use super::parameters::{self, KeyPath, Scale};
use super::spec::{FitSpec, PER_HEIGHT, Residual};
use crate::budget::Budget;
use crate::compare::jobs::{self, JobOutcome};
use crate::compare::scores::{self, Outcomes};
use crate::compare::stats::debiased_squared_distance;
use crate::compare::{ReferenceData, Score};
use crate::driver::ProgressMode;
use crate::error::{Error, InvalidField, Result};
use crate::scene::{PRESETS, Scene};
use std::sync::Mutex;
use toml_edit::{DocumentMut, Item};

/// A fitted parameter, resolved.
#[derive(Debug, Clone)]
pub struct Param {
    /// Its name in the scene (`b_table.b[1]`).
    pub name: String,
    /// Where it is written in the model's table.
    pub path: KeyPath,
    /// The scale searched on.
    pub scale: Scale,
    /// Bounds on the scale's axis (ln of the value on a log scale).
    pub axis: (f64, f64),
    /// Bounds in the parameter's unit.
    pub bounds: (f64, f64),
    /// Start value, in the parameter's unit.
    pub start: f64,
    /// Unit.
    pub unit: &'static str,
}

impl Param {
    /// The value at unit-box coordinate `x`.
    pub fn value(&self, x: f64) -> f64 {
        let v = self
            .scale
            .from_axis(self.axis.0 + x * (self.axis.1 - self.axis.0));
        // exp(ln) may step a bound by an ulp; the model would then refuse a valid bound.
        v.clamp(self.bounds.0, self.bounds.1)
    }

    /// The unit-box coordinate of `value`.
    pub fn unit_box(&self, value: f64) -> f64 {
        (self.scale.to_axis(value) - self.axis.0) / (self.axis.1 - self.axis.0)
    }
}

/// One evaluation, as `fit.csv` lists it.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// What it was for: `start`, `search`, `curvature`, `design`, `confirm`.
    pub phase: &'static str,
    /// Parameter values, in the `[fit]` table's order.
    pub values: Vec<f64>,
    /// The objective (infinite where the model could not run or a score is missing).
    pub objective: f64,
    /// Each term's weighted sum of squared residuals.
    pub terms: Vec<f64>,
    /// Residuals entering the objective (bins of a profile count one each).
    pub residuals: usize,
    /// The objective's residuals one by one, weighted (their squares sum to the objective
    /// for a deterministic model): a per-height distance term's bins, a target term's one.
    pub pieces: Vec<f64>,
    /// The group of each piece (a term at one height): neighbours in a group are
    /// neighbouring bins, whose errors may be correlated.
    pub groups: Vec<usize>,
    /// Why the objective is infinite, if it is.
    pub note: String,
    /// The scores of the evaluation.
    pub scores: Vec<Score>,
    /// Per piece, `(sigma, d dx / sigma)` of its bin ([`super::residuals::Bin`], both
    /// weighted as the piece; zeros for a target term's piece): how the reference's
    /// normalisation by its own flux moves it.
    pub flux: Vec<(f64, f64)>,
}

/// The fit's problem: the scene, what each evaluation needs, and the log of evaluations.
pub struct Problem<'a> {
    /// The scene being fitted.
    pub scene: &'a Scene,
    /// Its `[fit]` table.
    pub spec: &'a FitSpec,
    /// The fitted parameters.
    pub params: Vec<Param>,
    /// The scene's text, reduced to the reference and the fitted model, without `[fit]`.
    evaluation_doc: DocumentMut,
    /// The whole scene's text without `[fit]` (the fitted scene is written from it).
    whole_doc: DocumentMut,
    /// Index of the fitted model in the reduced scene.
    pub fitted: usize,
    /// Index of the reference model in the reduced scene, if the reference is a model.
    pub reference: Option<usize>,
    /// Reference data, if the scene names them.
    pub data: Option<ReferenceData>,
    /// The reference model's outcomes, run once.
    reference_jobs: Vec<JobOutcome>,
    /// Seed of the search (common random numbers).
    pub seed: u64,
    /// Worker threads per evaluation.
    pub threads: usize,
    /// The limits every evaluation's scene is held to.
    budget: Budget,
    /// Evaluations the search may still spend.
    remaining: Mutex<usize>,
    /// Every evaluation, in order.
    pub log: Mutex<Vec<Evaluation>>,
    /// Whether to print a line per evaluation.
    progress: bool,
}

/// The objective's pieces, their groups and their flux shares (as [`Evaluation`] holds them).
type Pieces = (Vec<f64>, Vec<usize>, Vec<(f64, f64)>);

/// The `[[model]]` array of tables of a scene document, mutable.
fn model_tables(doc: &mut DocumentMut) -> Option<&mut toml_edit::ArrayOfTables> {
    doc.get_mut("model")?.as_array_of_tables_mut()
}

/// The value at `path` of a `[[model]]` table, the preset's when the table has none.
fn read_value(table: &toml_edit::Table, path: &KeyPath) -> Option<f64> {
    let from = |item: &Item| -> Option<f64> {
        let mut item = item;
        for key in &path.keys {
            item = item.get(key.as_str())?;
        }
        let value = match path.index {
            Some(i) => item.as_array()?.get(i)?,
            None => item.as_value()?,
        };
        value
            .as_float()
            .or_else(|| value.as_integer().map(|i| i as f64))
    };
    let own = from(&Item::Table(table.clone()));
    own.or_else(|| {
        let preset = table.get("preset")?.as_str()?;
        let (_, text) = PRESETS.iter().find(|(n, _)| *n == preset)?;
        let doc: DocumentMut = text.parse().ok()?;
        from(doc.as_item())
    })
}

/// Writes `value` at `path` into a `[[model]]` table; the problem in words if the table's
/// shape does not hold it (an index past the array's end, a key under a non-table).
fn write_value(table: &mut toml_edit::Table, path: &KeyPath, value: f64) -> Result<(), String> {
    let mut item: &mut Item = table.entry(&path.keys[0]).or_insert(Item::None);
    for pair in path.keys.windows(2) {
        if !item.is_table_like() {
            return Err(format!("the model has no table {}", pair[0]));
        }
        item = &mut item[pair[1].as_str()];
    }
    if let Some(i) = path.index {
        let key = path.keys.last().expect("a key path has a key");
        let len = item.as_array().map(|a| a.len());
        item = match (item.get_mut(i), len) {
            (Some(slot), _) => slot,
            (None, Some(len)) => return Err(format!("{key} has {len} entries, so no index {i}")),
            (None, None) => return Err(format!("the model has no array {key}")),
        };
    }
    *item = toml_edit::value(value);
    Ok(())
}

impl<'a> Problem<'a> {
    /// The problem of fitting `scene` (which has a `[fit]` table): parameters resolved
    /// against the model's table, the evaluation scene made, the reference run once.
    pub fn new(
        scene: &'a Scene,
        seed: u64,
        threads: usize,
        budget: &Budget,
        progress: ProgressMode,
    ) -> Result<Problem<'a>> {
        let spec = scene.fit.as_ref().ok_or_else(|| {
            Error::Invalid(InvalidField::new("fit", "the scene has no [fit] table"))
        })?;
        let invalid = |field: String, problem: String| {
            scene.attribute(Error::Invalid(InvalidField::new(field, problem)))
        };
        let mut doc: DocumentMut = scene.text.parse().map_err(|e| {
            invalid(
                "fit".into(),
                format!("the scene does not parse as TOML: {e}"),
            )
        })?;
        doc.remove("fit");
        let whole_doc = doc.clone();
        let names: Vec<&str> = scene.models.iter().map(|m| m.name()).collect();
        let fitted_raw = names
            .iter()
            .position(|n| *n == spec.model)
            .expect("validated");
        let reference_raw = scene
            .compare
            .reference
            .as_ref()
            .and_then(|r| names.iter().position(|n| n == r));
        let kind = scene.models[fitted_raw].kind();
        let tables = model_tables(&mut doc).expect("a validated scene has models");
        let mut params = Vec::new();
        for (k, p) in spec.parameters.iter().enumerate() {
            let (entry, path) = parameters::lookup(kind, &p.name).expect("validated");
            let scale = p
                .scale
                .as_deref()
                .and_then(Scale::parse)
                .unwrap_or(entry.scale);
            let table = tables.get(fitted_raw).expect("validated");
            let axis = (scale.to_axis(p.min), scale.to_axis(p.max));
            let start = p
                .start
                .or_else(|| read_value(table, &path))
                .unwrap_or_else(|| scale.from_axis((axis.0 + axis.1) / 2.0));
            if !(start >= p.min && start <= p.max) {
                return Err(invalid(
                    format!("fit.parameter[{k}].start"),
                    format!(
                        "the model's own {} = {start} lies outside the bounds [{}, {}]: give a start",
                        p.name, p.min, p.max
                    ),
                ));
            }
            params.push(Param {
                name: p.name.clone(),
                path,
                scale,
                axis,
                bounds: (p.min, p.max),
                start,
                unit: entry.unit,
            });
        }
        // The evaluation scene: the reference and the fitted model only, no bands (they name
        // other models), no [fit], the fitted model's replicas as the fit asks.
        let keep: Vec<usize> = (0..names.len())
            .filter(|&i| i == fitted_raw || Some(i) == reference_raw)
            .collect();
        let mut index = 0;
        tables.retain(|_| {
            let kept = keep.contains(&index);
            index += 1;
            kept
        });
        doc.insert("name", toml_edit::value(scene.name.as_str()));
        if let Some(compare) = doc.get_mut("compare").and_then(Item::as_table_like_mut) {
            compare.remove("band");
        }
        let fitted = keep.iter().position(|&i| i == fitted_raw).expect("kept");
        let reference = reference_raw.and_then(|r| keep.iter().position(|&i| i == r));
        let replicas = spec.replicas.unwrap_or_else(|| {
            scene
                .compare
                .model_replicas
                .get(&spec.model)
                .copied()
                .unwrap_or(scene.compare.replicas)
        });
        let mut problem = Problem {
            scene,
            spec,
            params,
            evaluation_doc: doc,
            whole_doc,
            fitted,
            reference,
            data: crate::compare::reference_data(scene)?,
            reference_jobs: Vec::new(),
            seed,
            threads,
            budget: budget.clone(),
            remaining: Mutex::new(spec.budget),
            log: Mutex::new(Vec::new()),
            progress: progress != ProgressMode::None,
        };
        problem.set_replicas(replicas);
        // The start must run: a table the values cannot be written into is bad input.
        let start: Vec<f64> = problem.params.iter().map(|p| p.start).collect();
        let first = problem.scene_at(&start, replicas)?;
        if let Some(r) = problem.reference {
            let indices: Vec<usize> = jobs::job_list(&first)
                .iter()
                .enumerate()
                .filter(|(_, (m, _))| *m == r)
                .map(|(i, _)| i)
                .collect();
            problem.reference_jobs = jobs::run_jobs(
                &first,
                seed,
                threads,
                ProgressMode::None,
                scores::needs(&first),
                &indices,
            )?;
        }
        Ok(problem)
    }

    /// Sets the fitted model's replicas in the evaluation scene.
    fn set_replicas(&mut self, replicas: usize) {
        let name = self.spec.model.clone();
        let compare = self.evaluation_doc["compare"]
            .or_insert(toml_edit::table())
            .as_table_like_mut()
            .expect("[compare] is a table");
        let map = compare
            .entry("model_replicas")
            .or_insert(toml_edit::value(toml_edit::InlineTable::new()));
        if let Some(t) = map.as_table_like_mut() {
            t.insert(&name, toml_edit::value(replicas as i64));
        }
    }

    /// The scene text with `values` written into the fitted model's table, reduced to the
    /// evaluation's models when `reduced`, else the whole scene without `[fit]`.
    pub fn text_at(&self, values: &[f64], reduced: bool) -> Result<String> {
        let mut doc = if reduced {
            self.evaluation_doc.clone()
        } else {
            self.whole_doc.clone()
        };
        let fitted = if reduced {
            self.fitted
        } else {
            self.scene
                .models
                .iter()
                .position(|m| m.name() == self.spec.model)
                .expect("validated")
        };
        let table = model_tables(&mut doc)
            .and_then(|t| t.get_mut(fitted))
            .expect("the fitted model's table");
        for (k, (p, &v)) in self.params.iter().zip(values).enumerate() {
            write_value(table, &p.path, v).map_err(|problem| {
                self.scene.attribute(Error::Invalid(InvalidField::new(
                    format!("fit.parameter[{k}].name"),
                    format!(
                        "cannot set {} in model {:?}: {problem}",
                        p.name, self.spec.model
                    ),
                )))
            })?;
        }
        Ok(doc.to_string())
    }

    /// The evaluation scene at `values` with `replicas` of the fitted model.
    pub fn scene_at(&self, values: &[f64], replicas: usize) -> Result<Scene> {
        let mut doc: DocumentMut = self
            .text_at(values, true)?
            .parse()
            .expect("written by toml_edit");
        if let Some(t) = doc["compare"]["model_replicas"].as_table_like_mut() {
            t.insert(&self.spec.model, toml_edit::value(replicas as i64));
        }
        let text = doc.to_string();
        Scene::parse_with(&text, &self.scene.file, &self.scene.name, &self.budget).map_err(|e| {
            let named = values
                .iter()
                .zip(&self.params)
                .map(|(v, p)| format!("{} = {v}", p.name))
                .collect::<Vec<_>>()
                .join(", ");
            match e {
                Error::SceneInvalid { file, source } => Error::SceneInvalid {
                    file,
                    source: InvalidField::new(
                        source.field.clone(),
                        format!("{} (with the fit's {named})", source.problem),
                    ),
                },
                other => other,
            }
        })
    }

    /// Evaluates the objective at `values` for `phase`, with `replicas` of the fitted model
    /// from `seed`; counted against the budget unless `free`. Returns the evaluation and the
    /// fitted model's outcomes (for the bootstrap); `Ok(None)` when the budget is spent.
    pub fn evaluate(
        &self,
        values: &[f64],
        phase: &'static str,
        replicas: usize,
        seed: u64,
        free: bool,
    ) -> Result<Option<(Evaluation, Vec<JobOutcome>)>> {
        if !free {
            let mut left = self.remaining.lock().expect("no poisoning");
            if *left == 0 {
                return Ok(None);
            }
            *left -= 1;
        }
        let outcome = match self.scene_at(values, replicas) {
            Ok(scene) => {
                let list = jobs::job_list(&scene);
                let indices: Vec<usize> = (0..list.len())
                    .filter(|&i| list[i].0 == self.fitted)
                    .collect();
                let fitted = jobs::run_jobs(
                    &scene,
                    seed,
                    self.threads,
                    ProgressMode::None,
                    scores::needs(&scene),
                    &indices,
                )?;
                let evaluation = self.score(&scene, &fitted, phase, values);
                (evaluation, fitted)
            }
            // A value the model refuses (a law negative somewhere): not a point to go to.
            Err(e) if e.is_bad_input() => (
                Evaluation {
                    phase,
                    values: values.to_vec(),
                    objective: f64::INFINITY,
                    terms: vec![f64::NAN; self.spec.objective.len()],
                    residuals: 0,
                    pieces: Vec::new(),
                    groups: Vec::new(),
                    flux: Vec::new(),
                    note: e.to_string(),
                    scores: Vec::new(),
                },
                Vec::new(),
            ),
            Err(e) => return Err(e),
        };
        if self.progress {
            let log = self.log.lock().expect("no poisoning");
            eprintln!(
                "fit {:>4} {:<9} objective {:<12.6e} {}",
                log.len(),
                phase,
                outcome.0.objective,
                self.params
                    .iter()
                    .zip(values)
                    .map(|(p, v)| format!("{} = {v:.6}", p.name))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        self.log
            .lock()
            .expect("no poisoning")
            .push(outcome.0.clone());
        Ok(Some(outcome))
    }

    /// The evaluation of `values` from the fitted model's outcomes `fitted` (replicas in
    /// order) beside the cached reference: scores, residuals and the objective.
    pub fn score(
        &self,
        scene: &Scene,
        fitted: &[JobOutcome],
        phase: &'static str,
        values: &[f64],
    ) -> Evaluation {
        self.score_against(scene, fitted, &self.reference_jobs, phase, values)
    }

    /// [`Problem::score`] against the reference model's outcomes `reference` (a bootstrap
    /// resample of them) instead of the cached ones.
    pub fn score_against(
        &self,
        scene: &Scene,
        fitted: &[JobOutcome],
        reference: &[JobOutcome],
        phase: &'static str,
        values: &[f64],
    ) -> Evaluation {
        // Job order: the reduced scene's models in order, each model's replicas in order.
        let (first, second) = if self.reference.is_some_and(|r| r < self.fitted) {
            (reference, fitted)
        } else {
            (fitted, reference)
        };
        let outcomes = Outcomes::of_jobs(
            scene,
            first.iter().chain(second).collect(),
            self.data.as_ref(),
        );
        // The start and the fitted values get every score (the report's table); the search
        // only those its objective names.
        let scores = if matches!(phase, "start" | "confirm") {
            scores::score_all(&outcomes).scores
        } else {
            let wanted: Vec<&str> = self
                .spec
                .objective
                .iter()
                .map(|t| t.score.as_str())
                .collect();
            scores::score_only(&outcomes, &wanted).scores
        };
        let bins = fitted.first().map_or(Vec::new(), |o| {
            o.profiles.iter().map(|(h, b)| (*h, b.len())).collect()
        });
        let squared = self.squared_distances(&outcomes);
        let by_bin = self.bin_residuals(&outcomes);
        let (terms, residuals, note, (pieces, groups, flux)) =
            self.objective(&scores, &squared, &by_bin, &bins);
        let objective = if note.is_empty() {
            terms.iter().sum()
        } else {
            f64::INFINITY
        };
        Evaluation {
            phase,
            values: values.to_vec(),
            objective,
            terms,
            residuals,
            note,
            scores,
            pieces,
            groups,
            flux,
        }
    }

    /// Per profile height, the debiased squared relative L2 distance of the fitted model's
    /// expected profile from the reference model's (`mean_flow_l2`) and from the data's
    /// (`data_l2`), not clipped at zero: the scores report its square root clipped at zero,
    /// which is flat wherever the noise exceeds the difference, while the unclipped estimate
    /// is unbiased for the squared distance everywhere, so the search can still tell a
    /// closer point from a farther one there.
    fn squared_distances(&self, o: &Outcomes) -> Vec<(&'static str, f64, f64)> {
        let mut out = Vec::new();
        let fitted = o.of(self.fitted);
        for (k, &h) in o.heights.iter().enumerate() {
            let replicas: Vec<&[(f64, f64)]> =
                fitted.iter().map(|j| j.profiles[k].1.as_slice()).collect();
            if replicas.is_empty() {
                continue;
            }
            if let Some(r) = self.reference {
                let reference: Vec<&[(f64, f64)]> =
                    o.of(r).iter().map(|j| j.profiles[k].1.as_slice()).collect();
                out.push((
                    "mean_flow_l2",
                    h,
                    debiased_squared_distance(&replicas, &reference),
                ));
            }
            if let Some(bins) = self
                .data
                .as_ref()
                .and_then(|d| d.profile_on(h, &o.mean_profile(self.fitted, k)))
            {
                out.push((
                    "data_l2",
                    h,
                    debiased_squared_distance(&replicas, &[bins.bins.as_slice()]),
                ));
            }
        }
        out
    }

    /// Each term's weighted sum of squared residuals (for `mean_flow_l2` and `data_l2` the
    /// unclipped debiased squared distances), the number of residuals, what is missing
    /// (empty when every score was there), and the weighted residuals one by one with their
    /// groups (`by_bin`'s bins for a per-height term, else the term's one residual).
    fn objective(
        &self,
        scores: &[Score],
        squared: &[(&'static str, f64, f64)],
        by_bin: &[(&'static str, f64, Vec<super::residuals::Bin>)],
        bins: &[(f64, usize)],
    ) -> (Vec<f64>, usize, String, Pieces) {
        let model = self.spec.model.as_str();
        let reference_name = self
            .reference
            .map(|_| self.scene.compare.reference.clone().unwrap_or_default());
        let find = |who: &str, score: &str, h: Option<f64>| {
            scores.iter().find(|s| {
                s.model == who
                    && s.score == score
                    && match (s.height, h) {
                        (Some(a), Some(b)) => (a - b).abs() < 1e-9,
                        (None, None) => true,
                        _ => false,
                    }
            })
        };
        let (mut terms, mut count, mut missing) = (Vec::new(), 0, Vec::new());
        let (mut pieces, mut groups, mut flux) = (Vec::new(), Vec::new(), Vec::new());
        for t in &self.spec.objective {
            let residual = Residual::of(&t.score).expect("validated");
            let heights: Vec<Option<f64>> = if PER_HEIGHT.contains(&t.score.as_str()) {
                t.heights
                    .clone()
                    .unwrap_or_else(|| bins.iter().map(|b| b.0).collect())
                    .into_iter()
                    .map(Some)
                    .collect()
            } else {
                vec![None]
            };
            let mut sum = 0.0;
            for h in heights {
                let unclipped = h.and_then(|h| {
                    squared
                        .iter()
                        .find(|(name, at, _)| *name == t.score && (at - h).abs() < 1e-9)
                        .map(|s| s.2)
                });
                let value = find(model, &t.score, h).map(|s| s.value);
                let r = match (residual, value) {
                    (Residual::Distance, Some(v)) => v,
                    (Residual::ChiSquared, Some(v)) => v.max(0.0).sqrt(),
                    (Residual::Target, Some(v)) => {
                        let target = t.target.or_else(|| {
                            reference_name
                                .as_deref()
                                .and_then(|r| find(r, &t.score, h))
                                .or_else(|| find("data", &t.score, h))
                                .map(|s| s.value)
                        });
                        match target {
                            Some(target) if v > 0.0 && target > 0.0 => (v / target).ln(),
                            _ => f64::NAN,
                        }
                    }
                    (_, None) => f64::NAN,
                };
                if !r.is_finite() {
                    missing.push(match h {
                        Some(h) => format!("{} at z = {h} d", t.score),
                        None => t.score.clone(),
                    });
                    continue;
                }
                sum += t.weight * unclipped.filter(|d| d.is_finite()).unwrap_or(r * r);
                let group = groups.last().map_or(0, |g| g + 1);
                let own = h.and_then(|h| {
                    by_bin
                        .iter()
                        .find(|(name, at, v)| {
                            *name == t.score && (at - h).abs() < 1e-9 && !v.is_empty()
                        })
                        .map(|b| b.2.clone())
                });
                let root = t.weight.sqrt();
                let own = own.unwrap_or_else(|| {
                    vec![super::residuals::Bin {
                        r,
                        sigma: 0.0,
                        flux: 0.0,
                    }]
                });
                for b in own {
                    pieces.push(root * b.r);
                    groups.push(group);
                    flux.push((b.sigma / root, b.flux * root));
                }
                count += match (residual, h) {
                    (Residual::Distance | Residual::ChiSquared, Some(h)) => bins
                        .iter()
                        .find(|b| (b.0 - h).abs() < 1e-9)
                        .map_or(1, |b| b.1),
                    _ => 1,
                };
            }
            terms.push(sum);
        }
        let note = if missing.is_empty() {
            String::new()
        } else {
            format!("not scored: {}", missing.join(", "))
        };
        (terms, count, note, (pieces, groups, flux))
    }

    /// The reference model's outcomes (empty when the reference is data).
    pub fn reference_outcomes(&self) -> &[JobOutcome] {
        &self.reference_jobs
    }

    /// The fitted model's replicas per search evaluation.
    pub fn replicas(&self) -> usize {
        self.evaluation_doc["compare"]["model_replicas"][self.spec.model.as_str()]
            .as_integer()
            .map_or(1, |r| r as usize)
    }
}
