//! Finite-difference marching of `dv/dz = b(z) lap_h v` on a cell-centred grid.
//!
//! The discretisation is conservative: the discrete Laplacian with mirrored ghost cells
//! (no-flux walls) has zero column sums, so `sum v dA` is kept to round-off by every method.
//! Each step marches in `tau = int b dz` (exactly, through [`BLaw::tau`]), so a height-varying
//! `b` adds no error of its own. Implicit solves are Thomas sweeps with the factorisation
//! computed once per coefficient and reused while it does not change.
//!
//! A silo periodic through its thickness makes the y-direction a ring: the ghost rows are the
//! opposite rows instead of mirrors, `L_y` is the circulant Laplacian (still zero column
//! sums, so still conservative), and its implicit solves are cyclic tridiagonal, done by
//! Sherman-Morrison on a Thomas factorisation ([`CyclicImplicit1d`]). Across the width the
//! walls stay.

use super::blaw::BLaw;
pub use super::tridiagonal::{CyclicImplicit1d, Implicit1d};
use crate::error::InvalidField;
use std::f64::consts::PI;

/// Finite-difference methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FdMethod {
    /// Forward Euler (FTCS): stable only for `b dz / dx^2 <= 1 / (2 d_h)`.
    Explicit,
    /// Backward Euler (in 3D split by direction): first order in z, unconditionally stable,
    /// never negative.
    BackwardEuler,
    /// Crank-Nicolson (2D only) with a Rannacher start-up: second order.
    CrankNicolson,
    /// Peaceman-Rachford ADI (3D only) with a Rannacher start-up: second order.
    Adi,
}

impl FdMethod {
    /// The name used in scenes and tables.
    pub fn name(self) -> &'static str {
        match self {
            FdMethod::Explicit => "explicit",
            FdMethod::BackwardEuler => "backward-euler",
            FdMethod::CrankNicolson => "crank-nicolson",
            FdMethod::Adi => "adi",
        }
    }
}

/// A cell-centred grid over the silo's floor: `nx` cells across the width, `ny` through the
/// thickness (`ny = 1` in 2D). Values are stored row by row, `v[j * nx + i]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Cells across the width.
    pub nx: usize,
    /// Cells through the thickness (1 in 2D).
    pub ny: usize,
    /// Cell width (d).
    pub dx: f64,
    /// Cell depth (d); the thickness in 2D.
    pub dy: f64,
}

impl Grid {
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.nx * self.ny
    }
    /// Whether the grid has no cells (never, for a validated grid).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Whether the grid is two-dimensional (a 3D silo).
    pub fn is_3d(&self) -> bool {
        self.ny > 1
    }
    /// Centre of cell `i` across the width (d).
    pub fn x(&self, i: usize) -> f64 {
        (i as f64 + 0.5) * self.dx
    }
    /// Centre of cell `j` through the thickness (d).
    pub fn y(&self, j: usize) -> f64 {
        (j as f64 + 0.5) * self.dy
    }
    /// `sum v dA`: the flux through a horizontal section (d^2/step in 2D per unit thickness).
    pub fn flux(&self, v: &[f64]) -> f64 {
        v.iter().sum::<f64>() * self.dx * if self.is_3d() { self.dy } else { 1.0 }
    }
}

/// `v <- v + e L v` along one row (Neumann ghosts), in place.
fn explicit_row(v: &mut [f64], e: f64) {
    let n = v.len();
    let mut left_old = v[0];
    for i in 0..n {
        let cur = v[i];
        let right = if i + 1 < n { v[i + 1] } else { cur };
        v[i] = cur + e * (left_old - 2.0 * cur + right);
        left_old = cur;
    }
}

/// `out <- v + e L_y v` across rows of a row-major `nx`-wide array.
fn explicit_columns(v: &[f64], out: &mut [f64], nx: usize, e: f64) {
    let ny = v.len() / nx;
    for j in 0..ny {
        let below = &v[j.saturating_sub(1) * nx..][..nx];
        let here = &v[j * nx..][..nx];
        let above = &v[(j + 1).min(ny - 1) * nx..][..nx];
        for (((o, b), h), a) in out[j * nx..][..nx]
            .iter_mut()
            .zip(below)
            .zip(here)
            .zip(above)
        {
            *o = h + e * (b - 2.0 * h + a);
        }
    }
}

