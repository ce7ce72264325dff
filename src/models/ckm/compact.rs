//! A fourth-order compact (Numerov / Pade) scheme for the CKM, still one tridiagonal solve per
//! grid line, with Richardson extrapolation of its Crank-Nicolson z-steps so that the total
//! error is fourth order in dx and dz.
//!
//! Space: at cell centres with even reflection at the walls (the CKM's no-flux walls), the
//! compact relation `(f_{i-1} + 10 f_i + f_{i+1}) / 12 = (u_{i-1} - 2 u_i + u_{i+1}) / h^2`
//! gives `f = u_xx` to O(h^4): `M f = D u / h^2` with `M` and `D` tridiagonal. The reflection
//! keeps fourth order at the walls too, since a solution with `u_x = 0` there has every odd
//! derivative zero there (`u_xxx = (u_x)_tau = 0`), so its even extension is smooth.
//!
//! z: the equation is marched in `tau = int b dz` (d^2), where it is `u_tau = lap u` with
//! constant coefficients whatever b(z), in uniform steps; Crank-Nicolson multiplied through by
//! `M` is `(M - c D) u' = (M + c D) u` with `c = dtau / (2 h^2)`: tridiagonal. In 3D the
//! factorised form `(Mx - cx Dx)(My - cy Dy) u' = (Mx + cx Dx)(My + cy Dy) u` is solved line
//! by line in x, then in y (its splitting error is O(dtau^3) per step, as Peaceman-Rachford's).
//! Both are symmetric one-step methods (their amplification `R(-s) = 1 / R(s)`), so the error
//! in z has only even powers of dtau, and `(4 u_{dtau/2} - u_{dtau}) / 3` is fourth order.
//! Steps are taken in increment form (`u' = u + (M - c D)^-1 2 c D u`): the increment sums to
//! zero (the columns of `M` sum to 1, those of `D` to 0), so the flux is kept to round-off.
//!
//! Smooth data only: from the floor's discontinuous orifice indicator neither the compact
//! stencil nor the extrapolation reaches its order (order 1.6 observed above a disc), so the
//! solver (`solve.rs`) starts this scheme from the exact solution once the floor's edges
//! have spread over the orifice (the product solutions of a slot or rectangle, the chord
//! quadrature of `disc.rs` for a disc), exact levels below; `auto` uses it for disc
//! orifices, `method = "compact"` anywhere.
//!
//! A silo periodic in y makes the y-lines rings: `M` and `D` wrap, the y-solves are cyclic
//! tridiagonal (Sherman-Morrison, see [`CompactLine`]), and fourth order needs no reflection
//! argument there (periodic data are smooth across the seam).

use super::fd::Grid;

/// `M - c D` on `n` cells with reflecting ends, or on a ring of `n` cells (a periodic
/// direction), factorised for Thomas sweeps; also applies `M` and `D` to a line.
///
/// On a ring the matrix is cyclic tridiagonal (`a = 10/12 + 2c` on the diagonal, `o = 1/12 - c`
/// beside it and in the corners), solved by Sherman-Morrison as
/// [`CyclicImplicit1d`](super::tridiagonal::CyclicImplicit1d) does: `B + u w^T` with
/// `u = (g, 0, ..., 0, o)`, `w = (1, 0, ..., 0, o / g)`, `g = -a`, so that `B` is tridiagonal
/// with the corners absorbed into its first and last diagonal entries; a solve is a Thomas
/// sweep of `B` and `x - z (w.x) / (1 + w.z)` with `z = B^-1 u` kept. `n = 2` holds too (the
/// one off-diagonal is `2 o`, half of it `B`'s and half the corner's).
#[derive(Debug, Clone)]
pub struct CompactLine {
    /// `c`: half the step over `h^2`.
    coef: f64,
    /// The constant off-diagonal of `M - c D`: `1/12 - c`.
    off: f64,
    upper: Vec<f64>,
    inv_pivot: Vec<f64>,
    /// On a ring: the Sherman-Morrison correction.
    ring: Option<RingCorrection>,
}

/// The Sherman-Morrison part of a cyclic [`CompactLine`] solve.
#[derive(Debug, Clone)]
struct RingCorrection {
    /// `B^-1 u`.
    z: Vec<f64>,
    /// `o / g`, the last component of `w`.
    w_last: f64,
    /// `1 / (1 + w.z)`.
    inv_denominator: f64,
}

