//! `siloflow fit`: a model's parameters fitted to the scene's reference (a DEM dump or another
//! model as `[compare] reference`, or measured data as `reference_data`), by the scores
//! `siloflow compare` makes, with the parameters' uncertainties.
//!
//! Each evaluation writes the parameter values into the fitted model's `[[model]]` table (so
//! the model's own validation applies), runs the fitted model's jobs (the reference's once)
//! and scores them as `compare` does; the objective is the weighted sum of squared
//! residuals of the scores the `[fit]` table names ([`spec`]). A deterministic model (the
//! CKM) is fitted by BFGS and its uncertainty read from the curvature at the optimum, the
//! misfit taken as the noise (`cov = 2 s^2 H^-1`, `s^2 = J / (N - n)`, N residuals, as a
//! least-squares fit without given errors); a stochastic model is fitted by Nelder-Mead with
//! the same seeds at every evaluation (common random numbers), then a design about the
//! optimum is run, a quadratic surface fitted to it gives the optimum, the bootstrap over the
//! replicas refits the surface for the intervals, and the optimum is re-run with fresh seeds
//! and more replicas for the scores it reaches.

pub mod optimise;
pub mod output;
pub mod parameters;
pub mod problem;
pub mod residuals;
pub mod sandwich;
pub mod spec;
pub mod uncertainty;

pub use output::write;
pub use spec::FitSpec;

use crate::budget::Budget;
use crate::compare::Score;
use crate::compare::jobs::JobOutcome;
use crate::driver::ProgressMode;
use crate::error::Result;
use crate::scene::Scene;
use nalgebra::DMatrix;
use optimise::{Ending, Objective};
use problem::{Evaluation, Problem};
use sandwich::curvature;
use spec::{Method, deterministic};
use std::cell::RefCell;
use uncertainty::bootstrap;

/// A fitted parameter's result.
#[derive(Debug, Clone)]
pub struct Fitted {
    /// Name in the scene.
    pub name: String,
    /// Unit.
    pub unit: &'static str,
    /// Start value.
    pub start: f64,
    /// Fitted value.
    pub value: f64,
    /// 95 % interval, when one could be given.
    pub interval: Option<(f64, f64)>,
    /// Bounds.
    pub bounds: (f64, f64),
    /// The scale searched on.
    pub scale: &'static str,
    /// Whether the value lies at (within 1e-6 of the range from) a bound.
    pub at_bound: bool,
    /// Whether the interval was clipped at a bound (it reached past it).
    pub clipped: bool,
}

/// What a fit found.
#[derive(Debug, Clone)]
pub struct FitResult {
    /// The fitted model's name.
    pub model: String,
    /// The method used.
    pub method: Method,
    /// Each parameter's result, in the `[fit]` table's order.
    pub parameters: Vec<Fitted>,
    /// Correlation matrix of the parameters (on their scales), when intervals were given.
    pub correlation: Option<DMatrix<f64>>,
    /// How the intervals were made, in words.
    pub uncertainty: String,
    /// Why the search ended, in words.
    pub ending: String,
    /// Whether the fit improved on the start.
    pub improved: bool,
    /// Every evaluation, in order (`fit.csv`).
    pub log: Vec<Evaluation>,
    /// The start evaluation.
    pub start: Evaluation,
    /// The evaluation at the fitted values (the confirming re-run for a stochastic model).
    pub best: Evaluation,
    /// The scene at the fitted values (`fitted.toml`), without `[fit]`.
    pub fitted_scene: String,
    /// Profiles for the before/after charts: per height (d), the reference's, the start's and
    /// the fitted model's replica-mean bins `(x [d], v_z / Q [1/d])`.
    pub profiles: Vec<(f64, ProfileTriple)>,
    /// Replicas behind the best evaluation.
    pub confirm_replicas: usize,
    /// A stochastic model's effective (long-run) b (d) at the fitted values, and its 95 %
    /// interval from the refits' estimates when they give one: the walk's own parameters
    /// are not b.
    pub effective_b: Option<(f64, Option<(f64, f64)>)>,
}

/// The reference's, the start's and the fit's profile at one height.
pub type ProfileTriple = [Vec<(f64, f64)>; 3];

/// The search's view of the problem: unit-box points to evaluations, the best kept.
struct Search<'p, 'a> {
    problem: &'p Problem<'a>,
    replicas: usize,
    /// The first error of an evaluation (an I/O failure, a model error), which ends the fit.
    failure: RefCell<Option<crate::error::Error>>,
    /// Objectives already evaluated, by the points' bits: the searches ask for some points
    /// twice (a gradient at the line search's accepted point), which costs nothing twice.
    seen: RefCell<std::collections::HashMap<Vec<u64>, f64>>,
    /// The objective given where the model cannot run: far above the start's.
    wall: f64,
    /// Why the search was stopped short of its budget (a non-finite point, endless asks).
    stopped: RefCell<Option<String>>,
    /// Every ask so far, cached or not: bounds a search that keeps asking for points it
    /// already has (they cost no evaluation) to [`Search::asks_limit`].
    asks: std::cell::Cell<usize>,
    /// The most asks allowed.
    asks_limit: usize,
}