/// `out <- v + e L_y v` across rows of a row-major `nx`-wide array, `y` periodic: the row
/// below the first is the last and the row above the last the first.
fn explicit_columns_periodic(v: &[f64], out: &mut [f64], nx: usize, e: f64) {
    let ny = v.len() / nx;
    for j in 0..ny {
        let below = &v[((j + ny - 1) % ny) * nx..][..nx];
        let here = &v[j * nx..][..nx];
        let above = &v[((j + 1) % ny) * nx..][..nx];
        for (((o, b), h), a) in out[j * nx..][..nx]
            .iter_mut()
            .zip(below)
            .zip(here)
            .zip(above)
        {
            *o = h + e * (b - 2.0 * h + a);
        }
    }
}

/// Work done by a march.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MarchWork {
    /// z-steps taken (a Rannacher pair of half-steps counts as one).
    pub steps: u64,
    /// Grid-point updates (cells times sweeps).
    pub point_updates: u64,
}

/// Marches grid data upward with one method, keeping its factorisations and scratch space.
#[derive(Debug, Clone)]
pub struct Marcher {
    grid: Grid,
    method: FdMethod,
    rannacher_steps: usize,
    solver_x: Option<Implicit1d>,
    solver_y: Option<Implicit1d>,
    /// The cyclic solver of a periodic y-direction (used instead of `solver_y`).
    cyclic_y: Option<CyclicImplicit1d>,
    /// Whether the y-direction is periodic.
    periodic_y: bool,
    scratch: Vec<f64>,
}

impl Marcher {
    /// A marcher for `method` on `grid`. `rannacher_steps` (CN and ADI only) is the number of
    /// initial steps each replaced by two backward-Euler half-steps, which damps the ringing
    /// of discontinuous orifice data.
    pub fn new(grid: Grid, method: FdMethod, rannacher_steps: usize) -> Result<Self, InvalidField> {
        match (method, grid.is_3d()) {
            (FdMethod::CrankNicolson, true) => {
                return Err(InvalidField::new(
                    "method",
                    "crank-nicolson is the 2D method; use adi (its 3D form) in a 3D silo",
                ));
            }
            (FdMethod::Adi, false) => {
                return Err(InvalidField::new(
                    "method",
                    "adi is the 3D method; use crank-nicolson in a 2D silo",
                ));
            }
            _ => {}
        }
        Ok(Self {
            grid,
            method,
            rannacher_steps,
            solver_x: None,
            solver_y: None,
            cyclic_y: None,
            periodic_y: false,
            scratch: vec![0.0; grid.len()],
        })
    }

    /// The same marcher with the y-direction periodic (period: the grid's thickness) when
    /// `periodic`: circulant `L_y`, cyclic implicit solves.
    pub fn with_periodic_y(mut self, periodic: bool) -> Self {
        self.periodic_y = periodic;
        self
    }

    /// `out <- v + e L_y v` with the marcher's y boundary (mirrored or periodic).
    fn explicit_y(&self, v: &[f64], out: &mut [f64], e: f64) {
        if self.periodic_y {
            explicit_columns_periodic(v, out, self.grid.nx, e);
        } else {
            explicit_columns(v, out, self.grid.nx, e);
        }
    }

    /// `v <- v + (I - coef L_y)^-1 explicit L_y v` with the marcher's y boundary; keeps the
    /// factorisation for the next step with the same `coef`.
    fn implicit_y(&mut self, v: &mut [f64], coef: f64, explicit: f64) {
        let g = self.grid;
        if self.periodic_y {
            if self.cyclic_y.as_ref().is_none_or(|s| s.coef != coef) {
                self.cyclic_y = Some(CyclicImplicit1d::new(g.ny, coef));
            }
            let solver = self.cyclic_y.as_ref().expect("set just above");
            solver.apply_columns(v, g.nx, explicit, &mut self.scratch);
        } else {
            Self::solver(&mut self.solver_y, g.ny, coef).apply_columns(
                v,
                g.nx,
                explicit,
                &mut self.scratch,
            );
        }
    }

    /// The grid.
    pub fn grid(&self) -> Grid {
        self.grid
    }

    /// The largest stable explicit step `dz` (d) for `b_max` (d): `b dz (1/dx^2 + 1/dy^2) <= 1/2`.
    pub fn explicit_limit(grid: Grid, b_max: f64) -> f64 {
        let inv = 1.0 / (grid.dx * grid.dx)
            + if grid.is_3d() {
                1.0 / (grid.dy * grid.dy)
            } else {
                0.0
            };
        0.5 / (b_max * inv)
    }

    fn solver(slot: &mut Option<Implicit1d>, n: usize, coef: f64) -> &Implicit1d {
        if slot.as_ref().is_none_or(|s| s.coef != coef) {
            *slot = Some(Implicit1d::new(n, coef));
        }
        slot.as_ref().expect("set just above")
    }

