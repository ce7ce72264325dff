//! The searches and the uncertainty: argmin's BFGS (central-difference gradients) for a
//! deterministic objective and its Nelder-Mead simplex for a noisy one, both on unbounded
//! coordinates mapped into the bounds by `x = (1 + sin u) / 2` (MINUIT's transform: smooth,
//! so BFGS still works, and no proposal can leave the box); the curvature at a deterministic
//! optimum by central second differences; and the quadratic surface a stochastic optimum's
//! design is fitted with, whose minimum the bootstrap refits.

use argmin::core::{CostFunction, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::neldermead::NelderMead;
use argmin::solver::quasinewton::BFGS;
use nalgebra::{DMatrix, DVector};

/// The objective on the unit box `[0, 1]^n` (each parameter's range on its scale), as the
/// search sees it: `None` when the evaluation budget is spent.
pub trait Objective {
    /// The objective at `x` in the unit box; `f64::INFINITY` where the model cannot run or a
    /// score is missing.
    fn at(&self, x: &[f64]) -> Option<f64>;
}

/// Why a search ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ending {
    /// The optimiser's own criterion was met.
    Converged(String),
    /// The evaluation budget was spent first.
    Budget,
}

/// Unit-box coordinate of internal coordinate `u`.
pub fn to_box(u: f64) -> f64 {
    (1.0 + u.sin()) / 2.0
}

/// Internal coordinate of unit-box coordinate `x`, kept off the edges: at an edge the
/// transform's slope is zero and a gradient search would never move.
pub fn from_box(x: f64) -> f64 {
    (2.0 * x.clamp(1e-3, 1.0 - 1e-3) - 1.0).asin()
}

/// The search problem for argmin, in internal coordinates.
struct Internal<'a, O: Objective> {
    objective: &'a O,
    /// Central-difference step of the gradient in internal coordinates.
    step: f64,
}

/// Marker error: the budget is spent.
#[derive(Debug, thiserror::Error)]
#[error("evaluation budget spent")]
struct Spent;

impl<O: Objective> Internal<'_, O> {
    fn value(&self, u: &[f64]) -> Result<f64, argmin::core::Error> {
        let x: Vec<f64> = u.iter().map(|&u| to_box(u)).collect();
        self.objective.at(&x).ok_or_else(|| Spent.into())
    }
}

impl<O: Objective> CostFunction for Internal<'_, O> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, u: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        self.value(u)
    }
}

impl<O: Objective> Gradient for Internal<'_, O> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, u: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        (0..u.len())
            .map(|i| {
                let (mut up, mut down) = (u.clone(), u.clone());
                up[i] += self.step;
                down[i] -= self.step;
                Ok((self.value(&up)? - self.value(&down)?) / (2.0 * self.step))
            })
            .collect()
    }
}

/// The end of a search: the budget is caught (the caller's log holds the best point).
fn ending<T>(result: Result<T, argmin::core::Error>, reason: impl Fn(&T) -> String) -> Ending {
    match result {
        Ok(r) => Ending::Converged(reason(&r)),
        Err(e) if e.downcast_ref::<Spent>().is_some() => Ending::Budget,
        Err(e) => Ending::Converged(format!("stopped: {e}")),
    }
}

