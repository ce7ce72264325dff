//! The 1D implicit solves the marcher sweeps with: `I - c L` for the Laplacian with no-flux
//! walls ([`Implicit1d`], Thomas) and for the ring of a periodic direction
//! ([`CyclicImplicit1d`], Sherman-Morrison on Thomas), both also applying steps in increment
//! form so the flux is kept to round-off.

/// `I - c L` for the 1D Neumann Laplacian `L` (times `dx^2`), factorised for Thomas sweeps.
///
/// Besides the plain solve it applies steps in increment form, `v <- v + (I - c L)^-1 e L v`:
/// backward Euler is `e = c`, Crank-Nicolson `e = 2c` (with `c` half the step's `r`). The
/// increment `e L v` sums to zero, and rounding then acts on the small increment instead of
/// on `v`, which is what keeps the flux to round-off over 10^4 steps.
#[derive(Debug, Clone)]
pub struct Implicit1d {
    pub(super) coef: f64,
    upper: Vec<f64>,
    inv_pivot: Vec<f64>,
    /// `coef * inv_pivot`, so the forward recurrence is one multiply-add deep.
    coef_inv_pivot: Vec<f64>,
}

impl Implicit1d {
    /// Factorises `I - coef L` on `n` cells.
    pub fn new(n: usize, coef: f64) -> Self {
        let mut upper = vec![0.0; n];
        let mut inv_pivot = vec![0.0; n];
        let mut prev_upper = 0.0;
        for i in 0..n {
            let off_left = if i == 0 { 0.0 } else { coef };
            let off_right = if i + 1 == n { 0.0 } else { coef };
            let diag = 1.0 + off_left + off_right;
            let pivot = diag + off_left * prev_upper;
            inv_pivot[i] = 1.0 / pivot;
            upper[i] = -off_right / pivot;
            prev_upper = upper[i];
        }
        let coef_inv_pivot = inv_pivot.iter().map(|p| coef * p).collect();
        Self {
            coef,
            upper,
            inv_pivot,
            coef_inv_pivot,
        }
    }

    /// Solves `(I - coef L) x = d` in place: the plain Thomas sweep (the cost floor).
    pub fn solve(&self, d: &mut [f64]) {
        let mut prev = 0.0;
        for ((di, inv), cinv) in d.iter_mut().zip(&self.inv_pivot).zip(&self.coef_inv_pivot) {
            prev = cinv * prev + *di * inv;
            *di = prev;
        }
        let n = d.len();
        for i in (0..n.saturating_sub(1)).rev() {
            d[i] -= self.upper[i] * d[i + 1];
        }
    }

    /// `v <- v + (I - coef L)^-1 (explicit L v)` in place, the right-hand side fused into the
    /// forward sweep and the update into the backward one. `scratch` holds `v.len()` values.
    pub fn apply(&self, v: &mut [f64], explicit: f64, scratch: &mut [f64]) {
        let n = v.len();
        let scratch = &mut scratch[..n];
        let mut prev = 0.0;
        for i in 0..n {
            let left = v[i.saturating_sub(1)];
            let right = v[(i + 1).min(n - 1)];
            let rhs = explicit * (left - 2.0 * v[i] + right);
            prev = self.coef_inv_pivot[i] * prev + rhs * self.inv_pivot[i];
            scratch[i] = prev;
        }
        let mut next = 0.0;
        for i in (0..n).rev() {
            next = scratch[i] - self.upper[i] * next;
            v[i] += next;
        }
    }

    /// [`Implicit1d::apply`] along the slow index of a row-major `nx`-wide array (all columns
    /// at once, so the sweeps walk memory row by row). `scratch` holds `v.len()` values.
    pub fn apply_columns(&self, v: &mut [f64], nx: usize, explicit: f64, scratch: &mut [f64]) {
        let ny = v.len() / nx;
        for j in 0..ny {
            let below = &v[j.saturating_sub(1) * nx..][..nx];
            let here = &v[j * nx..][..nx];
            let above = &v[(j + 1).min(ny - 1) * nx..][..nx];
            let (done, rest) = scratch.split_at_mut(j * nx);
            let prev_row = if j == 0 {
                None
            } else {
                Some(&done[(j - 1) * nx..])
            };
            let (inv, cinv) = (self.inv_pivot[j], self.coef_inv_pivot[j]);
            for i in 0..nx {
                let rhs = explicit * (below[i] - 2.0 * here[i] + above[i]);
                let prev = prev_row.map_or(0.0, |p| p[i]);
                rest[i] = cinv * prev + rhs * inv;
            }
        }
        for j in (0..ny).rev() {
            let up = self.upper[j];
            for i in 0..nx {
                let next = if j + 1 < ny {
                    scratch[(j + 1) * nx + i]
                } else {
                    0.0
                };
                let increment = scratch[j * nx + i] - up * next;
                scratch[j * nx + i] = increment;
                v[j * nx + i] += increment;
            }
        }
    }
}

