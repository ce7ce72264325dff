//! A deterministic fit's intervals: the sandwich `A^-1 B A^-1` of the least-squares
//! estimator, `A` half the objective's Hessian at the optimum and `B` the spread of the
//! residuals' scores `r_k grad r_k`, estimated from the misfit itself with the neighbouring
//! bins of a profile allowed to be correlated (Bartlett weights over the lags Andrews' AR(1)
//! rule picks from the residuals' own lag-one correlation). Taking the summed misfit as
//! independent noise (`cov = 2 s^2 H^-1`) held the truth in 86 % of synthetic fits with
//! independent noise and 66 % with neighbour-correlated noise; the sandwich does not assume
//! that the misfit is noise of one size, nor that bins are independent, so a systematic
//! misfit or correlated errors widen the interval as they should.
//!
//! Parameters at (within two steps of) a bound are held there: they get no interval, the
//! others' intervals are given from the rest of the problem, and every interval is clipped
//! to its bounds and flagged where it was.

use super::optimise;
use super::problem::{Evaluation, Problem};
use super::uncertainty::{Uncertainty, clip, correlation, t_975};
use crate::error::Result;
use nalgebra::DMatrix;

/// The sandwich covariance and how its middle was estimated.
#[derive(Debug, Clone)]
pub struct Sandwich {
    /// The parameters' covariance (on their axes).
    pub cov: DMatrix<f64>,
    /// Lags of neighbouring residuals taken as correlated.
    pub lags: usize,
    /// The residuals' pooled lag-one correlation within groups.
    pub rho: f64,
}

/// The sandwich covariance of the minimiser of `sum r_k^2`: `hess` that sum's Hessian (on
/// the parameters' axes), `r` the residuals at the minimum, `grads[k]` residual k's gradient
/// and `groups[k]` its group (neighbours in a group may be correlated); `flux[k] =
/// (sigma_k, e_k)` says how the reference's normalisation by its own flux moves residual k
/// (`r_k = (m_k - d_k) / sigma_k`, `e_k = d_k dx / sigma_k`): a bin's error `eta_j` enters
/// every residual of its profile through the flux, so the score's coefficient on it is
/// `grad r_j - sigma_j sum_k e_k grad r_k`, not `grad r_j`. `None` when the curvature is
/// degenerate. Scaled by `N / (N - n)` for the residuals' fitted share.
pub fn sandwich(
    hess: &DMatrix<f64>,
    r: &[f64],
    grads: &[Vec<f64>],
    groups: &[usize],
    flux: &[(f64, f64)],
) -> Option<Sandwich> {
    let (big_n, n) = (r.len(), hess.nrows());
    if big_n <= n {
        return None;
    }
    let same = |k: usize, j: usize| k + j < big_n && groups[k] == groups[k + j];
    let total: f64 = r.iter().map(|v| v * v).sum();
    let lag_one: f64 = (0..big_n)
        .filter(|&k| same(k, 1))
        .map(|k| r[k] * r[k + 1])
        .sum();
    let rho = if total > 0.0 {
        (lag_one / total).clamp(-0.9, 0.9)
    } else {
        0.0
    };
    // Andrews (1991): the Bartlett bandwidth 1.1447 (alpha N)^(1/3) for AR(1) errors of
    // correlation rho, alpha = 4 rho^2 / ((1 - rho)^2 (1 + rho)^2); at most a quarter of
    // the longest group, where the residuals' sum being zero would pull B to nothing.
    let alpha = 4.0 * rho * rho / ((1.0 - rho).powi(2) * (1.0 + rho).powi(2));
    let longest = (0..big_n)
        .fold((0usize, 0usize), |(best, run), k| {
            let run = if k > 0 && groups[k] == groups[k - 1] {
                run + 1
            } else {
                1
            };
            (best.max(run), run)
        })
        .0;
    let lags = ((1.1447 * (alpha * big_n as f64).cbrt()).floor() as usize).min(longest / 4);
    // Per group, sum_k e_k grad r_k: the score's share of the reference's flux.
    let mut shares: std::collections::HashMap<usize, Vec<f64>> = Default::default();
    for k in 0..big_n {
        let share = shares.entry(groups[k]).or_insert_with(|| vec![0.0; n]);
        for (s, g) in share.iter_mut().zip(&grads[k]) {
            *s += flux[k].1 * g;
        }
    }
    let score = |k: usize| {
        DMatrix::from_fn(n, 1, |i, _| {
            r[k] * (grads[k][i] - flux[k].0 * shares[&groups[k]][i])
        })
    };
    let mut middle = DMatrix::zeros(n, n);
    for k in 0..big_n {
        let gk = score(k);
        middle += &gk * gk.transpose();
        for j in 1..=lags {
            if same(k, j) {
                let w = 1.0 - j as f64 / (lags + 1) as f64;
                let gj = score(k + j);
                middle += (&gk * gj.transpose() + &gj * gk.transpose()) * w;
            }
        }
    }
    // Half the Hessian; Gauss-Newton's J^T J where the differenced Hessian is not positive.
    let half = hess / 2.0;
    let inverse = half.clone().cholesky().map(|c| c.inverse()).or_else(|| {
        let gn = DMatrix::from_fn(n, n, |i, j| grads.iter().map(|g| g[i] * g[j]).sum());
        gn.cholesky().map(|c| c.inverse())
    })?;
    let cov = &inverse * middle * &inverse * (big_n as f64 / (big_n - n) as f64);
    cov.iter()
        .all(|v| v.is_finite())
        .then_some(Sandwich { cov, lags, rho })
}