impl CompactLine {
    /// Factorises `M - coef D` on `n >= 2` cells between reflecting walls.
    pub fn new(n: usize, coef: f64) -> Self {
        Self::factorise(n, coef, false)
    }

    /// Factorises `M - coef D` on a ring of `n >= 2` cells (a periodic direction).
    pub fn new_ring(n: usize, coef: f64) -> Self {
        Self::factorise(n, coef, true)
    }

    fn factorise(n: usize, coef: f64, ring: bool) -> Self {
        assert!(n >= 2, "a compact line needs at least 2 cells");
        let off = 1.0 / 12.0 - coef;
        let centre = 10.0 / 12.0 + 2.0 * coef;
        let g = -centre;
        let mut upper = vec![0.0; n];
        let mut inv_pivot = vec![0.0; n];
        let mut prev_upper = 0.0;
        for i in 0..n {
            let (first, last) = (i == 0, i + 1 == n);
            let diag = if ring {
                // The corners absorbed into B's first and last diagonal entries.
                centre - if first { g } else { 0.0 } - if last { off * off / g } else { 0.0 }
            } else {
                // A wall row reflects its missing neighbour onto itself.
                centre + (usize::from(first) + usize::from(last)) as f64 * off
            };
            let left = if first { 0.0 } else { off };
            let pivot = diag - left * prev_upper;
            inv_pivot[i] = 1.0 / pivot;
            upper[i] = if last { 0.0 } else { off / pivot };
            prev_upper = upper[i];
        }
        let mut line = Self {
            coef,
            off,
            upper,
            inv_pivot,
            ring: None,
        };
        if ring {
            let mut z = vec![0.0; n];
            z[0] = g;
            z[n - 1] = off;
            line.solve_b(&mut z);
            let w_last = off / g;
            line.ring = Some(RingCorrection {
                inv_denominator: 1.0 / (1.0 + z[0] + w_last * z[n - 1]),
                w_last,
                z,
            });
        }
        line
    }

    /// Whether the line is a ring (a periodic direction).
    fn is_ring(&self) -> bool {
        self.ring.is_some()
    }

    /// `v <- v + (M - c D)^-1 (2 c D v)`: one Crank-Nicolson step of the compact scheme on a
    /// line. `scratch` holds `v.len()` values.
    pub fn step(&self, v: &mut [f64], scratch: &mut [f64]) {
        debug_assert!(!self.is_ring(), "the line step reflects at both ends");
        let n = v.len();
        let scratch = &mut scratch[..n];
        let two_c = 2.0 * self.coef;
        let mut prev = 0.0;
        for i in 0..n {
            let left = v[i.saturating_sub(1)];
            let right = v[(i + 1).min(n - 1)];
            let rhs = two_c * (left - 2.0 * v[i] + right);
            prev = (rhs - self.off * prev) * self.inv_pivot[i];
            scratch[i] = prev;
        }
        let mut next = 0.0;
        for i in (0..n).rev() {
            next = scratch[i] - self.upper[i] * next;
            v[i] += next;
        }
    }

    /// Solves `(M - c D) x = d` in place along the slow index of a row-major `nx`-wide array
    /// (all columns at once, row by row); `scratch` holds `nx` values (used on a ring).
    fn solve_columns(&self, d: &mut [f64], nx: usize, scratch: &mut [f64]) {
        self.solve_b_columns(d, nx);
        if let Some(ring) = &self.ring {
            let ny = d.len() / nx;
            let f = &mut scratch[..nx];
            for ((f, &first), &last) in f.iter_mut().zip(&d[..nx]).zip(&d[(ny - 1) * nx..]) {
                *f = (first + ring.w_last * last) * ring.inv_denominator;
            }
            for (row, &z) in d.chunks_exact_mut(nx).zip(&ring.z) {
                for (x, &f) in row.iter_mut().zip(f.iter()) {
                    *x -= f * z;
                }
            }
        }
    }

    /// Solves `B x = d` (the matrix itself between walls) along the slow index of a row-major
    /// `nx`-wide array.
    fn solve_b_columns(&self, d: &mut [f64], nx: usize) {
        let ny = d.len() / nx;
        for x in &mut d[..nx] {
            *x *= self.inv_pivot[0];
        }
        for j in 1..ny {
            let (done, rest) = d.split_at_mut(j * nx);
            let below = &done[(j - 1) * nx..];
            let inv = self.inv_pivot[j];
            for (x, &b) in rest[..nx].iter_mut().zip(below) {
                *x = (*x - self.off * b) * inv;
            }
        }
        for j in (0..ny - 1).rev() {
            let (head, tail) = d.split_at_mut((j + 1) * nx);
            let up = self.upper[j];
            for (x, &a) in head[j * nx..].iter_mut().zip(&tail[..nx]) {
                *x -= up * a;
            }
        }
    }

