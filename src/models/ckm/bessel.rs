//! The exact CKM in a round silo with vertical walls (a cylinder of radius `R`) draining
//! through a disc of radius `a` on its axis: the Fourier-Bessel series
//!
//! `v(r, tau) = a^2 / R^2 + sum_k c_k J0(l_k r / R) exp(-l_k^2 tau / R^2)`,
//! `c_k = 2 a J1(l_k a / R) / (R l_k J0(l_k)^2)`,
//!
//! where `l_k` are the positive zeros of `J1` (so `dv/dr = 0` at the wall: no flux) and `tau
//! = int b dz` (d^2). The coefficients are the uniform speed 1 on the disc projected on the
//! `J0` modes, orthogonal with weight `r` (`int_0^R J0(l r / R)^2 r dr = R^2 J0(l)^2 / 2`);
//! the constant mode keeps the discharge `pi a^2`. The series is summed until the next
//! term's exponential factor falls below `1e-17`, so it is exact to rounding wherever `tau`
//! is not tiny (about `R / sqrt(tau)` terms).

use super::blaw::BLaw;
use crate::model::{FieldSample, SteadyField};
use crate::silo::{Orifice, Section, Silo};
use nalgebra::Point3;

/// The first `count` positive zeros of `J1`, by Newton's method from McMahon's expansion.
pub fn j1_zeros(count: usize) -> Vec<f64> {
    (1..=count)
        .map(|k| {
            let beta = (k as f64 + 0.25) * std::f64::consts::PI;
            let mut x = beta - 3.0 / (8.0 * beta) + 3.0 / (128.0 * beta.powi(3));
            for _ in 0..50 {
                // J1' = J0 - J1 / x.
                let (j0, j1) = (libm::j0(x), libm::j1(x));
                let step = j1 / (j0 - j1 / x);
                x -= step;
                if step.abs() < 1e-15 * x {
                    break;
                }
            }
            x
        })
        .collect()
}

/// The series of a disc of radius `a` (d) on the axis of a cylinder of radius `r_wall` (d).
#[derive(Debug, Clone)]
pub struct CylinderSeries {
    /// The cylinder's radius (d).
    r_wall: f64,
    /// The mean speed over the cross-section, `a^2 / R^2`.
    mean: f64,
    /// The zeros `l_k` of `J1` and the coefficients `c_k`.
    modes: Vec<(f64, f64)>,
}

/// Terms of the series kept: enough for `tau` down to about `R^2 / 10^6` (d^2).
const MODES: usize = 4000;

impl CylinderSeries {
    /// The series for a disc of radius `a` (d) in a cylinder of radius `r_wall` (d).
    pub fn new(a: f64, r_wall: f64) -> Self {
        let modes = j1_zeros(MODES)
            .into_iter()
            .map(|l| {
                let j0 = libm::j0(l);
                (
                    l,
                    2.0 * a * libm::j1(l * a / r_wall) / (r_wall * l * j0 * j0),
                )
            })
            .collect();
        Self {
            r_wall,
            mean: (a / r_wall).powi(2),
            modes,
        }
    }

    /// `(v, dv/dr)` at radius `r` (d) and diffusion time `tau > 0` (d^2).
    pub fn eval(&self, r: f64, tau: f64) -> (f64, f64) {
        let (mut v, mut dv) = (self.mean, 0.0);
        let scale = tau / (self.r_wall * self.r_wall);
        for &(l, c) in &self.modes {
            let decay = (-l * l * scale).exp();
            if decay < 1e-17 {
                break;
            }
            let x = l * r / self.r_wall;
            v += c * libm::j0(x) * decay;
            dv -= c * l / self.r_wall * libm::j1(x) * decay;
        }
        (v, dv)
    }
}

/// The exact field of a cylinder silo with `b(z)`, the orifice a disc on its axis.
#[derive(Debug, Clone)]
pub struct CylinderField {
    series: CylinderSeries,
    b: BLaw,
    /// The axis `(x, y)` (d) and the orifice's radius (d).
    axis: (f64, f64),
    orifice_radius: f64,
    r_wall: f64,
}