/// A deterministic optimum's intervals: the design about `best` on the free parameters'
/// axes (steps 1e-3 of each range), its Hessian and the residuals' gradients by central
/// differences, the [`sandwich`] covariance, Student-t intervals on N - n degrees of
/// freedom, clipped to the bounds.
pub fn curvature(problem: &Problem, best: &Evaluation) -> Result<Uncertainty> {
    let values = best.values.clone();
    let params = &problem.params;
    let n = params.len();
    let centre: Vec<f64> = params
        .iter()
        .zip(&values)
        .map(|(p, &v)| p.scale.to_axis(v))
        .collect();
    let step: Vec<f64> = params
        .iter()
        .map(|p| 1e-3 * (p.axis.1 - p.axis.0))
        .collect();
    let free: Vec<usize> = (0..n)
        .filter(|&i| {
            centre[i] - 2.0 * step[i] >= params[i].axis.0
                && centre[i] + 2.0 * step[i] <= params[i].axis.1
        })
        .collect();
    let held: Vec<&str> = (0..n)
        .filter(|i| !free.contains(i))
        .map(|i| params[i].name.as_str())
        .collect();
    if free.is_empty() {
        return Ok(Uncertainty::none(
            values,
            "no interval: every parameter lies at a bound, where the curvature says nothing",
        ));
    }
    let sub: Vec<f64> = free.iter().map(|&i| centre[i]).collect();
    let h: Vec<f64> = free.iter().map(|&i| step[i]).collect();
    let points = optimise::design(&sub, &h);
    let (mut f, mut pieces) = (Vec::with_capacity(points.len()), Vec::new());
    for (k, p) in points.iter().enumerate() {
        if k == 0 {
            f.push(best.objective);
            pieces.push(best.pieces.clone());
            continue;
        }
        let mut axis = centre.clone();
        for (j, &i) in free.iter().enumerate() {
            axis[i] = p[j];
        }
        let v: Vec<f64> = params
            .iter()
            .zip(&axis)
            .map(|(q, &a)| q.scale.from_axis(a))
            .collect();
        let (e, _) = problem
            .evaluate(&v, "curvature", 1, problem.seed, true)?
            .expect("free");
        f.push(e.objective);
        pieces.push(e.pieces);
    }
    let m = free.len();
    let r = &pieces[0];
    if pieces[..1 + 2 * m].iter().any(|p| p.len() != r.len()) {
        return Ok(Uncertainty::none(
            values,
            "no interval: the residuals about the optimum do not line up (bins came and went)",
        ));
    }
    let grads: Vec<Vec<f64>> = (0..r.len())
        .map(|k| {
            (0..m)
                .map(|j| (pieces[1 + 2 * j][k] - pieces[2 + 2 * j][k]) / (2.0 * h[j]))
                .collect()
        })
        .collect();
    let hess = optimise::hessian(&f, &h);
    let Some(s) = sandwich(&hess, r, &grads, &best.groups, &best.flux) else {
        return Ok(Uncertainty::none(
            values,
            "no interval: the curvature at the optimum is degenerate (a flat direction), or fewer residuals than parameters",
        ));
    };
    let dof = r.len() - m;
    let t = t_975(dof as f64);
    let mut out = Uncertainty::none(values.clone(), "");
    for (j, &i) in free.iter().enumerate() {
        let sd = s.cov[(j, j)].max(0.0).sqrt();
        let (interval, clipped) = clip(&params[i], centre[i] - t * sd, centre[i] + t * sd);
        out.intervals[i] = Some((interval.0.min(values[i]), interval.1.max(values[i])));
        out.clipped[i] = clipped;
    }
    let full = DMatrix::from_fn(n, n, |a, b| {
        match (
            free.iter().position(|&i| i == a),
            free.iter().position(|&i| i == b),
        ) {
            (Some(x), Some(y)) => s.cov[(x, y)],
            _ if a == b => 1.0,
            _ => f64::NAN,
        }
    });
    out.correlation = Some(correlation(&full));
    out.how = format!(
        "95 % intervals from the sandwich A^-1 B A^-1 at the optimum (A half the Hessian by central differences, steps 1e-3 of each range on its scale; B the spread of the N = {} residuals' scores r grad r, neighbouring bins of a profile correlated over {} lags with Bartlett weights, their lag-one correlation {:.2}), Student t on {dof} degrees of freedom{}",
        r.len(),
        s.lags,
        s.rho,
        if held.is_empty() {
            String::new()
        } else {
            format!(
                "; {} held at a bound (no interval there, the others' given with it held)",
                held.join(", ")
            )
        }
    );
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn independent_residuals_give_the_least_squares_covariance() {
        // A line through the origin, r_k = y_k - a x_k: A = sum x^2, and with no lag-one
        // correlation the middle is sum r^2 x^2 (White's): for |r| equal everywhere that is
        // r^2 sum x^2, so cov = r^2 / sum x^2 scaled by N / (N - 1).
        let x: Vec<f64> = (1..=8).map(f64::from).collect();
        let r: Vec<f64> = (0..8)
            .map(|k| if k % 2 == 0 { 0.5 } else { -0.5 })
            .collect();
        let grads: Vec<Vec<f64>> = x.iter().map(|&x| vec![-x]).collect();
        let sxx: f64 = x.iter().map(|x| x * x).sum();
        let hess = DMatrix::from_element(1, 1, 2.0 * sxx);
        // Groups of one residual each: no neighbours, so no lags.
        let groups: Vec<usize> = (0..8).collect();
        let s = sandwich(&hess, &r, &grads, &groups, &[(0.0, 0.0); 8]).unwrap();
        assert_eq!(s.lags, 0);
        let expected = 0.25 / sxx * 8.0 / 7.0;
        assert!(
            (s.cov[(0, 0)] - expected).abs() < 1e-12 * expected,
            "{}",
            s.cov
        );
    }

    #[test]
    fn correlated_neighbours_widen_the_interval() {
        // Residuals r_k = (z_k + z_{k+1}) / sqrt 2 of 400 fixed standard normal draws: lag-one
        // correlation 0.5, so the score's variance with a constant gradient is twice the
        // independent one's; Bartlett weights over the chosen lags recover most of that
        // (their lag-one weight is 1 - 1 / (lags + 1)); the estimate's own relative standard
        // deviation over 10 lags of 400 points is about 0.2 (2 x 10 x 2/3 / 400, square-rooted,
        // times the ratio), so the ratio is checked in [1.4, 3.0], 3 deviations about 2 and
        // still apart from 1. In groups of one the lags vanish.
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = crate::rng::SimRng::seed_from_u64(3);
        let z: Vec<f64> = (0..401).map(|_| StandardNormal.sample(&mut rng)).collect();
        let r: Vec<f64> = (0..400).map(|k| (z[k] + z[k + 1]) / 2f64.sqrt()).collect();
        let grads = vec![vec![1.0]; 400];
        let hess = DMatrix::from_element(1, 1, 800.0);
        let none = [(0.0, 0.0); 400];
        let one = sandwich(&hess, &r, &grads, &[0; 400], &none).unwrap();
        let apart = sandwich(&hess, &r, &grads, &(0..400).collect::<Vec<_>>(), &none).unwrap();
        assert!(one.lags >= 2 && (one.rho - 0.5).abs() < 0.15, "{one:?}");
        assert_eq!(apart.lags, 0);
        let ratio = one.cov[(0, 0)] / apart.cov[(0, 0)];
        assert!(ratio > 1.4 && ratio < 3.0, "{ratio} {one:?} {apart:?}");
    }
}
