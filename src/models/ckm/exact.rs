//! Exact solutions of the kinematic model `dv/dz = b(z) lap_h v` in a rectangular silo.
//!
//! With `b` depending on height only, the substitution `tau = int_0^z b dz'` turns the model
//! into the heat equation `dv/dtau = lap_h v`, so every solution below is exact for any `b(z)`,
//! not only for a constant `b`. Side walls (`dv/dn = 0`) are handled either by the image sum
//! (sources mirrored at `0` and `W`, period `2W`) or by the equivalent cosine series; each
//! evaluation uses whichever converges faster and truncates it when the next term is below
//! machine precision. `erf` is libm's (musl's, within an ulp): statrs' is only good to
//! about 1e-10, which would cap every error measured against these solutions.
//!
//! A periodic axis (a silo periodic through its thickness, `silo.periodic_y`) has no walls to
//! mirror in: the floor data repeats with period `T` and so does the solution, the image sum
//! running over the translates at `+ k T` alone (no mirrored images) and the series over
//! `cos` and `sin` of `2 pi k y / T`. Both are the same heat kernel on a circle, so they agree
//! to round-off, and an interval spanning the whole period gives `v = 1` (the slot).

use libm::{erf, erfc};
use std::f64::consts::PI;

/// Floor data along one horizontal axis of a box `[0, extent]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Source1d {
    /// `v = 1` on `lo < x < hi`, 0 elsewhere (a slot or one side of a rectangle), in d.
    Interval {
        /// Lower edge (d).
        lo: f64,
        /// Upper edge (d).
        hi: f64,
    },
    /// A point source of unit integral at `at` (d).
    Point {
        /// Position (d).
        at: f64,
    },
    /// Uniform in this axis (`v = 1`): the thickness direction of a slot in a 3D silo.
    Uniform,
    /// `v = 1` on `lo < x < hi` repeated with the axis's period (a periodic axis), in d.
    PeriodicInterval {
        /// Lower edge (d).
        lo: f64,
        /// Upper edge (d).
        hi: f64,
    },
    /// A point source of unit integral per period at `at` (d), repeated with the period.
    PeriodicPoint {
        /// Position (d).
        at: f64,
    },
}

/// `erf(u) - erf(w)` without cancellation in the tails.
fn erf_diff(u: f64, w: f64) -> f64 {
    if u > 0.0 && w > 0.0 {
        erfc(w) - erfc(u)
    } else if u < 0.0 && w < 0.0 {
        erfc(-u) - erfc(-w)
    } else {
        erf(u) - erf(w)
    }
}

/// Image sum is used while the spread `sqrt(4 tau)` is below this many widths; beyond it the
/// cosine series needs fewer terms (both are exact to round-off either way).
const IMAGE_SPREAD_LIMIT: f64 = 1.0;

/// erfc(6.5) ~ 4e-20 and exp(-6.5^2) ~ 5e-19: images farther than this many spreads are below
/// double precision relative to the profile's peak.
const IMAGE_CUTOFF_SPREADS: f64 = 6.5;

impl Source1d {
    /// Value and `d/dx` of the solution at `x` (d) after diffusion time `tau = int b dz` (d^2),
    /// on `[0, extent]` (d) with no-flux walls. `tau` must be positive.
    pub fn eval(&self, x: f64, tau: f64, extent: f64) -> (f64, f64) {
        let spread = (4.0 * tau).sqrt();
        match *self {
            Source1d::Uniform => (1.0, 0.0),
            // `extent` is the period here: the same limit, against the period's length.
            Source1d::PeriodicInterval { .. } | Source1d::PeriodicPoint { .. } => {
                if spread < IMAGE_SPREAD_LIMIT * extent {
                    self.periodic_images(x, spread, extent)
                } else {
                    self.periodic_series(x, tau, extent)
                }
            }
            _ if spread < IMAGE_SPREAD_LIMIT * extent => self.images(x, spread, extent),
            _ => self.cosine_series(x, tau, extent),
        }
    }