impl CylinderField {
    /// The exact field of `silo` with `b(z)`, or `None` unless the silo is a cylinder (round
    /// and prismatic) draining through a disc on its axis.
    pub fn of_silo(silo: &Silo, b: BLaw) -> Option<Self> {
        let Section::Disc { cx, cy, radius, .. } = silo.section(0.0) else {
            return None;
        };
        let Orifice::Disc {
            center_x,
            center_y,
            radius: a,
        } = silo.orifice()
        else {
            return None;
        };
        let on_axis = (center_x - cx).hypot(center_y - cy) <= 1e-9 * radius;
        if !(silo.is_prismatic() && on_axis) {
            return None;
        }
        Some(Self {
            series: CylinderSeries::new(a, radius),
            b,
            axis: (cx, cy),
            orifice_radius: a,
            r_wall: radius,
        })
    }
}

impl SteadyField for CylinderField {
    fn sample(&self, p: Point3<f64>) -> FieldSample {
        let (dx, dy) = (p.x - self.axis.0, p.y - self.axis.1);
        let r = dx.hypot(dy);
        let tau = self.b.tau(p.z.max(0.0));
        if r > self.r_wall || tau <= 0.0 {
            let open = r < self.orifice_radius && r <= self.r_wall;
            return FieldSample {
                down: if open { 1.0 } else { 0.0 },
                horizontal: [0.0; 2],
            };
        }
        let (v, dv) = self.series.eval(r, tau);
        let u = self.b.at(p.z) * dv;
        let away = if r > 0.0 { [dx / r, dy / r] } else { [0.0; 2] };
        FieldSample {
            down: v,
            horizontal: [u * away[0], u * away[1]],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeros_of_j1_are_zeros_and_in_order() {
        let z = j1_zeros(200);
        // The tabulated first three (Abramowitz and Stegun table 9.5).
        for (got, want) in z.iter().zip([
            3.831_705_970_207_512,
            7.015_586_669_815_619,
            10.173_468_135_062_722,
        ]) {
            assert!((got - want).abs() < 1e-12, "{got} against {want}");
        }
        for w in z.windows(2) {
            assert!(libm::j1(w[0]).abs() < 1e-13 && w[1] - w[0] > 3.0 && w[1] - w[0] < 3.3);
        }
    }

    #[test]
    fn the_series_keeps_the_discharge_and_starts_from_the_disc() {
        let s = CylinderSeries::new(2.0, 10.0);
        // The discharge 2 pi int v r dr = pi a^2 at any height (Gauss-Legendre on 200 panels).
        let (nodes, weights) = (
            [-0.774_596_669_241_483_4, 0.0, 0.774_596_669_241_483_4],
            [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0],
        );
        for tau in [0.05, 1.0, 30.0] {
            let panels = 400;
            let h = 10.0 / panels as f64;
            let mut q = 0.0;
            for p in 0..panels {
                for (x, w) in nodes.iter().zip(weights) {
                    let r = (p as f64 + 0.5 + 0.5 * x) * h;
                    q += 0.5 * h * w * 2.0 * std::f64::consts::PI * r * s.eval(r, tau).0;
                }
            }
            let want = std::f64::consts::PI * 4.0;
            assert!(
                ((q - want) / want).abs() < 1e-6,
                "tau {tau}: {q} against {want}"
            );
        }
        // Close to the floor the disc's own speed: 1 inside, 0 outside, 1/2 on its edge.
        let tau = 1e-3;
        assert!((s.eval(1.0, tau).0 - 1.0).abs() < 1e-6);
        assert!(s.eval(4.0, tau).0.abs() < 1e-6);
        assert!((s.eval(2.0, tau).0 - 0.5).abs() < 0.02);
        // Far from the wall (8 d, four diffusion lengths at tau = 1), the unbounded plane's
        // speed on the axis, 1 - exp(-a^2 / (4 tau)); the wall's image adds about
        // exp(-(2R - a)^2 / (4 tau)) ~ 1e-35.
        let want = 1.0 - (-1.0f64).exp();
        assert!(
            (s.eval(0.0, 1.0).0 - want).abs() < 1e-12,
            "{}",
            s.eval(0.0, 1.0).0
        );
    }
}
