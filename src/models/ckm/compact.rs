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
//! stencil nor the extrapolation reaches its order, so the solver uses this scheme when it
//! starts from the exact solution above the floor (the benchmark case).

use super::fd::Grid;

/// `M - c D` on `n` cells with reflecting ends, factorised for Thomas sweeps; also applies
/// `M` and `D` to a line.
#[derive(Debug, Clone)]
pub struct CompactLine {
    /// `c`: half the step over `h^2`.
    coef: f64,
    /// The constant off-diagonal of `M - c D`: `1/12 - c`.
    off: f64,
    upper: Vec<f64>,
    inv_pivot: Vec<f64>,
}

impl CompactLine {
    /// Factorises `M - coef D` on `n >= 2` cells.
    pub fn new(n: usize, coef: f64) -> Self {
        let off = 1.0 / 12.0 - coef;
        let mut upper = vec![0.0; n];
        let mut inv_pivot = vec![0.0; n];
        let mut prev_upper = 0.0;
        for i in 0..n {
            // A wall row reflects its missing neighbour onto itself.
            let walls = usize::from(i == 0) + usize::from(i + 1 == n);
            let diag = 10.0 / 12.0 + 2.0 * coef + walls as f64 * off;
            let left = if i == 0 { 0.0 } else { off };
            let pivot = diag - left * prev_upper;
            inv_pivot[i] = 1.0 / pivot;
            upper[i] = if i + 1 == n { 0.0 } else { off / pivot };
            prev_upper = upper[i];
        }
        Self {
            coef,
            off,
            upper,
            inv_pivot,
        }
    }

    /// `v <- v + (M - c D)^-1 (2 c D v)`: one Crank-Nicolson step of the compact scheme on a
    /// line. `scratch` holds `v.len()` values.
    pub fn step(&self, v: &mut [f64], scratch: &mut [f64]) {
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
    /// (all columns at once, row by row).
    fn solve_columns(&self, d: &mut [f64], nx: usize) {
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

/// Marches `v` (cell-centre values on `grid`, row-major) by `steps` compact Crank-Nicolson
/// steps over diffusion time `tau` (d^2): second order in the step, fourth in space.
pub fn march_cn(v: &mut [f64], grid: Grid, tau: f64, steps: usize) {
    let dtau = tau / steps as f64;
    let cx = CompactLine::new(grid.nx, 0.5 * dtau / (grid.dx * grid.dx));
    let mut scratch = vec![0.0; grid.len()];
    if !grid.is_3d() {
        for _ in 0..steps {
            cx.step(v, &mut scratch);
        }
        return;
    }
    let (nx, ny) = (grid.nx, grid.ny);
    let cy = CompactLine::new(ny, 0.5 * dtau / (grid.dy * grid.dy));
    let (two_cx, two_cy) = (2.0 * cx.coef, 2.0 * cy.coef);
    let mut a = vec![0.0; grid.len()];
    let mut line = vec![0.0; nx.max(ny)];
    let mut tmp = vec![0.0; nx.max(ny)];
    for _ in 0..steps {
        // Right-hand side 2 (cx My Dx + cy Mx Dy) v: `a` = My (Dx v) by rows then columns,
        // `scratch` = Mx (Dy v) row by row.
        for j in 0..ny {
            second_difference(&v[j * nx..(j + 1) * nx], &mut a[j * nx..(j + 1) * nx]);
        }
        for j in 0..ny {
            let below = j.saturating_sub(1) * nx;
            let above = (j + 1).min(ny - 1) * nx;
            let here = j * nx;
            for i in 0..nx {
                line[i] = v[below + i] - 2.0 * v[here + i] + v[above + i];
            }
            apply_m(&mut line[..nx], &mut tmp);
            scratch[here..here + nx].copy_from_slice(&line[..nx]);
        }
        // My on the columns of `a`, combined into the right-hand side in `scratch`.
        for j in 0..ny {
            let below = j.saturating_sub(1) * nx;
            let above = (j + 1).min(ny - 1) * nx;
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
        cy.solve_columns(&mut scratch, nx);
        for (x, d) in v.iter_mut().zip(&scratch) {
            *x += d;
        }
    }
}

/// Marches `v` over diffusion time `tau` (d^2) to fourth order in the step too: Richardson
/// extrapolation `(4 u_{2 steps} - u_{steps}) / 3` of [`march_cn`]. Costs three marches of
/// `steps`.
pub fn march(v: &mut [f64], grid: Grid, tau: f64, steps: usize) {
    let mut coarse = v.to_vec();
    march_cn(&mut coarse, grid, tau, steps);
    march_cn(v, grid, tau, 2 * steps);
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
        line.solve_columns(&mut cols, 1);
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
    fn steps_keep_the_flux() {
        let grid = Grid {
            nx: 30,
            ny: 20,
            dx: 0.5,
            dy: 0.7,
        };
        let mut v: Vec<f64> = (0..grid.len()).map(|k| ((k * 7919) % 13) as f64).collect();
        let before = grid.flux(&v);
        march(&mut v, grid, 50.0, 300);
        assert!((grid.flux(&v) / before - 1.0).abs() < 1e-13);
    }
}
