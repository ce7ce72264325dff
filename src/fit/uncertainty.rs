//! A stochastic fit's parameter uncertainties: a design about the search's best (moved until
//! it holds its quadratic surface's minimum, widened until the objective's curvature stands
//! out of its noise), the surface's minimum as the fitted values unless a point already
//! evaluated is better, refits of the design from fresh seeds for the seed-to-seed spread,
//! and bootstrap resamples of a stochastic reference's replicas for its share; intervals
//! clipped to the bounds and flagged there. The deterministic intervals are
//! [`super::sandwich`]'s; the shared pieces ([`Uncertainty`], [`clip`], [`t_975`]) are here.

use super::optimise;
use super::problem::{Evaluation, Param, Problem};
use crate::compare::jobs::JobOutcome;
use crate::error::Result;
use crate::rng::SimRng;
use crate::scene::Scene;
use nalgebra::DMatrix;
use rand::RngExt;
use rand::SeedableRng;
use statrs::distribution::{ContinuousCDF, StudentsT};

/// The fitted values and what is known of their uncertainty.
#[derive(Debug, Clone)]
pub struct Uncertainty {
    /// The fitted values, in the `[fit]` table's order (each parameter's unit).
    pub values: Vec<f64>,
    /// Each parameter's 95 % interval (its unit), clipped to its bounds; `None` where none
    /// could be given (a parameter held at a bound, a degenerate curvature).
    pub intervals: Vec<Option<(f64, f64)>>,
    /// Whether each interval was clipped at a bound.
    pub clipped: Vec<bool>,
    /// The correlation matrix of the parameters (on their axes), when intervals were given.
    pub correlation: Option<DMatrix<f64>>,
    /// How the intervals were made, in words.
    pub how: String,
    /// The fitted values' estimates from fresh seeds (a stochastic fit's refits, the
    /// search's own first; empty for a deterministic fit).
    pub estimates: Vec<Vec<f64>>,
}

impl Uncertainty {
    /// The fitted `values` without intervals, `how` saying why.
    pub fn none(values: Vec<f64>, how: &str) -> Uncertainty {
        let n = values.len();
        Uncertainty {
            values,
            intervals: vec![None; n],
            clipped: vec![false; n],
            correlation: None,
            how: how.into(),
            estimates: Vec::new(),
        }
    }
}

/// The interval `[lo, hi]` on `p`'s axis in `p`'s unit, clipped to its bounds, and whether it
/// was clipped.
pub fn clip(p: &Param, lo: f64, hi: f64) -> ((f64, f64), bool) {
    let clipped = lo < p.axis.0 || hi > p.axis.1;
    let (lo, hi) = (lo.max(p.axis.0), hi.min(p.axis.1));
    (
        (
            p.scale.from_axis(lo).max(p.bounds.0),
            p.scale.from_axis(hi).min(p.bounds.1),
        ),
        clipped,
    )
}

/// Student t's 97.5 % quantile on `dof` degrees of freedom.
pub fn t_975(dof: f64) -> f64 {
    StudentsT::new(0.0, 1.0, dof.max(1.0))
        .map(|t| t.inverse_cdf(0.975))
        .unwrap_or(f64::NAN)
}

/// The widest design step, as a share of each range: wider, a quadratic no longer describes
/// the objective over the design.
const WIDEST_STEP: f64 = 0.25;