    fn images(&self, x: f64, spread: f64, extent: f64) -> (f64, f64) {
        let period = 2.0 * extent;
        let kmax = ((IMAGE_CUTOFF_SPREADS * spread + period) / period).ceil() as i64;
        let (mut v, mut dv) = (0.0, 0.0);
        let gauss = |s: f64| (-(s * s)).exp() / (spread * PI.sqrt());
        for k in -kmax..=kmax {
            let shift = k as f64 * period;
            match *self {
                Source1d::Interval { lo, hi } => {
                    // The interval itself and its mirror image about x = 0, both repeated.
                    for (a, c) in [(lo + shift, hi + shift), (-hi + shift, -lo + shift)] {
                        let (u, w) = ((x - a) / spread, (x - c) / spread);
                        v += 0.5 * erf_diff(u, w);
                        dv += gauss(u) - gauss(w);
                    }
                }
                Source1d::Point { at } => {
                    for p in [at + shift, -at + shift] {
                        let s = (x - p) / spread;
                        let g = gauss(s);
                        v += g;
                        dv += -2.0 * s / spread * g;
                    }
                }
                Source1d::Uniform
                | Source1d::PeriodicInterval { .. }
                | Source1d::PeriodicPoint { .. } => unreachable!("handled in eval"),
            }
        }
        (v, dv)
    }

    /// The periodic image sum: the translates by `k * period` only, no mirror images.
    fn periodic_images(&self, x: f64, spread: f64, period: f64) -> (f64, f64) {
        let kmax = ((IMAGE_CUTOFF_SPREADS * spread + period) / period).ceil() as i64;
        let (mut v, mut dv) = (0.0, 0.0);
        let gauss = |s: f64| (-(s * s)).exp() / (spread * PI.sqrt());
        for k in -kmax..=kmax {
            let shift = k as f64 * period;
            match *self {
                Source1d::PeriodicInterval { lo, hi } => {
                    let (u, w) = ((x - lo - shift) / spread, (x - hi - shift) / spread);
                    v += 0.5 * erf_diff(u, w);
                    dv += gauss(u) - gauss(w);
                }
                Source1d::PeriodicPoint { at } => {
                    let s = (x - at - shift) / spread;
                    let g = gauss(s);
                    v += g;
                    dv += -2.0 * s / spread * g;
                }
                _ => unreachable!("periodic sources only"),
            }
        }
        (v, dv)
    }

    /// The periodic Fourier series: `q = 2 pi k / period`, each mode decaying as
    /// `exp(-q^2 tau)`; an interval's mode is `(sin q (hi - x) - sin q (lo - x)) / (pi k)`.
    fn periodic_series(&self, x: f64, tau: f64, period: f64) -> (f64, f64) {
        // exp(-q^2 tau) < 1e-18 once k > period sqrt(41.5) / (2 pi sqrt(tau)).
        let kmax = (period * 41.5f64.sqrt() / (2.0 * PI * tau.sqrt())).ceil() as usize + 1;
        let (mut v, mut dv) = match *self {
            Source1d::PeriodicInterval { lo, hi } => ((hi - lo) / period, 0.0),
            Source1d::PeriodicPoint { .. } => (1.0 / period, 0.0),
            _ => unreachable!("periodic sources only"),
        };
        for k in 1..=kmax {
            let q = 2.0 * PI * k as f64 / period;
            let decay = (-q * q * tau).exp();
            match *self {
                Source1d::PeriodicInterval { lo, hi } => {
                    let c = decay / (PI * k as f64);
                    v += c * ((q * (hi - x)).sin() - (q * (lo - x)).sin());
                    dv -= c * q * ((q * (hi - x)).cos() - (q * (lo - x)).cos());
                }
                Source1d::PeriodicPoint { at } => {
                    let c = 2.0 / period * decay;
                    v += c * (q * (x - at)).cos();
                    dv -= c * q * (q * (x - at)).sin();
                }
                _ => unreachable!("periodic sources only"),
            }
        }
        (v, dv)
    }