    /// Marches `v` from `z0` to `z1` (d) in equal steps no longer than `dz_max` (d), calling
    /// `on_step(z, v)` after every step. `from_discontinuous` turns on the Rannacher start-up.
    /// The explicit method refuses a `dz_max` above its stability limit.
    // The arguments are the march's natural vocabulary (data, law, span, step, start, callback);
    // bundling them would only move the list into a struct literal at every call.
    #[allow(clippy::too_many_arguments)]
    pub fn march(
        &mut self,
        v: &mut [f64],
        b: &BLaw,
        z0: f64,
        z1: f64,
        dz_max: f64,
        from_discontinuous: bool,
        mut on_step: impl FnMut(f64, &[f64]),
    ) -> Result<MarchWork, InvalidField> {
        let mut work = MarchWork::default();
        if z1 <= z0 {
            return Ok(work);
        }
        if self.method == FdMethod::Explicit {
            let limit = Self::explicit_limit(self.grid, b.max_on(z0, z1));
            if dz_max > limit {
                return Err(InvalidField::new(
                    "dz",
                    format!(
                        "{dz_max} d exceeds the explicit stability limit; the largest stable step is {limit:.6e} d (b dz sum(1/dx^2) <= 1/2), or use an implicit method"
                    ),
                ));
            }
        }
        let steps = ((z1 - z0) / dz_max).ceil().max(1.0) as usize;
        let dz = (z1 - z0) / steps as f64;
        // With a constant b every step has the same dtau to the last bit, so the factorisations
        // are reused; differences of tau(z) would wobble in the last digit and force refactoring.
        let constant_b = b.is_constant().then(|| b.at(z0));
        let dtau = |za: f64, zb: f64, share: f64| {
            constant_b.map_or_else(|| b.tau(zb) - b.tau(za), |b| b * dz * share)
        };
        for s in 0..steps {
            let za = z0 + s as f64 * dz;
            let zb = if s + 1 == steps { z1 } else { za + dz };
            let startup = from_discontinuous
                && s < self.rannacher_steps
                && matches!(self.method, FdMethod::CrankNicolson | FdMethod::Adi);
            if startup {
                let zm = 0.5 * (za + zb);
                self.backward_euler(v, dtau(za, zm, 0.5));
                self.backward_euler(v, dtau(zm, zb, 0.5));
                work.point_updates += 2 * self.grid.len() as u64;
            } else {
                self.step(v, dtau(za, zb, 1.0));
                work.point_updates += self.grid.len() as u64;
            }
            work.steps += 1;
            on_step(zb, v);
        }
        Ok(work)
    }

    /// One step of diffusion time `dtau = int b dz` (d^2) with the marcher's method.
    pub fn step(&mut self, v: &mut [f64], dtau: f64) {
        let g = self.grid;
        let rx = dtau / (g.dx * g.dx);
        let ry = dtau / (g.dy * g.dy);
        match self.method {
            FdMethod::BackwardEuler => self.backward_euler(v, dtau),
            FdMethod::Explicit if !g.is_3d() => explicit_row(v, rx),
            FdMethod::Explicit => {
                let mut scratch = std::mem::take(&mut self.scratch);
                self.explicit_y(v, &mut scratch, ry);
                self.scratch = scratch;
                for (row, tmp) in v
                    .chunks_exact_mut(g.nx)
                    .zip(self.scratch.chunks_exact(g.nx))
                {
                    // v + rx Lx v + ry Ly v = (v + ry Ly v) + rx Lx v; add the x part from v.
                    let n = row.len();
                    let mut left_old = row[0];
                    for i in 0..n {
                        let cur = row[i];
                        let right = if i + 1 < n { row[i + 1] } else { cur };
                        row[i] = tmp[i] + rx * (left_old - 2.0 * cur + right);
                        left_old = cur;
                    }
                }
            }
            FdMethod::CrankNicolson => {
                Self::solver(&mut self.solver_x, g.nx, 0.5 * rx).apply(v, rx, &mut self.scratch)
            }
            FdMethod::Adi => {
                // Peaceman-Rachford: implicit in x, explicit in y; then the other way round.
                // Each half-step is (I - a L_x)^-1 (I + a' L_y) in increment form.
                Self::solver(&mut self.solver_x, g.nx, 0.5 * rx);
                if self.periodic_y {
                    // The same two half-steps, with the y-direction's explicit and implicit
                    // parts on the ring.
                    let sx = self.solver_x.take().expect("set above");
                    let mut scratch = std::mem::take(&mut self.scratch);
                    self.explicit_y(v, &mut scratch, 0.5 * ry);
                    v.copy_from_slice(&scratch);
                    for row in v.chunks_exact_mut(g.nx) {
                        sx.apply(row, sx.coef, &mut scratch);
                    }
                    for row in v.chunks_exact_mut(g.nx) {
                        explicit_row(row, sx.coef);
                    }
                    self.scratch = scratch;
                    self.implicit_y(v, 0.5 * ry, 0.5 * ry);
                    self.solver_x = Some(sx);
                    return;
                }
                Self::solver(&mut self.solver_y, g.ny, 0.5 * ry);
                let (sx, sy) = (self.solver_x.take(), self.solver_y.take());
                let (sx, sy) = (sx.expect("set above"), sy.expect("set above"));
                self.half_step(v, &sx, &sy);
                self.half_step_columns_first(v, &sx, &sy);
                (self.solver_x, self.solver_y) = (Some(sx), Some(sy));
            }
        }
    }