    /// Solves `(M - c D) x = d` in place on one line.
    fn solve(&self, d: &mut [f64]) {
        self.solve_b(d);
        if let Some(ring) = &self.ring {
            let n = d.len();
            let f = (d[0] + ring.w_last * d[n - 1]) * ring.inv_denominator;
            for (x, z) in d.iter_mut().zip(&ring.z) {
                *x -= f * z;
            }
        }
    }

    /// Solves `B x = d` in place on one line (the matrix itself between walls).
    fn solve_b(&self, d: &mut [f64]) {
        let n = d.len();
        let mut prev = 0.0;
        for (x, inv) in d.iter_mut().zip(&self.inv_pivot) {
            prev = (*x - self.off * prev) * inv;
            *x = prev;
        }
        for i in (0..n.saturating_sub(1)).rev() {
            d[i] -= self.upper[i] * d[i + 1];
        }
    }
}

/// `(u_{i-1} - 2 u_i + u_{i+1})` with reflecting ends.
fn second_difference(u: &[f64], out: &mut [f64]) {
    let n = u.len();
    for i in 0..n {
        out[i] = u[i.saturating_sub(1)] - 2.0 * u[i] + u[(i + 1).min(n - 1)];
    }
}

/// `(f_{i-1} + 10 f_i + f_{i+1}) / 12` with reflecting ends, in place.
fn apply_m(f: &mut [f64], tmp: &mut [f64]) {
    let n = f.len();
    tmp[..n].copy_from_slice(f);
    for i in 0..n {
        f[i] = (tmp[i.saturating_sub(1)] + 10.0 * tmp[i] + tmp[(i + 1).min(n - 1)]) / 12.0;
    }
}

/// Compact Crank-Nicolson steps of one fixed diffusion time on one grid: the factorised line
/// operators and the scratch space of a step.
#[derive(Debug, Clone)]
pub struct CnStepper {
    grid: Grid,
    /// The step's diffusion time (d^2).
    dtau: f64,
    cx: CompactLine,
    /// The y-direction's line operator (3D only).
    cy: Option<CompactLine>,
    scratch: Vec<f64>,
    /// `My (Dx v)` (3D only).
    a: Vec<f64>,
    line: Vec<f64>,
    tmp: Vec<f64>,
}

impl CnStepper {
    /// Steps of diffusion time `dtau` (d^2) on `grid`, its y-direction a ring when
    /// `periodic_y` (3D only).
    pub fn new(grid: Grid, dtau: f64, periodic_y: bool) -> Self {
        let three_d = grid.is_3d();
        let longest = grid.nx.max(grid.ny);
        let y_line = |coef| {
            if periodic_y {
                CompactLine::new_ring(grid.ny, coef)
            } else {
                CompactLine::new(grid.ny, coef)
            }
        };
        Self {
            grid,
            dtau,
            cx: CompactLine::new(grid.nx, 0.5 * dtau / (grid.dx * grid.dx)),
            cy: three_d.then(|| y_line(0.5 * dtau / (grid.dy * grid.dy))),
            scratch: vec![0.0; grid.len()],
            a: if three_d {
                vec![0.0; grid.len()]
            } else {
                Vec::new()
            },
            line: vec![0.0; longest],
            tmp: vec![0.0; longest],
        }
    }

    /// The step's diffusion time (d^2).
    pub fn dtau(&self) -> f64 {
        self.dtau
    }