/// `I - c L` for the 1D periodic Laplacian `L` (times `dx^2`, the circulant `1, -2, 1`) on
/// `n >= 2` cells: cyclic tridiagonal, solved by Sherman-Morrison. Writing the matrix as
/// `B + u w^T` with `u = (g, 0, ..., 0, -c)`, `w = (1, 0, ..., 0, -c / g)` and `g = -(1 + 2c)`
/// leaves `B` tridiagonal (its corners absorbed into the first and last diagonal entries);
/// `B` is factorised once for Thomas sweeps and `z = B^-1 u` kept, so a solve is one Thomas
/// sweep plus `x - z (w.x) / (1 + w.z)`. `n = 2` is the 2 x 2 matrix `[[1+2c, -2c], [-2c,
/// 1+2c]]` (both neighbours of a cell are the other one), for which the same formula holds.
/// Like [`Implicit1d`] it applies steps in increment form, so the flux is kept to round-off
/// (the circulant `L` has zero column sums, and so has `(I - cL)^-1 - I`).
#[derive(Debug, Clone)]
pub struct CyclicImplicit1d {
    pub(super) coef: f64,
    upper: Vec<f64>,
    inv_pivot: Vec<f64>,
    /// The subdiagonal entry of `B` (the same `-c` in every row), for the forward sweep.
    lower: f64,
    /// `B^-1 u`.
    z: Vec<f64>,
    /// `w_last = -c / g`, the last component of `w`.
    w_last: f64,
    /// `1 / (1 + w.z)`.
    inv_denominator: f64,
}

impl CyclicImplicit1d {
    /// Factorises `I - coef L_periodic` on `n >= 2` cells.
    pub fn new(n: usize, coef: f64) -> Self {
        assert!(n >= 2, "a periodic direction needs at least 2 cells");
        let c = coef;
        let g = -(1.0 + 2.0 * c);
        // Off-diagonals of the periodic matrix (n = 2: both neighbours are the one other cell,
        // so the single off-diagonal is -2c, of which -c is B's and -c the corner's).
        let (off, corner) = (-c, -c);
        let mut diag = vec![1.0 + 2.0 * c; n];
        diag[0] -= g;
        diag[n - 1] -= corner * corner / g;
        let mut upper = vec![0.0; n];
        let mut inv_pivot = vec![0.0; n];
        let mut prev_upper = 0.0;
        for i in 0..n {
            let sub = if i == 0 { 0.0 } else { off };
            let sup = if i + 1 == n { 0.0 } else { off };
            let pivot = diag[i] - sub * prev_upper;
            inv_pivot[i] = 1.0 / pivot;
            upper[i] = sup / pivot;
            prev_upper = upper[i];
        }
        let mut solver = Self {
            coef,
            upper,
            inv_pivot,
            lower: off,
            z: Vec::new(),
            w_last: corner / g,
            inv_denominator: 0.0,
        };
        let mut z = vec![0.0; n];
        z[0] = g;
        z[n - 1] = corner;
        solver.solve_b(&mut z);
        solver.inv_denominator = 1.0 / (1.0 + z[0] + solver.w_last * z[n - 1]);
        solver.z = z;
        solver
    }

    /// Solves `B x = d` in place (the Thomas sweep).
    fn solve_b(&self, d: &mut [f64]) {
        let n = d.len();
        let mut prev = 0.0;
        for (di, inv) in d.iter_mut().zip(&self.inv_pivot) {
            prev = (*di - self.lower * prev) * inv;
            *di = prev;
        }
        for i in (0..n - 1).rev() {
            d[i] -= self.upper[i] * d[i + 1];
        }
    }

    /// Solves `(I - coef L_periodic) x = d` in place.
    pub fn solve(&self, d: &mut [f64]) {
        self.solve_b(d);
        let n = d.len();
        let f = (d[0] + self.w_last * d[n - 1]) * self.inv_denominator;
        for (x, z) in d.iter_mut().zip(&self.z) {
            *x -= f * z;
        }
    }

    /// `v <- v + (I - coef L)^-1 (explicit L v)` in place along the slow index of a row-major
    /// `nx`-wide array (every column at once). `scratch` holds `v.len()` values.
    pub fn apply_columns(&self, v: &mut [f64], nx: usize, explicit: f64, scratch: &mut [f64]) {
        let ny = v.len() / nx;
        let scratch = &mut scratch[..v.len()];
        // The right-hand side is the increment `explicit L v` alone (summing to zero).
        for j in 0..ny {
            let below = &v[((j + ny - 1) % ny) * nx..][..nx];
            let here = &v[j * nx..][..nx];
            let above = &v[((j + 1) % ny) * nx..][..nx];
            for (((o, b), h), a) in scratch[j * nx..][..nx]
                .iter_mut()
                .zip(below)
                .zip(here)
                .zip(above)
            {
                *o = explicit * (b - 2.0 * h + a);
            }
        }
        // Forward and backward Thomas sweeps of B, row by row.
        for j in 0..ny {
            let inv = self.inv_pivot[j];
            if j == 0 {
                for s in &mut scratch[..nx] {
                    *s *= inv;
                }
            } else {
                let (done, rest) = scratch.split_at_mut(j * nx);
                let prev = &done[(j - 1) * nx..];
                for (s, p) in rest[..nx].iter_mut().zip(prev) {
                    *s = (*s - self.lower * p) * inv;
                }
            }
        }
        for j in (0..ny - 1).rev() {
            let up = self.upper[j];
            let (head, tail) = scratch.split_at_mut((j + 1) * nx);
            for (s, n) in head[j * nx..].iter_mut().zip(&tail[..nx]) {
                *s -= up * n;
            }
        }
        // The Sherman-Morrison correction, column by column, and the update.
        for i in 0..nx {
            let f = (scratch[i] + self.w_last * scratch[(ny - 1) * nx + i]) * self.inv_denominator;
            for j in 0..ny {
                v[j * nx + i] += scratch[j * nx + i] - f * self.z[j];
            }
        }
    }
}