/// A stochastic optimum: the design about the search's best (steps `design_step` of each
/// range, doubled up to twice while the objective's curvature does not stand three noise
/// deviations out of its noise), the quadratic surface's minimum as the fitted values (the
/// best point evaluated with the search's seeds if that is lower), `refits` designs about
/// them from fresh seeds, and Student-t intervals from the spread of those minima with a
/// stochastic reference's bootstrap spread added.
pub fn bootstrap(problem: &Problem, best: &Evaluation, replicas: usize) -> Result<Uncertainty> {
    let params = &problem.params;
    let n = params.len();
    let spec = problem.spec;
    let mut centre: Vec<f64> = params
        .iter()
        .zip(&best.values)
        .map(|(p, &v)| p.scale.to_axis(v))
        .collect();
    let range: Vec<f64> = params.iter().map(|p| p.axis.1 - p.axis.0).collect();
    let mut step = spec.design_step;
    let mut widened = 0;
    let design = loop {
        let h: Vec<f64> = range.iter().map(|r| step * r).collect();
        let d = match settle_design(problem, centre.clone(), &h, replicas)? {
            Ok(d) => d,
            Err(why) => return Ok(Uncertainty::none(best.values.clone(), &why)),
        };
        let seen = d.surface.is_some() && curvature_stands_out(problem, &d, replicas)?;
        if seen || widened == 2 || step >= WIDEST_STEP {
            break d;
        }
        widened += 1;
        step = (2.0 * step).min(WIDEST_STEP);
        centre = d.centre;
    };
    let h: Vec<f64> = range.iter().map(|r| step * r).collect();
    let Some(surface) = design.surface.clone() else {
        return Ok(Uncertainty::none(
            best.values.clone(),
            &format!(
                "no interval: the quadratic surface fitted to the {}-point design about the search's best is not convex there, at steps {step} of each range; the fitted values are the search's best",
                design.points.len()
            ),
        ));
    };
    let reach = |m: &[f64], c: &[f64]| -> Vec<f64> {
        // Never beyond the design by more than two steps, nor outside the bounds.
        (0..n)
            .map(|i| {
                m[i].clamp(c[i] - 2.0 * h[i], c[i] + 2.0 * h[i])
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
    let minimum = reach(&surface, &design.centre);
    let (fitted, kept_best) = no_worse_than_evaluated(problem, to_values(&minimum), replicas)?;
    let fitted_axis: Vec<f64> = params
        .iter()
        .zip(&fitted)
        .map(|(p, &v)| p.scale.to_axis(v))
        .collect();
    let mut estimates = vec![minimum];
    let mut failed = 0;
    for k in 1..=spec.refits {
        let seed = problem.seed ^ 0xd1b5_4a32_d192_ed03u64.wrapping_mul(k as u64);
        let points = optimise::design(&fitted_axis, &h);
        let mut f = Vec::with_capacity(points.len());
        for p in &points {
            let (e, _) = problem
                .evaluate(&to_values(p), "refit", replicas, seed, true)?
                .expect("free");
            f.push(e.objective);
        }
        match f
            .iter()
            .all(|v| v.is_finite())
            .then(|| optimise::quadratic_minimum(&points, &f, &fitted_axis, &h))
            .flatten()
        {
            Some(m) => estimates.push(reach(&m, &fitted_axis)),
            None => failed += 1,
        }
    }
    let mut out = Uncertainty::none(fitted.clone(), "");
    out.estimates = estimates.iter().map(|e| to_values(e)).collect();
    if estimates.len() < 3 {
        out.how = format!(
            "no interval: {} of {} refits from fresh seeds had a minimum, and an interval needs two with the search's own (give refits = 2 or more)",
            estimates.len() - 1,
            spec.refits
        );
        return Ok(out);
    }
    let seeds = covariance(&estimates);
    let reference = reference_spread(problem, &design, &h, replicas, &reach)?;
    let cov = match &reference {
        Some(r) => &seeds + &r.0,
        None => seeds.clone(),
    };
    let t = t_975((estimates.len() - 1) as f64);
    for i in 0..n {
        let half = t * cov[(i, i)].max(0.0).sqrt();
        let (interval, clipped) = clip(&params[i], fitted_axis[i] - half, fitted_axis[i] + half);
        out.intervals[i] = Some(interval);
        out.clipped[i] = clipped;
    }
    out.correlation = Some(correlation(&cov));
    out.how = format!(
        "the fitted values are {} of a quadratic surface fitted to a {}-point design about the search's best{}{} (steps {step} of each range on its scale, {replicas} replicas each, the search's seeds); 95 % intervals are Student t on {} degrees of freedom over the spread of that minimum in {} refits of the design from fresh seeds and the search's own ({failed} refits without a minimum left out){}",
        if kept_best {
            "the best point evaluated with the search's seeds, lower than the minimum"
        } else {
            "the minimum"
        },
        design.points.len(),
        if design.rounds > 0 {
            format!(
                ", moved {} times to hold the surface's minimum",
                design.rounds
            )
        } else {
            String::new()
        },
        if widened > 0 {
            format!(", widened {widened} times until its curvature stood out of the noise")
        } else {
            String::new()
        },
        estimates.len() - 1,
        estimates.len() - 1,
        match &reference {
            Some((_, k)) => format!(
                ", with the spread of the minimum over {k} bootstrap resamples of the reference's replicas added"
            ),
            None => String::new(),
        }
    );
    Ok(out)
}

/// The sample covariance of `points` (each on the parameters' axes).
fn covariance(points: &[Vec<f64>]) -> DMatrix<f64> {
    let n = points[0].len();
    let k = points.len() as f64;
    let mean: Vec<f64> = (0..n)
        .map(|i| points.iter().map(|m| m[i]).sum::<f64>() / k)
        .collect();
    DMatrix::from_fn(n, n, |i, j| {
        points
            .iter()
            .map(|m| (m[i] - mean[i]) * (m[j] - mean[j]))
            .sum::<f64>()
            / (k - 1.0)
    })
}

/// `values`, or the best point evaluated with the search's seeds and replicas (the start,
/// the search, the designs) when that is lower than `values` evaluated so: a surface's
/// minimum on a ridge must not be reported over a better point in hand. Returns the values
/// and whether they are that best point.
fn no_worse_than_evaluated(
    problem: &Problem,
    values: Vec<f64>,
    replicas: usize,
) -> Result<(Vec<f64>, bool)> {
    let best = problem
        .log
        .lock()
        .expect("no poisoning")
        .iter()
        .filter(|e| matches!(e.phase, "start" | "search" | "design") && e.objective.is_finite())
        .min_by(|a, b| a.objective.total_cmp(&b.objective))
        .cloned();
    let (at, _) = problem
        .evaluate(&values, "design", replicas, problem.seed, true)?
        .expect("free");
    Ok(match best {
        Some(b) if b.objective < at.objective => (b.values, true),
        _ => (values, false),
    })
}

/// Whether the design's curvature along every axis, `(f(+h) + f(-h)) / 2 - f(0)`, exceeds
/// three times its noise (its standard deviation over 40 resamples of the replicas, the same
/// resample at the three points); with one replica there is no noise to compare with.
fn curvature_stands_out(problem: &Problem, d: &Design, replicas: usize) -> Result<bool> {
    let n = d.centre.len();
    let f: Vec<f64> = d.runs.iter().map(|r| r.1.objective).collect();
    let contrast = |f: &[f64], i: usize| (f[1 + 2 * i] + f[2 + 2 * i]) / 2.0 - f[0];
    if replicas < 2 {
        return Ok((0..n).all(|i| contrast(&f, i) > 0.0));
    }
    let keep = 1 + 2 * n;
    let scenes: Vec<Scene> = d.runs[..keep]
        .iter()
        .map(|r| problem.scene_at(&r.0, replicas))
        .collect::<Result<_>>()?;
    let mut rng = SimRng::seed_from_u64(problem.seed ^ 0x2545_f491_4f6c_dd1d);
    let draws: Vec<Vec<f64>> = (0..40)
        .map(|_| {
            let pick: Vec<usize> = (0..replicas)
                .map(|_| rng.random_range(0..replicas))
                .collect();
            let g = rescore(problem, &d.runs[..keep], &scenes, &pick, None);
            (0..n).map(|i| contrast(&g, i)).collect()
        })
        .collect();
    let spread = covariance(&draws);
    Ok((0..n).all(|i| contrast(&f, i) > 3.0 * spread[(i, i)].max(0.0).sqrt()))
}

/// The objective at each of `runs`' points with the fitted model's replicas `pick`ed (each
/// renumbered: the leave-one-out scores tell replicas apart by number) against `reference`
/// (the cached reference's outcomes when `None`).
fn rescore(
    problem: &Problem,
    runs: &[(Vec<f64>, Evaluation, Vec<JobOutcome>)],
    scenes: &[Scene],
    pick: &[usize],
    reference: Option<&[JobOutcome]>,
) -> Vec<f64> {
    runs.iter()
        .zip(scenes)
        .map(|((v, _, jobs), scene)| {
            let resampled: Vec<JobOutcome> = pick
                .iter()
                .enumerate()
                .map(|(r, &k)| JobOutcome {
                    replica: r,
                    ..jobs[k].clone()
                })
                .collect();
            let reference = reference.unwrap_or(problem.reference_outcomes());
            problem
                .score_against(scene, &resampled, reference, "bootstrap", v)
                .objective
        })
        .collect()
}

/// A point's place within a design's reach: `(minimum, centre)` to the clamped minimum.
type Reach<'a> = dyn Fn(&[f64], &[f64]) -> Vec<f64> + 'a;

/// A stochastic reference model's share of the fitted values' covariance: the spread of the
/// design's surface minimum over `spec.bootstrap` resamples of the reference's replicas (the
/// fitted model's held), and the resamples that had one; `None` for a reference of one
/// replica or data (its noise is not resampled) or no bootstrap.
fn reference_spread(
    problem: &Problem,
    design: &Design,
    h: &[f64],
    replicas: usize,
    reach: &Reach<'_>,
) -> Result<Option<(DMatrix<f64>, usize)>> {
    if problem.reference_outcomes().len() < 2 || problem.spec.bootstrap == 0 {
        return Ok(None);
    }
    let minima = resample_minima(
        problem,
        &design.runs,
        &design.points,
        &design.centre,
        h,
        replicas,
    )?;
    Ok((minima.len() >= 20).then(|| {
        let clamped: Vec<Vec<f64>> = minima.iter().map(|m| reach(m, &design.centre)).collect();
        (covariance(&clamped), clamped.len())
    }))
}

/// The design's quadratic surface minima (unclamped) over `spec.bootstrap` resamples of the
/// stochastic reference's replicas, the fitted model's held as they are (their seed spread
/// is the refits'), the same resample at every design point.
fn resample_minima(
    problem: &Problem,
    design: &[(Vec<f64>, Evaluation, Vec<JobOutcome>)],
    points: &[Vec<f64>],
    centre: &[f64],
    h: &[f64],
    replicas: usize,
) -> Result<Vec<Vec<f64>>> {
    let scenes: Vec<Scene> = design
        .iter()
        .map(|d| problem.scene_at(&d.0, replicas))
        .collect::<Result<_>>()?;
    let mut rng = SimRng::seed_from_u64(problem.seed ^ 0x5bd1_e995);
    let mut minima: Vec<Vec<f64>> = Vec::with_capacity(problem.spec.bootstrap);
    let reference = problem.reference_outcomes();
    let mut resampled: Vec<JobOutcome> = reference.to_vec();
    let all: Vec<usize> = (0..replicas).collect();
    for _ in 0..problem.spec.bootstrap {
        for (r, slot) in resampled.iter_mut().enumerate() {
            *slot = JobOutcome {
                replica: r,
                ..reference[rng.random_range(0..reference.len())].clone()
            };
        }
        let f = rescore(problem, design, &scenes, &all, Some(&resampled));
        if let Some(m) = f
            .iter()
            .all(|v| v.is_finite())
            .then(|| optimise::quadratic_minimum(points, &f, centre, h))
            .flatten()
        {
            minima.push(m);
        }
    }
    Ok(minima)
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
pub fn correlation(cov: &DMatrix<f64>) -> DMatrix<f64> {
    let n = cov.nrows();
    DMatrix::from_fn(n, n, |i, j| {
        cov[(i, j)] / (cov[(i, i)] * cov[(j, j)]).sqrt().max(1e-300)
    })
}