/// Asks allowed per evaluation of the budget: a line search asks for a point or two again,
/// never hundreds of times.
const ASKS_PER_EVALUATION: usize = 50;

impl Objective for Search<'_, '_> {
    fn at(&self, x: &[f64]) -> Option<f64> {
        if self.failure.borrow().is_some() || self.stopped.borrow().is_some() {
            return None;
        }
        self.asks.set(self.asks.get() + 1);
        if self.asks.get() > self.asks_limit {
            *self.stopped.borrow_mut() = Some(format!(
                "stopped: the search asked for points it had already evaluated {} times without converging",
                self.asks_limit
            ));
            return None;
        }
        // A non-finite point (NaN from an infinite slope) is no place to evaluate or cache:
        // the search ends there, with the best point so far.
        if x.iter().any(|v| !v.is_finite()) {
            *self.stopped.borrow_mut() =
                Some("stopped: the search stepped to a non-finite point".into());
            return None;
        }
        let key: Vec<u64> = x.iter().map(|v| v.to_bits()).collect();
        if let Some(&v) = self.seen.borrow().get(&key) {
            return Some(v);
        }
        let values: Vec<f64> = self
            .problem
            .params
            .iter()
            .zip(x)
            .map(|(p, &x)| p.value(x))
            .collect();
        match self
            .problem
            .evaluate(&values, "search", self.replicas, self.problem.seed, false)
        {
            Ok(Some((e, _))) => {
                // A point the model refuses (a law negative somewhere) is made a high wall,
                // not an infinity, which the line search would stop on.
                let v = if e.objective.is_finite() {
                    e.objective
                } else {
                    self.wall
                };
                self.seen.borrow_mut().insert(key, v);
                Some(v)
            }
            Ok(None) => None,
            Err(e) => {
                *self.failure.borrow_mut() = Some(e);
                None
            }
        }
    }
}

/// Fits the scene's `[fit]` model with `seed` on `threads` threads per evaluation, each
/// evaluation's scene held to `budget`.
pub fn fit(
    scene: &Scene,
    seed: u64,
    threads: usize,
    budget: &Budget,
    progress: ProgressMode,
) -> Result<FitResult> {
    let problem = Problem::new(scene, seed, threads, budget, progress)?;
    let spec = problem.spec;
    let kind = scene
        .models
        .iter()
        .find(|m| m.name() == spec.model)
        .expect("validated")
        .kind();
    let method = spec.method(kind);
    let replicas = problem.replicas();
    let start_values: Vec<f64> = problem.params.iter().map(|p| p.start).collect();
    let (start, start_jobs) = problem
        .evaluate(&start_values, "start", replicas, seed, false)?
        .expect("the budget allows the start");
    // A search needs a finite objective where it starts: every slope from an infinite one is
    // NaN (and the wall, a multiple of it, infinite too). At a start the scene's checks let
    // through, an infinite objective is a score the model does not make there.
    if !start.objective.is_finite() {
        return Err(infinite_start(scene, &problem, &start_values, &start.note));
    }
    let search = Search {
        problem: &problem,
        replicas,
        failure: RefCell::new(None),
        seen: RefCell::new(std::collections::HashMap::new()),
        wall: 1e3 * (1.0 + start.objective),
        stopped: RefCell::new(None),
        asks: std::cell::Cell::new(0),
        asks_limit: ASKS_PER_EVALUATION * spec.budget.max(1) + 1000,
    };
    let x0: Vec<f64> = problem.params.iter().map(|p| p.unit_box(p.start)).collect();
    let iterations = spec.budget as u64;
    let ending = match method {
        Method::Bfgs => optimise::bfgs(&search, &x0, iterations),
        // The simplex stops once its values agree to a millionth of the start's objective.
        Method::NelderMead => {
            optimise::nelder_mead(&search, &x0, 1e-6 * start.objective.max(1e-300), iterations)
        }
    };
    if let Some(e) = search.failure.into_inner() {
        return Err(e);
    }
    let ending = match (ending, search.stopped.into_inner()) {
        (_, Some(why)) => why,
        (Ending::Converged(s), None) => s,
        (Ending::Budget, None) => format!("the budget of {} evaluations was spent", spec.budget),
    };
    let best_search = problem
        .log
        .lock()
        .expect("no poisoning")
        .iter()
        .filter(|e| e.objective.is_finite())
        .min_by(|a, b| a.objective.total_cmp(&b.objective))
        .cloned()
        .unwrap_or_else(|| start.clone());
    let uncertainty = if deterministic(kind) {
        curvature(&problem, &best_search)?
    } else {
        bootstrap(&problem, &best_search, replicas)?
    };
    let effective_b = if deterministic(kind) {
        None
    } else {
        Some(effective_b(&problem, &uncertainty)?)
    };
    let uncertainty::Uncertainty {
        values,
        intervals,
        clipped,
        correlation,
        how,
        ..
    } = uncertainty;
    let confirm_replicas = if deterministic(kind) {
        1
    } else {
        spec.confirm_replicas
    };
    let (best, best_jobs) = if deterministic(kind) && values == best_search.values {
        let (e, jobs) = problem
            .evaluate(&values, "confirm", 1, seed, true)?
            .expect("free");
        (e, jobs)
    } else {
        // Fresh seeds: the confirming run shares no stream with the search.
        problem
            .evaluate(
                &values,
                "confirm",
                confirm_replicas,
                seed ^ 0x9e37_79b9_7f4a_7c15,
                true,
            )?
            .expect("free")
    };
    let improved = best_search.objective < start.objective * (1.0 - 1e-9);
    let parameters = problem
        .params
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let x = p.unit_box(values[i]);
            Fitted {
                name: p.name.clone(),
                unit: p.unit,
                start: p.start,
                value: values[i],
                interval: intervals[i],
                clipped: clipped[i],
                bounds: p.bounds,
                scale: p.scale.name(),
                at_bound: !(1e-6..=1.0 - 1e-6).contains(&x),
            }
        })
        .collect();
    let profiles = profile_triples(&problem, &start_jobs, &best_jobs);
    let log = problem.log.lock().expect("no poisoning").clone();
    Ok(FitResult {
        model: spec.model.clone(),
        method,
        parameters,
        correlation,
        uncertainty: how,
        ending,
        improved,
        log,
        start,
        best,
        fitted_scene: problem.text_at(&values, false)?,
        profiles,
        confirm_replicas,
        effective_b,
    })
}