/// BFGS from `start` (unit box) with a More-Thuente line search, central-difference
/// gradients (step 1e-6 in internal coordinates) and at most `iterations` iterations. Its
/// first inverse Hessian is the inverse of the Hessian at the start by central differences
/// (the diagonal's where that is not positive definite), so the first step is already
/// Newton's: fitted parameters are often strongly correlated (b and the source's depth), and
/// from the identity BFGS would spend most of a budget learning that.
pub fn bfgs<O: Objective>(objective: &O, start: &[f64], iterations: u64) -> Ending {
    let n = start.len();
    let problem = Internal {
        objective,
        step: 1e-6,
    };
    let u0: Vec<f64> = start.iter().map(|&x| from_box(x)).collect();
    let h = vec![1e-3; n];
    let mut f = Vec::new();
    for p in design(&u0, &h) {
        match problem.value(&p) {
            Ok(v) => f.push(v),
            Err(e) => return ending::<()>(Err(e), |_| String::new()),
        }
    }
    let mut hess = hessian(&f, &h);
    // A wall beside the start gives huge or non-finite second differences: the identity's
    // scale then, so the first step is a cautious one, never a NaN.
    if hess.iter().any(|v| !v.is_finite()) {
        hess = DMatrix::identity(n, n);
    }
    let inverse = hess.clone().cholesky().map_or_else(
        || {
            DMatrix::from_fn(n, n, |i, j| {
                if i == j {
                    1.0 / hess[(i, i)].abs().max(1e-12)
                } else {
                    0.0
                }
            })
        },
        |c| c.inverse(),
    );
    let inverse = if inverse.iter().all(|v| v.is_finite()) {
        inverse
    } else {
        DMatrix::identity(n, n)
    };
    let inverse: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| inverse[(i, j)]).collect())
        .collect();
    let solver: BFGS<_, f64> = match BFGS::new(MoreThuenteLineSearch::new())
        .with_tolerance_grad(1e-11)
        .and_then(|s| s.with_tolerance_cost(1e-15))
    {
        Ok(s) => s,
        Err(e) => return Ending::Converged(format!("BFGS could not start: {e}")),
    };
    let result = Executor::new(problem, solver)
        .configure(|s| s.param(u0).inv_hessian(inverse).max_iters(iterations))
        .run();
    ending(result, |r| {
        format!(
            "BFGS: {:?} after {} iterations",
            r.state().get_termination_reason(),
            r.state().get_iter()
        )
    })
}

/// Nelder-Mead from `start` (unit box): the first simplex steps about 15 % of each range,
/// stopping when the simplex's values spread less than `tolerance` or after `iterations`.
pub fn nelder_mead<O: Objective>(
    objective: &O,
    start: &[f64],
    tolerance: f64,
    iterations: u64,
) -> Ending {
    let u0: Vec<f64> = start.iter().map(|&x| from_box(x)).collect();
    let mut simplex = vec![u0.clone()];
    for i in 0..u0.len() {
        let mut v = u0.clone();
        // Towards the middle of the range, where the transform is steepest.
        v[i] += if u0[i] > 0.0 { -0.3 } else { 0.3 };
        simplex.push(v);
    }
    let solver = match NelderMead::new(simplex).with_sd_tolerance(tolerance) {
        Ok(s) => s,
        Err(e) => return Ending::Converged(format!("Nelder-Mead could not start: {e}")),
    };
    let problem = Internal {
        objective,
        step: 0.0,
    };
    let result = Executor::new(problem, solver)
        .configure(|s| s.max_iters(iterations))
        .run();
    ending(result, |r| {
        format!(
            "Nelder-Mead: {:?} after {} iterations",
            r.state().get_termination_reason(),
            r.state().get_iter()
        )
    })
}

/// The points of a central design about `centre` with steps `h` (both on the parameters'
/// axes): the centre, +-h_i on each axis, and (+-h_i, +-h_j) for each pair. Enough for a
/// full quadratic (and for the curvature by central differences).
pub fn design(centre: &[f64], h: &[f64]) -> Vec<Vec<f64>> {
    let n = centre.len();
    let mut points = vec![centre.to_vec()];
    for i in 0..n {
        for s in [1.0, -1.0] {
            let mut p = centre.to_vec();
            p[i] += s * h[i];
            points.push(p);
        }
    }
    for i in 0..n {
        for j in i + 1..n {
            for (si, sj) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                let mut p = centre.to_vec();
                p[i] += si * h[i];
                p[j] += sj * h[j];
                points.push(p);
            }
        }
    }
    points
}

/// The Hessian by central differences from the values `f` at [`design`]`(centre, h)`.
pub fn hessian(f: &[f64], h: &[f64]) -> DMatrix<f64> {
    let n = h.len();
    let mut hess = DMatrix::zeros(n, n);
    let f0 = f[0];
    for i in 0..n {
        let (plus, minus) = (f[1 + 2 * i], f[2 + 2 * i]);
        hess[(i, i)] = (plus - 2.0 * f0 + minus) / (h[i] * h[i]);
    }
    let mut k = 1 + 2 * n;
    for i in 0..n {
        for j in i + 1..n {
            let (pp, pm, mp, mm) = (f[k], f[k + 1], f[k + 2], f[k + 3]);
            let value = (pp - pm - mp + mm) / (4.0 * h[i] * h[j]);
            hess[(i, j)] = value;
            hess[(j, i)] = value;
            k += 4;
        }
    }
    hess
}