    fn cosine_series(&self, x: f64, tau: f64, extent: f64) -> (f64, f64) {
        // exp(-(k pi)^2 tau / W^2) < 1e-18 once k > W sqrt(41.5) / (pi sqrt(tau)).
        let kmax = (extent * 41.5f64.sqrt() / (PI * tau.sqrt())).ceil() as usize + 1;
        let (mut v, mut dv) = match *self {
            Source1d::Interval { lo, hi } => ((hi - lo) / extent, 0.0),
            Source1d::Point { .. } => (1.0 / extent, 0.0),
            _ => unreachable!("handled in eval"),
        };
        for k in 1..=kmax {
            let wave = k as f64 * PI / extent;
            let coefficient = match *self {
                Source1d::Interval { lo, hi } => {
                    2.0 / (k as f64 * PI) * ((wave * hi).sin() - (wave * lo).sin())
                }
                Source1d::Point { at } => 2.0 / extent * (wave * at).cos(),
                _ => unreachable!("handled in eval"),
            };
            let decay = (-wave * wave * tau).exp();
            v += coefficient * decay * (wave * x).cos();
            dv -= coefficient * decay * wave * (wave * x).sin();
        }
        (v, dv)
    }
}

/// The exact field of a rectangular silo: a product of one-dimensional solutions.
#[derive(Debug, Clone, PartialEq)]
pub struct ExactProfile {
    /// Floor data across the width.
    pub x: Source1d,
    /// Floor data through the thickness (`Uniform` in 2D or for a slot).
    pub y: Source1d,
    /// Silo width (d).
    pub width: f64,
    /// Silo thickness (d), the period of a periodic `y`; unused when `y` is `Uniform`.
    pub thickness: f64,
    /// Velocity scale: the speed on the orifice for interval sources, the flux for point sources.
    pub scale: f64,
}

impl ExactProfile {
    /// Downward speed `v` and its horizontal gradient `(dv/dx, dv/dy)` at `(x, y)` (d) after
    /// diffusion time `tau = int_0^z b dz'` (d^2).
    pub fn eval(&self, x: f64, y: f64, tau: f64) -> (f64, [f64; 2]) {
        let (vx, dvx) = self.x.eval(x, tau, self.width);
        let (vy, dvy) = self.y.eval(y, tau, self.thickness);
        (
            self.scale * vx * vy,
            [self.scale * dvx * vy, self.scale * vx * dvy],
        )
    }

