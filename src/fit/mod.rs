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
pub mod spec;

pub use output::write;
pub use spec::FitSpec;

use crate::budget::Budget;
use crate::compare::Score;
use crate::compare::jobs::JobOutcome;
use crate::driver::ProgressMode;
use crate::error::Result;
use crate::rng::SimRng;
use crate::scene::Scene;
use nalgebra::DMatrix;
use optimise::{Ending, Objective};
use problem::{Evaluation, Problem};
use rand::RngExt;
use rand::SeedableRng;
use spec::{Method, deterministic};
use std::cell::RefCell;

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
}

impl Objective for Search<'_, '_> {
    fn at(&self, x: &[f64]) -> Option<f64> {
        if self.failure.borrow().is_some() {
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
    let search = Search {
        problem: &problem,
        replicas,
        failure: RefCell::new(None),
        seen: RefCell::new(std::collections::HashMap::new()),
        wall: 1e3 * (1.0 + start.objective),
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
    let ending = match ending {
        Ending::Converged(s) => s,
        Ending::Budget => format!("the budget of {} evaluations was spent", spec.budget),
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
    let (values, intervals, correlation, how) = uncertainty;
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
                interval: intervals.as_ref().map(|iv| iv[i]),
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
    })
}

/// The fitted values, their 95 % intervals, the correlation matrix and how they were made.
type Uncertainty = (
    Vec<f64>,
    Option<Vec<(f64, f64)>>,
    Option<DMatrix<f64>>,
    String,
);

/// A deterministic optimum's intervals from the curvature: the Hessian on the parameters'
/// axes by central differences (steps 1e-3 of each range), `cov = 2 s^2 H^-1` with
/// `s^2 = J / (N - n)`.
fn curvature(problem: &Problem, best: &Evaluation) -> Result<Uncertainty> {
    let values = best.values.clone();
    let params = &problem.params;
    let n = params.len();
    let centre: Vec<f64> = params
        .iter()
        .zip(&values)
        .map(|(p, &v)| p.scale.to_axis(v))
        .collect();
    let h: Vec<f64> = params
        .iter()
        .map(|p| 1e-3 * (p.axis.1 - p.axis.0))
        .collect();
    let near_bound = params
        .iter()
        .zip(&centre)
        .zip(&h)
        .any(|((p, &c), &h)| c - 2.0 * h < p.axis.0 || c + 2.0 * h > p.axis.1);
    if near_bound {
        return Ok((
            values,
            None,
            None,
            "no interval: the optimum lies at a bound, where the curvature says nothing".into(),
        ));
    }
    let points = optimise::design(&centre, &h);
    let mut f = Vec::with_capacity(points.len());
    for (k, p) in points.iter().enumerate() {
        if k == 0 {
            f.push(best.objective);
            continue;
        }
        let v: Vec<f64> = params
            .iter()
            .zip(p)
            .map(|(q, &a)| q.scale.from_axis(a))
            .collect();
        let (e, _) = problem
            .evaluate(&v, "curvature", 1, problem.seed, true)?
            .expect("free");
        f.push(e.objective);
    }
    let hess = optimise::hessian(&f, &h);
    let dof = best.residuals.saturating_sub(n).max(1) as f64;
    let s2 = best.objective / dof;
    let Some(inverse) = hess.clone().cholesky().map(|c| c.inverse()) else {
        return Ok((
            values,
            None,
            None,
            "no interval: the curvature at the optimum is not positive definite (a flat or degenerate direction)".into(),
        ));
    };
    let cov = inverse * (2.0 * s2);
    let intervals = (0..n)
        .map(|i| {
            let sd = cov[(i, i)].max(0.0).sqrt();
            let p = &params[i];
            (
                p.scale.from_axis(centre[i] - 1.96 * sd),
                p.scale.from_axis(centre[i] + 1.96 * sd),
            )
        })
        .collect();
    Ok((
        values,
        Some(intervals),
        Some(correlation(&cov)),
        format!(
            "95 % intervals from the curvature at the optimum (central differences, steps 1e-3 of each range on its scale): cov = 2 s^2 H^-1 with s^2 = J / (N - n) = {:.3e} over N = {} residuals, the misfit taken as the noise",
            s2, best.residuals
        ),
    ))
}

/// A stochastic optimum: the design about the search's best (steps `design_step` of each
/// range, with the search's seeds), a quadratic surface fitted to it gives the fitted values,
/// and `bootstrap` resamples of the replicas (the same resample at every design point, so
/// the seeds stay common) refit the surface for the percentile intervals.
fn bootstrap(problem: &Problem, best: &Evaluation, replicas: usize) -> Result<Uncertainty> {
    let params = &problem.params;
    let n = params.len();
    let spec = problem.spec;
    let centre: Vec<f64> = params
        .iter()
        .zip(&best.values)
        .map(|(p, &v)| p.scale.to_axis(v))
        .collect();
    let h: Vec<f64> = params
        .iter()
        .map(|p| spec.design_step * (p.axis.1 - p.axis.0))
        .collect();
    let Design {
        centre,
        points,
        runs: design,
        surface,
        rounds,
    } = match settle_design(problem, centre, &h, replicas)? {
        Ok(d) => d,
        Err(why) => return Ok((best.values.clone(), None, None, why)),
    };
    let clamp = |m: Vec<f64>| -> Vec<f64> {
        // Never beyond the design by more than two steps, nor outside the bounds.
        (0..n)
            .map(|i| {
                m[i].clamp(centre[i] - 2.0 * h[i], centre[i] + 2.0 * h[i])
                    .clamp(params[i].axis.0, params[i].axis.1)
            })
            .collect()
    };
    let to_values = |axis: &[f64]| -> Vec<f64> {
        params
            .iter()
            .zip(axis)
            .map(|(p, &a)| p.scale.from_axis(a).clamp(p.bounds.0, p.bounds.1))
            .collect()
    };
    let Some(surface) = surface else {
        return Ok((
            best.values.clone(),
            None,
            None,
            format!(
                "no interval: the quadratic surface fitted to the {}-point design about the search's best is not convex there; the fitted values are the search's best",
                points.len()
            ),
        ));
    };
    let fitted = to_values(&clamp(surface));
    // Resamples of fewer than four replicas have too few distinct outcomes to be an interval
    // (two replicas give three), so none is given.
    if replicas < 4 || spec.bootstrap == 0 {
        return Ok((
            fitted,
            None,
            None,
            format!(
                "no interval: the bootstrap needs four or more replicas per evaluation (two give three distinct resamples) and bootstrap > 0 (got {replicas} and {})",
                spec.bootstrap
            ),
        ));
    }
    let Resampled {
        minima,
        failed,
        clamped,
    } = resample_minima(problem, &design, &points, &centre, &h, replicas, &clamp)?;
    // Minima cut at the design's edge would make the percentiles the edge's, not the data's.
    if clamped * 20 > minima.len() {
        return Ok((
            fitted,
            None,
            None,
            format!(
                "no interval: {clamped} of {} bootstrap surfaces had their minimum beyond the design (more than 1 in 20), so the replicas do not bound the parameters there",
                minima.len()
            ),
        ));
    }
    if minima.len() < 20 {
        return Ok((
            fitted,
            None,
            None,
            format!(
                "no interval: only {} of {} bootstrap surfaces had a minimum",
                minima.len(),
                spec.bootstrap
            ),
        ));
    }
    let intervals = (0..n)
        .map(|i| {
            let mut a: Vec<f64> = minima.iter().map(|m| m[i]).collect();
            a.sort_by(f64::total_cmp);
            let q = |p: f64| a[((p * (a.len() - 1) as f64).round() as usize).min(a.len() - 1)];
            let p = &params[i];
            (p.scale.from_axis(q(0.025)), p.scale.from_axis(q(0.975)))
        })
        .collect();
    let mean: Vec<f64> = (0..n)
        .map(|i| minima.iter().map(|m| m[i]).sum::<f64>() / minima.len() as f64)
        .collect();
    let cov = DMatrix::from_fn(n, n, |i, j| {
        minima
            .iter()
            .map(|m| (m[i] - mean[i]) * (m[j] - mean[j]))
            .sum::<f64>()
            / (minima.len() - 1) as f64
    });
    Ok((
        fitted,
        Some(intervals),
        Some(correlation(&cov)),
        format!(
            "the fitted values are the minimum of a quadratic surface fitted to a {}-point design about the search's best{} (steps {} of each range on its scale, {replicas} replicas each, the search's seeds); 95 % intervals are the 2.5 and 97.5 percentiles of that minimum over {} bootstrap resamples of the replicas ({failed} resamples without a minimum left out)",
            points.len(),
            if rounds > 0 {
                format!(", moved {rounds} times to hold the surface's minimum")
            } else {
                String::new()
            },
            spec.design_step,
            minima.len()
        ),
    ))
}

/// The quadratic surface's minima over the bootstrap's resamples of the replicas.
struct Resampled {
    /// Each resample's minimum on the parameters' axes, clamped to the design's reach.
    minima: Vec<Vec<f64>>,
    /// Resamples whose surface had no minimum.
    failed: usize,
    /// Resamples whose minimum lay beyond the design (more than two steps from its centre).
    clamped: usize,
}

/// `spec.bootstrap` resamples of the replicas (the fitted model's, and a stochastic
/// reference model's), the same resample at every design point (so the seeds stay common),
/// each rescored and its quadratic surface's minimum found.
fn resample_minima(
    problem: &Problem,
    design: &[(Vec<f64>, Evaluation, Vec<JobOutcome>)],
    points: &[Vec<f64>],
    centre: &[f64],
    h: &[f64],
    replicas: usize,
    clamp: &dyn Fn(Vec<f64>) -> Vec<f64>,
) -> Result<Resampled> {
    let n = centre.len();
    let scenes: Vec<Scene> = design
        .iter()
        .map(|d| problem.scene_at(&d.0, replicas))
        .collect::<Result<_>>()?;
    let mut rng = SimRng::seed_from_u64(problem.seed ^ 0x5bd1_e995);
    let mut minima: Vec<Vec<f64>> = Vec::with_capacity(problem.spec.bootstrap);
    let (mut failed, mut clamped) = (0, 0);
    // A stochastic reference model's replicas are resampled too: its mean is as noisy an
    // estimate as the fitted model's, and the fit follows its noise.
    let reference = problem.reference_outcomes();
    let mut resampled_reference: Vec<JobOutcome> = reference.to_vec();
    for _ in 0..problem.spec.bootstrap {
        let pick: Vec<usize> = (0..replicas)
            .map(|_| rng.random_range(0..replicas))
            .collect();
        if reference.len() > 1 {
            for (r, slot) in resampled_reference.iter_mut().enumerate() {
                *slot = JobOutcome {
                    replica: r,
                    ..reference[rng.random_range(0..reference.len())].clone()
                };
            }
        }
        let f: Vec<f64> = design
            .iter()
            .zip(&scenes)
            .map(|((v, _, jobs), scene)| {
                // Renumbered: the leave-one-out scores tell replicas apart by number.
                let resampled: Vec<JobOutcome> = pick
                    .iter()
                    .enumerate()
                    .map(|(r, &k)| JobOutcome {
                        replica: r,
                        ..jobs[k].clone()
                    })
                    .collect();
                problem
                    .score_against(scene, &resampled, &resampled_reference, "bootstrap", v)
                    .objective
            })
            .collect();
        match optimise::quadratic_minimum(points, &f, centre, h) {
            Some(m) if f.iter().all(|v| v.is_finite()) => {
                if (0..n).any(|i| (m[i] - centre[i]).abs() > 2.0 * h[i]) {
                    clamped += 1;
                }
                minima.push(clamp(m));
            }
            _ => failed += 1,
        }
    }
    Ok(Resampled {
        minima,
        failed,
        clamped,
    })
}

/// A design evaluated about its centre (on the parameters' axes), with its quadratic
/// surface's minimum.
struct Design {
    centre: Vec<f64>,
    points: Vec<Vec<f64>>,
    /// Per point: the values, the evaluation and the fitted model's outcomes.
    runs: Vec<(Vec<f64>, Evaluation, Vec<JobOutcome>)>,
    surface: Option<Vec<f64>>,
    /// How many times the design moved.
    rounds: usize,
}

/// The design about `centre` with steps `h`, moved until it holds its surface's minimum
/// (or `Err` with why it could not be).
fn settle_design(
    problem: &Problem,
    mut centre: Vec<f64>,
    h: &[f64],
    replicas: usize,
) -> Result<std::result::Result<Design, String>> {
    let params = &problem.params;
    let n = params.len();
    let inside = |c: &mut Vec<f64>| {
        // The design stays inside the bounds: its centre moves in by a step where needed.
        for i in 0..n {
            c[i] = c[i].clamp(params[i].axis.0 + h[i], params[i].axis.1 - h[i]);
        }
    };
    inside(&mut centre);
    // The design must hold the surface's minimum: while the minimum lies more than 1.5
    // steps from the centre (the search stopped short), the design moves to it, at most
    // two steps a time and three times.
    let mut rounds = 0;
    loop {
        let points = optimise::design(&centre, h);
        let mut design = Vec::with_capacity(points.len());
        for p in &points {
            let v: Vec<f64> = params
                .iter()
                .zip(p)
                .map(|(q, &a)| q.scale.from_axis(a))
                .collect();
            let (e, jobs) = problem
                .evaluate(&v, "design", replicas, problem.seed, true)?
                .expect("free");
            design.push((v, e, jobs));
        }
        let f: Vec<f64> = design.iter().map(|d| d.1.objective).collect();
        let surface = f
            .iter()
            .all(|v| v.is_finite())
            .then(|| optimise::quadratic_minimum(&points, &f, &centre, h))
            .flatten();
        let far = surface.as_ref().and_then(|m| {
            let moved: Vec<f64> = (0..n)
                .map(|i| m[i].clamp(centre[i] - 2.0 * h[i], centre[i] + 2.0 * h[i]))
                .collect();
            let mut next = moved.clone();
            inside(&mut next);
            let beyond = (0..n).any(|i| (m[i] - centre[i]).abs() > 1.5 * h[i]);
            let moves = (0..n).any(|i| (next[i] - centre[i]).abs() > 1e-12 * h[i]);
            (beyond && moves).then_some(next)
        });
        match far {
            Some(next) if rounds < 3 => {
                rounds += 1;
                centre = next;
            }
            Some(_) => {
                return Ok(Err(format!(
                    "no interval: after {rounds} moves of the {}-point design its quadratic surface's minimum still lies beyond it (the objective is too flat or too rough there); the fitted values are the search's best",
                    points.len()
                )));
            }
            None => {
                return Ok(Ok(Design {
                    centre,
                    points,
                    runs: design,
                    surface,
                    rounds,
                }));
            }
        }
    }
}

/// The correlation matrix of covariance `cov`.
fn correlation(cov: &DMatrix<f64>) -> DMatrix<f64> {
    let n = cov.nrows();
    DMatrix::from_fn(n, n, |i, j| {
        cov[(i, j)] / (cov[(i, i)] * cov[(j, j)]).sqrt().max(1e-300)
    })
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
