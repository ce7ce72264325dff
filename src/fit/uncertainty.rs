//! A fit's parameter uncertainties: for a deterministic optimum, intervals from the curvature
//! (`cov = 2 s^2 H^-1`, the misfit as the noise); for a stochastic one, a design about the
//! search's best (moved until it holds its quadratic surface's minimum), the surface's
//! minimum as the fitted values, and bootstrap resamples of the replicas refitting it for
//! percentile intervals.

use super::optimise;
use super::problem::{Evaluation, Problem};
use crate::compare::jobs::JobOutcome;
use crate::error::Result;
use crate::rng::SimRng;
use crate::scene::Scene;
use nalgebra::DMatrix;
use rand::RngExt;
use rand::SeedableRng;

/// The fitted values, their 95 % intervals, the correlation matrix and how they were made.
pub type Uncertainty = (
    Vec<f64>,
    Option<Vec<(f64, f64)>>,
    Option<DMatrix<f64>>,
    String,
);

/// A deterministic optimum's intervals from the curvature: the Hessian on the parameters'
/// axes by central differences (steps 1e-3 of each range), `cov = 2 s^2 H^-1` with
/// `s^2 = J / (N - n)`.
pub fn curvature(problem: &Problem, best: &Evaluation) -> Result<Uncertainty> {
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
pub fn bootstrap(problem: &Problem, best: &Evaluation, replicas: usize) -> Result<Uncertainty> {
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