    /// The downward speed at every point `(xs[i], ys[j])` (d) after diffusion time `tau`
    /// (d^2), `i` fastest (the grids' order), as the outer product of the two 1D factors:
    /// `xs.len() + ys.len()` evaluations of the image sums or series instead of one product
    /// per point (in 3D the start data of a 1000^2 grid cost more than its march). The same
    /// values as [`ExactProfile::eval`], bit for bit (the same products in the same order).
    pub fn on_grid(&self, xs: &[f64], ys: &[f64], tau: f64) -> Vec<f64> {
        let fx: Vec<f64> = xs
            .iter()
            .map(|&x| self.scale * self.x.eval(x, tau, self.width).0)
            .collect();
        let mut v = Vec::with_capacity(xs.len() * ys.len());
        for &y in ys {
            let fy = self.y.eval(y, tau, self.thickness).0;
            v.extend(fx.iter().map(|&f| f * fy));
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn images_and_series_agree_where_both_converge() {
        let slot = Source1d::Interval { lo: 17.0, hi: 23.0 };
        for &x in &[0.0, 3.3, 19.0, 20.0, 39.9] {
            for &tau in &[30.0f64, 200.0, 400.0] {
                let spread = (4.0 * tau).sqrt();
                let (a, da) = slot.images(x, spread, 40.0);
                let (b, db) = slot.cosine_series(x, tau, 40.0);
                assert_relative_eq!(a, b, epsilon = 1e-14, max_relative = 1e-13);
                assert_relative_eq!(da, db, epsilon = 1e-14, max_relative = 1e-12);
            }
        }
    }

    #[test]
    fn point_source_images_and_series_agree() {
        let point = Source1d::Point { at: 12.0 };
        for &x in &[0.0, 10.0, 12.0, 30.0] {
            let tau = 150.0f64;
            let (a, da) = point.images(x, (4.0 * tau).sqrt(), 40.0);
            let (b, db) = point.cosine_series(x, tau, 40.0);
            assert_relative_eq!(a, b, max_relative = 1e-13);
            assert_relative_eq!(da, db, epsilon = 1e-15, max_relative = 1e-11);
        }
    }

    #[test]
    fn flux_is_conserved_at_every_height() {
        // Integral over the width by the midpoint rule on a fine grid of a smooth periodic
        // (even) function converges spectrally, so 1e-12 is a fair bound.
        let slot = Source1d::Interval { lo: 2.0, hi: 8.0 };
        for &tau in &[0.5, 5.0, 50.0, 5000.0] {
            let n = 4000;
            let dx = 40.0 / n as f64;
            let total: f64 = (0..n)
                .map(|i| slot.eval((i as f64 + 0.5) * dx, tau, 40.0).0 * dx)
                .sum();
            assert_relative_eq!(total, 6.0, max_relative = 1e-10);
        }
    }

    #[test]
    fn periodic_images_and_series_agree_and_conserve() {
        // Both forms of the heat kernel on a circle of circumference 4 (the DEM slab), for
        // an interval crossing no seam and a point, at spreads on both sides of the switch.
        let period = 4.0;
        for source in [
            Source1d::PeriodicInterval { lo: 0.7, hi: 2.2 },
            Source1d::PeriodicPoint { at: 3.1 },
        ] {
            for &tau in &[0.3f64, 1.0, 4.0, 40.0] {
                let spread = (4.0 * tau).sqrt();
                for &x in &[0.0, 0.7, 1.3, 3.9, -0.5, 5.2] {
                    let (a, da) = source.periodic_images(x, spread, period);
                    let (b, db) = source.periodic_series(x, tau, period);
                    assert_relative_eq!(a, b, epsilon = 1e-14, max_relative = 1e-13);
                    assert_relative_eq!(da, db, epsilon = 1e-13, max_relative = 1e-11);
                    // Periodic in x.
                    let (c, _) = source.eval(x + period, tau, period);
                    assert_relative_eq!(c, source.eval(x, tau, period).0, epsilon = 1e-14);
                }
                // The flux per period is the interval's length (or 1), by the midpoint rule,
                // spectrally accurate for a smooth periodic function.
                let n = 2000;
                let h = period / n as f64;
                let total: f64 = (0..n)
                    .map(|i| source.eval((i as f64 + 0.5) * h, tau, period).0 * h)
                    .sum();
                let want = match source {
                    Source1d::PeriodicInterval { lo, hi } => hi - lo,
                    _ => 1.0,
                };
                assert_relative_eq!(total, want, max_relative = 1e-12);
            }
        }
        // The whole period open is the slot: v = 1 everywhere, flat.
        let whole = Source1d::PeriodicInterval {
            lo: 0.0,
            hi: period,
        };
        for &tau in &[0.01, 0.5, 30.0] {
            for &x in &[0.0, 1.1, 3.99] {
                let (v, dv) = whole.eval(x, tau, period);
                assert_relative_eq!(v, 1.0, max_relative = 1e-14);
                assert!(dv.abs() < 1e-13, "{dv}");
            }
        }
    }

    #[test]
    fn the_outer_product_is_the_pointwise_product_bit_for_bit() {
        let interval = Source1d::Interval { lo: 17.0, hi: 23.0 };
        let profile = ExactProfile {
            x: interval,
            y: Source1d::Interval { lo: 3.0, hi: 9.0 },
            width: 40.0,
            thickness: 12.0,
            scale: 1.7,
        };
        let xs: Vec<f64> = (0..37).map(|i| (i as f64 + 0.5) * 40.0 / 37.0).collect();
        let ys: Vec<f64> = (0..11).map(|j| (j as f64 + 0.5) * 12.0 / 11.0).collect();
        for tau in [0.3, 13.0, 400.0] {
            let v = profile.on_grid(&xs, &ys, tau);
            for (j, &y) in ys.iter().enumerate() {
                for (i, &x) in xs.iter().enumerate() {
                    assert_eq!(
                        v[j * xs.len() + i].to_bits(),
                        profile.eval(x, y, tau).0.to_bits()
                    );
                }
            }
        }
    }

    #[test]
    fn derivative_matches_finite_difference() {
        let slot = Source1d::Interval { lo: 17.0, hi: 23.0 };
        let (tau, x, h) = (13.0, 21.7, 1e-5);
        let (_, dv) = slot.eval(x, tau, 40.0);
        let fd = (slot.eval(x + h, tau, 40.0).0 - slot.eval(x - h, tau, 40.0).0) / (2.0 * h);
        assert_relative_eq!(dv, fd, max_relative = 1e-8);
    }
}