    /// `v <- (I - a L_x)^-1 (I + a' L_y) v` for the first ADI half-step.
    fn half_step(&mut self, v: &mut [f64], sx: &Implicit1d, sy: &Implicit1d) {
        let g = self.grid;
        explicit_columns(v, &mut self.scratch, g.nx, sy.coef);
        v.copy_from_slice(&self.scratch);
        for row in v.chunks_exact_mut(g.nx) {
            sx.apply(row, sx.coef, &mut self.scratch);
        }
    }

    /// `v <- (I - a' L_y)^-1 (I + a L_x) v` for the second ADI half-step.
    fn half_step_columns_first(&mut self, v: &mut [f64], sx: &Implicit1d, sy: &Implicit1d) {
        let g = self.grid;
        for row in v.chunks_exact_mut(g.nx) {
            explicit_row(row, sx.coef);
        }
        sy.apply_columns(v, g.nx, sy.coef, &mut self.scratch);
    }

    fn backward_euler(&mut self, v: &mut [f64], dtau: f64) {
        let g = self.grid;
        let cx = dtau / (g.dx * g.dx);
        let sx = Self::solver(&mut self.solver_x, g.nx, cx);
        for row in v.chunks_exact_mut(g.nx) {
            sx.apply(row, cx, &mut self.scratch);
        }
        if g.is_3d() {
            let cy = dtau / (g.dy * g.dy);
            self.implicit_y(v, cy, cy);
        }
    }
}

