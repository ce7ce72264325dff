//! The exact solution of the CKM above a disc orifice, by quadrature over the disc: the start
//! data the fourth-order compact scheme needs above a disc (its floor indicator is
//! discontinuous, where neither the compact stencil nor the Richardson extrapolation in z
//! reaches its order).
//!
//! In `tau = int b dz` the model is the heat equation, so the field of any floor data is the
//! superposition of the walls' heat kernel over it. Cutting the disc of radius `R` about
//! `(cx, cy)` into chords at `x' = cx + R sin(theta)`, each chord `|y' - cy| < R cos(theta)` is
//! an interval in y whose exact solution with walls ([`Source1d::Interval`]) times the kernel
//! of a point at `x'` in x ([`Source1d::Point`]) is the chord's contribution:
//!
//! `v(x, y, tau) = int_{-pi/2}^{pi/2} R cos(theta) P(x; cx + R sin theta) I(y; cy +- R cos theta) dtheta`.
//!
//! The integrand, continued to the whole circle (`cos` changes sign with the interval's
//! orientation), is smooth and periodic, and symmetric about `theta = pi/2`: the midpoint rule
//! on `[-pi/2, pi/2]` is the trapezoid rule on the circle and converges exponentially, at a
//! rate set by the spread `sqrt(4 tau)` against `R` (so the node count is doubled until two
//! counts agree to round-off). On a grid the sum is a product of an `x` table and a `y` table
//! per node: `(n_x + n_y)` one-dimensional image sums per node, not `n_x n_y`.

use super::exact::Source1d;

/// Floor data `v = 1` on a disc, for the exact solution by chords.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscSource {
    /// Centre across the width (d).
    pub cx: f64,
    /// Centre through the thickness (d).
    pub cy: f64,
    /// Radius (d).
    pub radius: f64,
    /// Silo width (d).
    pub width: f64,
    /// Silo thickness (d), the period of a periodic `y`.
    pub thickness: f64,
    /// Whether `y` is periodic (translates instead of mirror images in y).
    pub periodic_y: bool,
}

/// Largest node count tried; at the spreads the solver starts from (`sqrt(4 tau) >= R / 2`)
/// 64 nodes already agree with 128 to round-off.
const MAX_NODES: usize = 4096;

/// Two node counts agree when their largest difference is below this share of the peak.
const AGREE: f64 = 1e-14;

impl DiscSource {
    /// The chord of node `m` of `nodes`: its weight `(pi / nodes) R cos(theta)`, position
    /// across x and interval through y.
    fn chord(&self, m: usize, nodes: usize) -> (f64, Source1d, Source1d) {
        let theta =
            -std::f64::consts::FRAC_PI_2 + (m as f64 + 0.5) * std::f64::consts::PI / nodes as f64;
        let (s, c) = theta.sin_cos();
        let half = self.radius * c;
        let (lo, hi) = (self.cy - half, self.cy + half);
        let y = if self.periodic_y {
            Source1d::PeriodicInterval { lo, hi }
        } else {
            Source1d::Interval { lo, hi }
        };
        (
            std::f64::consts::PI / nodes as f64 * half,
            Source1d::Point {
                at: self.cx + self.radius * s,
            },
            y,
        )
    }

    /// The downward speed at `(x, y)` (d) after diffusion time `tau > 0` (d^2) with `nodes`
    /// chords.
    pub fn eval(&self, x: f64, y: f64, tau: f64, nodes: usize) -> f64 {
        (0..nodes)
            .map(|m| {
                let (w, px, iy) = self.chord(m, nodes);
                w * px.eval(x, tau, self.width).0 * iy.eval(y, tau, self.thickness).0
            })
            .sum()
    }

    /// The downward speed at every `(xs[i], ys[j])` (d), `i` fastest, after diffusion time
    /// `tau > 0` (d^2) with `nodes` chords.
    pub fn on_grid_with(&self, xs: &[f64], ys: &[f64], tau: f64, nodes: usize) -> Vec<f64> {
        let mut v = vec![0.0; xs.len() * ys.len()];
        let mut fx = vec![0.0; xs.len()];
        for m in 0..nodes {
            let (w, px, iy) = self.chord(m, nodes);
            for (f, &x) in fx.iter_mut().zip(xs) {
                *f = w * px.eval(x, tau, self.width).0;
            }
            for (row, &y) in v.chunks_exact_mut(xs.len()).zip(ys) {
                let fy = iy.eval(y, tau, self.thickness).0;
                for (out, f) in row.iter_mut().zip(&fx) {
                    *out += f * fy;
                }
            }
        }
        v
    }

    /// [`DiscSource::on_grid_with`] with the node count doubled from 16 until two counts agree
    /// to round-off; also returns the count. `None` if 4096 nodes are not enough (a spread
    /// far below the radius, which the solver never asks for).
    pub fn on_grid(&self, xs: &[f64], ys: &[f64], tau: f64) -> Option<(Vec<f64>, usize)> {
        let mut nodes = 16;
        let mut previous = self.on_grid_with(xs, ys, tau, nodes);
        while nodes < MAX_NODES {
            nodes *= 2;
            let next = self.on_grid_with(xs, ys, tau, nodes);
            let peak = next.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let worst = next
                .iter()
                .zip(&previous)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            if worst <= AGREE * peak {
                return Some((next, nodes));
            }
            previous = next;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(width: f64) -> DiscSource {
        DiscSource {
            cx: 0.5 * width,
            cy: 0.5 * width,
            radius: 3.0,
            width,
            thickness: width,
            periodic_y: false,
        }
    }

    #[test]
    fn the_centre_of_a_disc_far_from_walls_is_the_radial_gaussian_integral() {
        // In free space the centre sees the 2D Gaussian of variance 2 tau per axis within R:
        // 1 - exp(-R^2 / (4 tau)). Walls 100 spreads away change it below 1e-300.
        let d = disc(400.0);
        for tau in [0.5, 2.25, 9.0, 40.0] {
            let xs = [200.0];
            let (v, nodes) = d.on_grid(&xs, &xs, tau).unwrap();
            let want = 1.0 - (-9.0 / (4.0 * tau)).exp();
            assert!(
                (v[0] - want).abs() < 1e-14,
                "tau {tau}: {} against {want} ({nodes} nodes)",
                v[0]
            );
            assert!((d.eval(200.0, 200.0, tau, nodes) - v[0]).abs() < 1e-15);
        }
    }

    #[test]
    fn the_flux_is_the_disc_s_area() {
        // Midpoint sums over the box of a smooth function whose even extension is smooth:
        // spectrally accurate, so 1e-12.
        let d = DiscSource {
            cx: 6.0,
            cy: 9.0,
            radius: 2.5,
            width: 16.0,
            thickness: 12.0,
            periodic_y: false,
        };
        let n = 320;
        let (hx, hy) = (16.0 / n as f64, 12.0 / n as f64);
        let xs: Vec<f64> = (0..n).map(|i| (i as f64 + 0.5) * hx).collect();
        let ys: Vec<f64> = (0..n).map(|j| (j as f64 + 0.5) * hy).collect();
        for tau in [1.0, 10.0, 300.0] {
            let (v, _) = d.on_grid(&xs, &ys, tau).unwrap();
            let flux: f64 = v.iter().sum::<f64>() * hx * hy;
            let area = std::f64::consts::PI * 2.5 * 2.5;
            assert!(
                (flux / area - 1.0).abs() < 1e-12,
                "tau {tau}: {flux} / {area}"
            );
        }
    }
}
