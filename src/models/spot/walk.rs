//! Spot random walks: the horizontal part of each step (the rise `dz` is constant).
//!
//! Calibrations follow the corrected formulas (not the thesis's): BN `sigma^2 = 2 b dz`; CD
//! `rho = sqrt(12 b dz)` since `<R^2> = rho^2 / 3` for `R ~ U(0, rho)` (the thesis's
//! `rho = sqrt(4 b dz)` gives b/3); CBN, an AR(1) per axis with correlation `gamma`, has the
//! long-run `b = sigma^2 (1 + gamma) / (2 dz (1 - gamma))`, so calibrating the step variance to
//! `2 b dz` (the thesis) gives `b (1 + gamma) / (1 - gamma)`, 3b at `gamma = 0.5`. The same
//! `sigma` and `rho` serve 2D (one horizontal axis) and 3D.

use crate::rng::SimRng;
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::PI;

/// The kind of walk, with its own parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WalkKind {
    /// Bivariate normal: independent `N(0, sigma^2)` per axis.
    Bn,
    /// Conical: `R ~ U(0, rho)`, angle uniform.
    Cd,
    /// Correlated bivariate normal: `h_t = gamma h_(t-1) + sqrt(1 - gamma^2) sigma xi`.
    Cbn {
        /// Step-to-step correlation in `[0, 1)`.
        gamma: f64,
    },
    /// Rycroft et al. 2010: `(+-dx, +-dy)` with equal probabilities.
    Discrete {
        /// Step across x (d).
        dx: f64,
        /// Step across y (d).
        dy: f64,
    },
}

/// How a walk's scale is fixed from the target `b`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Calibration {
    /// The long-run diffusion length equals `b` (default).
    LongRun,
    /// The step variance is `2 b dz`, as the thesis did (CBN spreads faster than `b`).
    StepVariance,
    /// The thesis's CD radius `rho = sqrt(4 b dz)` (gives b/3), kept to reproduce it.
    Thesis,
}

/// A calibrated walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walk {
    /// Kind and shape parameters.
    pub kind: WalkKind,
    /// Per-axis step standard deviation (d), BN and CBN.
    pub sigma: f64,
    /// Cone radius (d), CD.
    pub rho: f64,
    /// Rise per step (d).
    pub dz: f64,
    /// Horizontal axes the walk moves in: 1 (2D) or 2.
    pub axes: usize,
}

impl Walk {
    /// Rycroft et al. 2010's discrete walk: `(+-0.676, +-0.676, 0.1)` d, in 3D.
    pub fn rycroft_2010() -> Self {
        Self::calibrated(
            WalkKind::Discrete {
                dx: 0.676,
                dy: 0.676,
            },
            1.0,
            0.1,
            Calibration::LongRun,
            2,
        )
    }

    /// A walk of `kind` with rise `dz` (d) calibrated to `b` (d) by `calibration`, moving in
    /// `axes` horizontal axes. The discrete walk carries its own scale and ignores `b`.
    pub fn calibrated(
        kind: WalkKind,
        b: f64,
        dz: f64,
        calibration: Calibration,
        axes: usize,
    ) -> Self {
        let step_variance = 2.0 * b * dz;
        let sigma = match (kind, calibration) {
            (WalkKind::Cbn { gamma }, Calibration::LongRun) => {
                (step_variance * (1.0 - gamma) / (1.0 + gamma)).sqrt()
            }
            _ => step_variance.sqrt(),
        };
        let rho = match calibration {
            Calibration::Thesis => (4.0 * b * dz).sqrt(),
            _ => (12.0 * b * dz).sqrt(),
        };
        Self {
            kind,
            sigma,
            rho,
            dz,
            axes,
        }
    }

    /// The long-run diffusion length (d) this walk actually has, per axis.
    pub fn b_long_run(&self) -> f64 {
        let per_axis_variance = match self.kind {
            WalkKind::Bn => self.sigma * self.sigma,
            WalkKind::Cbn { gamma } => self.sigma * self.sigma * (1.0 + gamma) / (1.0 - gamma),
            // In 2D a cone projected on x has <x^2> = rho^2 / 6; in 3D <|h|^2> / 2 is the same.
            WalkKind::Cd => self.rho * self.rho / 6.0,
            WalkKind::Discrete { dx, .. } => dx * dx,
        };
        per_axis_variance / (2.0 * self.dz)
    }

    /// The first horizontal step (d), from the stationary law.
    pub fn first(&self, rng: &mut SimRng) -> [f64; 2] {
        match self.kind {
            WalkKind::Cbn { .. } => self.gaussian(rng, self.sigma),
            _ => self.next([0.0; 2], rng),
        }
    }

    /// The next horizontal step (d) after `previous`.
    #[inline]
    pub fn next(&self, previous: [f64; 2], rng: &mut SimRng) -> [f64; 2] {
        match self.kind {
            WalkKind::Bn => self.gaussian(rng, self.sigma),
            WalkKind::Cbn { gamma } => {
                let xi = self.gaussian(rng, self.sigma * (1.0 - gamma * gamma).sqrt());
                [gamma * previous[0] + xi[0], gamma * previous[1] + xi[1]]
            }
            WalkKind::Cd => {
                let r = self.rho * rng.random::<f64>();
                let theta = 2.0 * PI * rng.random::<f64>();
                if self.axes == 1 {
                    [r * theta.cos(), 0.0]
                } else {
                    [r * theta.cos(), r * theta.sin()]
                }
            }
            WalkKind::Discrete { dx, dy } => {
                let sx = if rng.random::<bool>() { dx } else { -dx };
                let sy = if self.axes == 2 && rng.random::<bool>() {
                    dy
                } else if self.axes == 2 {
                    -dy
                } else {
                    0.0
                };
                [sx, sy]
            }
        }
    }

    fn gaussian(&self, rng: &mut SimRng, scale: f64) -> [f64; 2] {
        let x: f64 = StandardNormal.sample(rng);
        let y: f64 = if self.axes == 2 {
            StandardNormal.sample(rng)
        } else {
            0.0
        };
        [scale * x, scale * y]
    }
}