/// The fitted model's nominal b (d, a spot walk's long-run b, a void lattice's geometric b) at
/// the fitted values, and its Student-t interval over the refits' estimates (three or more).
fn effective_b(
    problem: &Problem,
    u: &uncertainty::Uncertainty,
) -> Result<(f64, Option<(f64, f64)>)> {
    let b_at = |values: &[f64]| -> Result<f64> {
        Ok(problem.scene_at(values, 1)?.models[problem.fitted].nominal_b())
    };
    let b = b_at(&u.values)?;
    if u.estimates.len() < 3 || u.intervals.iter().all(Option::is_none) {
        return Ok((b, None));
    }
    let bs: Vec<f64> = u.estimates.iter().map(|e| b_at(e)).collect::<Result<_>>()?;
    let k = bs.len() as f64;
    let mean = bs.iter().sum::<f64>() / k;
    let sd = (bs.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (k - 1.0)).sqrt();
    let half = uncertainty::t_975(k - 1.0) * sd;
    Ok((b, Some((b - half, b + half))))
}

/// The refusal of a fit whose objective is not finite at the start `start_values`, the
/// evaluation's note saying why (cut to 200 characters).
fn infinite_start(
    scene: &Scene,
    problem: &Problem,
    start_values: &[f64],
    note_in_full: &str,
) -> crate::error::Error {
    let values: Vec<String> = problem
        .params
        .iter()
        .zip(start_values)
        .map(|(p, v)| format!("{} = {v}", p.name))
        .collect();
    let note: String = note_in_full.chars().take(200).collect();
    crate::error::Error::SceneInvalid {
        file: scene.file.clone(),
        source: crate::InvalidField::new(
            "fit.objective",
            format!(
                "cannot be computed at the start ({}): {}{}; fit to scores the model {} makes",
                values.join(", "),
                note,
                if note_in_full.chars().count() > 200 {
                    "..."
                } else {
                    ""
                },
                problem.spec.model
            ),
        ),
    }
}

/// Per profile height, the reference's, the start's and the fit's replica-mean profiles.
fn profile_triples(
    problem: &Problem,
    start: &[JobOutcome],
    best: &[JobOutcome],
) -> Vec<(f64, ProfileTriple)> {
    let mean = |jobs: &[JobOutcome], k: usize| {
        crate::compare::scores::mean_profile(&jobs.iter().collect::<Vec<_>>(), k)
    };
    let Some(first) = start.first() else {
        return Vec::new();
    };
    (0..first.profiles.len())
        .map(|k| {
            let h = first.profiles[k].0;
            let model = mean(start, k);
            let reference = match problem.reference_outcomes() {
                r if !r.is_empty() => mean(r, k),
                _ => problem
                    .data
                    .as_ref()
                    .and_then(|d| d.profile_on(h, &model))
                    .map_or(Vec::new(), |p| p.bins),
            };
            (h, [reference, model, mean(best, k)])
        })
        .collect()
}

/// The scores of an evaluation for `model`, for the report.
pub fn scores_of<'e>(e: &'e Evaluation, model: &str) -> Vec<&'e Score> {
    e.scores.iter().filter(|s| s.model == model).collect()
}