    /// One step of `v` (cell-centre values on the grid, row-major).
    pub fn step(&mut self, v: &mut [f64]) {
        let Some(cy) = &self.cy else {
            self.cx.step(v, &mut self.scratch);
            return;
        };
        let (nx, ny) = (self.grid.nx, self.grid.ny);
        let (cx, a, scratch, line, tmp) = (
            &self.cx,
            &mut self.a,
            &mut self.scratch,
            &mut self.line,
            &mut self.tmp,
        );
        let (two_cx, two_cy) = (2.0 * cx.coef, 2.0 * cy.coef);
        // The rows beside row j: reflected at walls, wrapped on a ring.
        let ring = cy.is_ring();
        let beside = |j: usize| {
            if ring {
                ((j + ny - 1) % ny * nx, (j + 1) % ny * nx)
            } else {
                (j.saturating_sub(1) * nx, (j + 1).min(ny - 1) * nx)
            }
        };
        // Right-hand side 2 (cx My Dx + cy Mx Dy) v: `a` = My (Dx v) by rows then columns,
        // `scratch` = Mx (Dy v) row by row.
        for j in 0..ny {
            second_difference(&v[j * nx..(j + 1) * nx], &mut a[j * nx..(j + 1) * nx]);
        }
        for j in 0..ny {
            let (below, above) = beside(j);
            let here = j * nx;
            for i in 0..nx {
                line[i] = v[below + i] - 2.0 * v[here + i] + v[above + i];
            }
            apply_m(&mut line[..nx], tmp);
            scratch[here..here + nx].copy_from_slice(&line[..nx]);
        }
        // My on the columns of `a`, combined into the right-hand side in `scratch`.
        for j in 0..ny {
            let (below, above) = beside(j);
            let here = j * nx;
            for i in 0..nx {
                let my = (a[below + i] + 10.0 * a[here + i] + a[above + i]) / 12.0;
                line[i] = two_cx * my + two_cy * scratch[here + i];
            }
            scratch[here..here + nx].copy_from_slice(&line[..nx]);
        }
        // (Mx - cx Dx) along rows, then (My - cy Dy) along columns; v += the increment.
        for j in 0..ny {
            cx.solve(&mut scratch[j * nx..(j + 1) * nx]);
        }
        cy.solve_columns(scratch, nx, line);
        for (x, d) in v.iter_mut().zip(scratch.iter()) {
            *x += d;
        }
    }
}

/// Marches `v` (cell-centre values on `grid`, row-major) by `steps` compact Crank-Nicolson
/// steps over diffusion time `tau` (d^2), y a ring when `periodic_y`: second order in the
/// step, fourth in space.
pub fn march_cn(v: &mut [f64], grid: Grid, periodic_y: bool, tau: f64, steps: usize) {
    let mut stepper = CnStepper::new(grid, tau / steps as f64, periodic_y);
    for _ in 0..steps {
        stepper.step(v);
    }
}

/// The fourth-order march step by step (for the solver, which keeps levels on the way): a
/// march of whole steps and one of half steps side by side from the same start, their
/// Richardson extrapolation `(4 fine - coarse) / 3` read at any whole step. Each march goes
/// on from its own state, never from the extrapolation (which is not a Crank-Nicolson
/// solution and would lose the even error expansion).
#[derive(Debug, Clone)]
pub struct CompactMarcher {
    grid: Grid,
    /// Whether the y-direction is a ring.
    periodic_y: bool,
    coarse: Vec<f64>,
    fine: Vec<f64>,
    /// Steppers of the last step's diffusion time and of its half, kept while it repeats.
    steppers: Option<(CnStepper, CnStepper)>,
}

impl CompactMarcher {
    /// A march from `start` (cell-centre values on `grid`, row-major: smooth data, point
    /// values of the solution), y a ring when `periodic_y`.
    pub fn new(grid: Grid, periodic_y: bool, start: Vec<f64>) -> Self {
        Self {
            grid,
            periodic_y,
            fine: start.clone(),
            coarse: start,
            steppers: None,
        }
    }

    /// One whole step of diffusion time `dtau` (d^2): one coarse step, two fine half steps.
    /// Costs three compact steps.
    pub fn step(&mut self, dtau: f64) {
        if self.steppers.as_ref().is_none_or(|(c, _)| c.dtau() != dtau) {
            self.steppers = Some((
                CnStepper::new(self.grid, dtau, self.periodic_y),
                CnStepper::new(self.grid, 0.5 * dtau, self.periodic_y),
            ));
        }
        let (coarse, fine) = self.steppers.as_mut().expect("set just above");
        coarse.step(&mut self.coarse);
        fine.step(&mut self.fine);
        fine.step(&mut self.fine);
    }

    /// The extrapolated (fourth-order) values into `out`.
    pub fn value_into(&self, out: &mut [f64]) {
        for ((o, f), c) in out.iter_mut().zip(&self.fine).zip(&self.coarse) {
            *o = (4.0 * f - c) / 3.0;
        }
    }
}