/// The minimum of the quadratic surface least-squares fitted to values `f` at `points` (both
/// as [`design`] gives them about `centre` with steps `h`): `None` unless the surface's
/// curvature is positive definite. Coordinates are scaled by the steps, so the fit is well
/// conditioned whatever the parameters' units.
pub fn quadratic_minimum(
    points: &[Vec<f64>],
    f: &[f64],
    centre: &[f64],
    h: &[f64],
) -> Option<Vec<f64>> {
    let n = centre.len();
    let columns = 1 + n + n * (n + 1) / 2;
    let mut a = DMatrix::zeros(points.len(), columns);
    for (r, p) in points.iter().enumerate() {
        let z: Vec<f64> = (0..n).map(|i| (p[i] - centre[i]) / h[i]).collect();
        a[(r, 0)] = 1.0;
        for i in 0..n {
            a[(r, 1 + i)] = z[i];
        }
        let mut c = 1 + n;
        for i in 0..n {
            for j in i..n {
                a[(r, c)] = if i == j {
                    z[i] * z[i] / 2.0
                } else {
                    z[i] * z[j]
                };
                c += 1;
            }
        }
    }
    let coefficients = a
        .svd(true, true)
        .solve(&DVector::from_column_slice(f), 1e-12)
        .ok()?;
    let g = DVector::from_fn(n, |i, _| coefficients[1 + i]);
    let mut curvature = DMatrix::zeros(n, n);
    let mut c = 1 + n;
    for i in 0..n {
        for j in i..n {
            curvature[(i, j)] = coefficients[c];
            curvature[(j, i)] = coefficients[c];
            c += 1;
        }
    }
    let cholesky = curvature.cholesky()?;
    let z = -cholesky.solve(&g);
    Some((0..n).map(|i| centre[i] + z[i] * h[i]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    /// A shifted, correlated quadratic on the unit box, counting its evaluations.
    struct Bowl {
        calls: Cell<usize>,
        budget: usize,
    }

    impl Objective for Bowl {
        fn at(&self, x: &[f64]) -> Option<f64> {
            self.calls.set(self.calls.get() + 1);
            if self.calls.get() > self.budget {
                return None;
            }
            let (a, b) = (x[0] - 0.3, x[1] - 0.7);
            Some(a * a + b * b + a * b)
        }
    }

    #[test]
    fn both_searches_find_a_bowls_minimum_and_stop_at_the_budget() {
        let bowl = Bowl {
            calls: Cell::new(0),
            budget: 10_000,
        };
        assert!(matches!(
            bfgs(&bowl, &[0.5, 0.5], 200),
            Ending::Converged(_)
        ));
        let small = Bowl {
            calls: Cell::new(0),
            budget: 5,
        };
        assert_eq!(
            nelder_mead(&small, &[0.5, 0.5], 1e-12, 1000),
            Ending::Budget
        );
    }

    #[test]
    fn the_design_gives_a_quadratics_hessian_and_minimum_exactly() {
        let f = |p: &[f64]| {
            3.0 * (p[0] - 1.0).powi(2) + (p[1] + 2.0).powi(2) + (p[0] - 1.0) * (p[1] + 2.0)
        };
        let (centre, h) = ([0.5, -1.0], [0.1, 0.3]);
        let points = design(&centre, &h);
        let values: Vec<f64> = points.iter().map(|p| f(p)).collect();
        let hess = hessian(&values, &h);
        assert!((hess[(0, 0)] - 6.0).abs() < 1e-9 && (hess[(1, 1)] - 2.0).abs() < 1e-9);
        assert!((hess[(0, 1)] - 1.0).abs() < 1e-9);
        let min = quadratic_minimum(&points, &values, &centre, &h).unwrap();
        assert!(
            (min[0] - 1.0).abs() < 1e-9 && (min[1] + 2.0).abs() < 1e-9,
            "{min:?}"
        );
        // A saddle has no minimum.
        let saddle: Vec<f64> = points.iter().map(|p| p[0] * p[0] - p[1] * p[1]).collect();
        assert!(quadratic_minimum(&points, &saddle, &centre, &h).is_none());
    }
}