/// The semi-discrete solution (exact in z, the grid's error only): evolves `v` by diffusion
/// time `dtau` (d^2) through the eigenvectors of the Neumann Laplacian, a cosine transform
/// in each direction. O(n^2) per axis: for checks, not for production.
pub fn evolve_semidiscrete(v: &mut [f64], grid: Grid, dtau: f64) {
    let transform = |data: &mut Vec<f64>, n: usize, h: f64| {
        let mut out = vec![0.0; n];
        for (k, slot) in out.iter_mut().enumerate() {
            let basis = |i: usize| (PI * k as f64 * (i as f64 + 0.5) / n as f64).cos();
            let norm = if k == 0 { 1.0 } else { 2.0 } / n as f64;
            let coefficient: f64 = (0..n).map(|i| data[i] * basis(i)).sum::<f64>() * norm;
            let lambda = 4.0 / (h * h) * (PI * k as f64 / (2.0 * n as f64)).sin().powi(2);
            *slot = coefficient * (-lambda * dtau).exp();
        }
        for (i, d) in data.iter_mut().enumerate() {
            *d = (0..n)
                .map(|k| out[k] * (PI * k as f64 * (i as f64 + 0.5) / n as f64).cos())
                .sum();
        }
    };
    for row in v.chunks_exact_mut(grid.nx) {
        let mut data = row.to_vec();
        transform(&mut data, grid.nx, grid.dx);
        row.copy_from_slice(&data);
    }
    if grid.is_3d() {
        for i in 0..grid.nx {
            let mut data: Vec<f64> = (0..grid.ny).map(|j| v[j * grid.nx + i]).collect();
            transform(&mut data, grid.ny, grid.dy);
            for (j, d) in data.into_iter().enumerate() {
                v[j * grid.nx + i] = d;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn dense_solve(n: usize, coef: f64, d: &[f64]) -> Vec<f64> {
        // Gaussian elimination on the dense matrix, as an independent reference.
        let mut a = vec![vec![0.0; n + 1]; n];
        for i in 0..n {
            if i > 0 {
                a[i][i - 1] = -coef;
                a[i][i] += coef;
            }
            if i + 1 < n {
                a[i][i + 1] = -coef;
                a[i][i] += coef;
            }
            a[i][i] += 1.0;
            a[i][n] = d[i];
        }
        for c in 0..n {
            for r in c + 1..n {
                let f = a[r][c] / a[c][c];
                let pivot_row = a[c].clone();
                for (x, p) in a[r][c..].iter_mut().zip(&pivot_row[c..]) {
                    *x -= f * p;
                }
            }
        }
        let mut x = vec![0.0; n];
        for r in (0..n).rev() {
            let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
            x[r] = (a[r][n] - s) / a[r][r];
        }
        x
    }

    /// `(I - coef L_periodic) x` on `n` cells, directly.
    fn periodic_matvec(coef: f64, x: &[f64]) -> Vec<f64> {
        let n = x.len();
        (0..n)
            .map(|i| {
                let (l, r) = (x[(i + n - 1) % n], x[(i + 1) % n]);
                x[i] - coef * (l - 2.0 * x[i] + r)
            })
            .collect()
    }

    #[test]
    fn cyclic_solve_inverts_the_periodic_matrix() {
        // n = 2 (both neighbours the same cell) and n = 3 (corners next to the diagonal) are
        // the edge cases of Sherman-Morrison's split; 16 the ordinary one.
        for n in [2usize, 3, 4, 16] {
            for coef in [0.05, 1.0, 37.0] {
                let d: Vec<f64> = (0..n).map(|i| ((i * 7) % 5) as f64 - 1.3).collect();
                let mut x = d.clone();
                CyclicImplicit1d::new(n, coef).solve(&mut x);
                for (a, b) in periodic_matvec(coef, &x).iter().zip(&d) {
                    assert_relative_eq!(*a, *b, epsilon = 1e-12, max_relative = 1e-12);
                }
            }
        }
    }

    #[test]
    fn cyclic_increment_form_is_backward_euler_on_the_ring_and_conserves() {
        // Columns of a 3-wide array: v + A^-1 c L v = A^-1 v, column by column.
        let (nx, ny, coef) = (3, 9, 0.7);
        let v: Vec<f64> = (0..nx * ny)
            .map(|k| (k as f64 * 0.37).sin() + 1.0)
            .collect();
        let solver = CyclicImplicit1d::new(ny, coef);
        let mut cols = v.clone();
        solver.apply_columns(&mut cols, nx, coef, &mut vec![0.0; nx * ny]);
        for i in 0..nx {
            let mut column: Vec<f64> = (0..ny).map(|j| v[j * nx + i]).collect();
            let total: f64 = column.iter().sum();
            solver.solve(&mut column);
            for j in 0..ny {
                assert_relative_eq!(cols[j * nx + i], column[j], max_relative = 1e-13);
            }
            let after: f64 = (0..ny).map(|j| cols[j * nx + i]).sum();
            assert_relative_eq!(after, total, max_relative = 1e-15);
        }
    }

    #[test]
    fn thomas_matches_dense_elimination() {
        let d: Vec<f64> = (0..9).map(|i| ((i * 7) % 5) as f64 - 1.5).collect();
        let mut x = d.clone();
        Implicit1d::new(9, 2.7).solve(&mut x);
        for (a, b) in x.iter().zip(dense_solve(9, 2.7, &d)) {
            assert_relative_eq!(*a, b, max_relative = 1e-13);
        }
    }

    #[test]
    fn increment_form_is_the_plain_solve() {
        // v + (I - cL)^-1 c L v = (I - cL)^-1 v: backward Euler either way.
        let d: Vec<f64> = (0..11).map(|i| ((i * 7) % 5) as f64 - 1.5).collect();
        let solver = Implicit1d::new(11, 0.8);
        let (mut plain, mut incremental) = (d.clone(), d.clone());
        solver.solve(&mut plain);
        solver.apply(&mut incremental, 0.8, &mut [0.0; 11]);
        for (a, b) in plain.iter().zip(&incremental) {
            assert_relative_eq!(*a, *b, max_relative = 1e-13);
        }
    }

    #[test]
    fn column_apply_matches_row_apply_on_transpose() {
        let (nx, ny) = (3, 7);
        let v: Vec<f64> = (0..nx * ny).map(|k| (k as f64 * 0.37).sin()).collect();
        let mut cols = v.clone();
        let solver = Implicit1d::new(ny, 1.3);
        let mut scratch = vec![0.0; nx * ny];
        solver.apply_columns(&mut cols, nx, 2.6, &mut scratch);
        for i in 0..nx {
            let mut column: Vec<f64> = (0..ny).map(|j| v[j * nx + i]).collect();
            solver.apply(&mut column, 2.6, &mut scratch);
            for j in 0..ny {
                assert_relative_eq!(cols[j * nx + i], column[j], max_relative = 1e-14);
            }
        }
    }
}