/// Marches `v` over diffusion time `tau` (d^2), y a ring when `periodic_y`, to fourth order
/// in the step too: Richardson extrapolation `(4 u_{2 steps} - u_{steps}) / 3` of
/// [`march_cn`]. Costs three marches of `steps`.
pub fn march(v: &mut [f64], grid: Grid, periodic_y: bool, tau: f64, steps: usize) {
    let mut coarse = v.to_vec();
    march_cn(&mut coarse, grid, periodic_y, tau, steps);
    march_cn(v, grid, periodic_y, tau, 2 * steps);
    for (f, c) in v.iter_mut().zip(&coarse) {
        *f = (4.0 * *f - c) / 3.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_factorised_line_solves_its_matrix() {
        let (n, c) = (9, 0.37);
        let line = CompactLine::new(n, c);
        let x: Vec<f64> = (0..n)
            .map(|i| (i as f64 * 0.7).sin() + 0.1 * i as f64)
            .collect();
        // d = (M - c D) x, with reflecting ends.
        let mut dx = vec![0.0; n];
        second_difference(&x, &mut dx);
        let mut mx = x.clone();
        apply_m(&mut mx, &mut vec![0.0; n]);
        let mut d: Vec<f64> = mx.iter().zip(&dx).map(|(m, l)| m - c * l).collect();
        let mut cols = d.clone();
        line.solve(&mut d);
        line.solve_columns(&mut cols, 1, &mut [0.0]);
        for i in 0..n {
            assert!(
                (d[i] - x[i]).abs() < 1e-13,
                "{i}: {} against {}",
                d[i],
                x[i]
            );
            assert!((cols[i] - x[i]).abs() < 1e-13);
        }
    }

    #[test]
    fn the_ring_line_solves_its_circulant_matrix() {
        // d = (M - c D) x with both operators wrapped, solved back by the Sherman-Morrison
        // factorisation, for n = 2 (both neighbours the one other cell) and longer rings, on
        // one line and as columns of a 3-wide array.
        for n in [2usize, 3, 9] {
            let c = 0.37;
            let line = CompactLine::new_ring(n, c);
            let x: Vec<f64> = (0..n)
                .map(|i| (i as f64 * 0.7).sin() + 0.1 * i as f64)
                .collect();
            let d: Vec<f64> = (0..n)
                .map(|i| {
                    let (l, r) = (x[(i + n - 1) % n], x[(i + 1) % n]);
                    (l + 10.0 * x[i] + r) / 12.0 - c * (l - 2.0 * x[i] + r)
                })
                .collect();
            let mut one = d.clone();
            line.solve(&mut one);
            let mut cols: Vec<f64> = d.iter().flat_map(|&v| [v, 2.0 * v, -v]).collect();
            line.solve_columns(&mut cols, 3, &mut [0.0; 3]);
            for i in 0..n {
                assert!((one[i] - x[i]).abs() < 1e-13, "n {n}, {i}: {}", one[i]);
                for (k, scale) in [1.0, 2.0, -1.0].into_iter().enumerate() {
                    assert!((cols[3 * i + k] - scale * x[i]).abs() < 1e-13);
                }
            }
        }
    }

    #[test]
    fn the_step_by_step_march_is_the_whole_march_bit_for_bit() {
        let grid = Grid {
            nx: 17,
            ny: 13,
            dx: 0.6,
            dy: 0.9,
        };
        let start: Vec<f64> = (0..grid.len())
            .map(|k| (k as f64 * 0.37).sin() + 2.0)
            .collect();
        let mut whole = start.clone();
        march(&mut whole, grid, false, 12.0, 20);
        let mut marcher = CompactMarcher::new(grid, false, start);
        for _ in 0..20 {
            marcher.step(12.0 / 20.0);
        }
        let mut stepped = vec![0.0; grid.len()];
        marcher.value_into(&mut stepped);
        for (a, b) in whole.iter().zip(&stepped) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }

    #[test]
    fn steps_keep_the_flux() {
        let grid = Grid {
            nx: 30,
            ny: 20,
            dx: 0.5,
            dy: 0.7,
        };
        // Between walls and on a ring in y alike.
        for ring in [false, true] {
            let mut v: Vec<f64> = (0..grid.len()).map(|k| ((k * 7919) % 13) as f64).collect();
            let before = grid.flux(&v);
            march(&mut v, grid, ring, 50.0, 300);
            assert!((grid.flux(&v) / before - 1.0).abs() < 1e-13, "ring {ring}");
        }
    }
}
