//! The steady fields the CKM provides ([`SteadyField`] implementations): the exact solution
//! ([`ExactField`]) and one interpolated from finite-difference levels ([`GridField`]).

use super::blaw::BLaw;
use super::config::{CkmConfig, CkmSource};
use super::exact::{ExactProfile, Source1d};
use super::fd::Grid;
use crate::model::{FieldSample, SteadyField};
use crate::silo::{Orifice, Silo};
use nalgebra::Point3;

/// The exact field on a silo, with `b(z)`.
#[derive(Debug, Clone)]
pub struct ExactField {
    /// The product solution in `tau = int b dz` (velocity scale 1 on the orifice).
    profile: ExactProfile,
    /// The kinematic parameter `b(z)` (d), to map heights to `tau`.
    b: BLaw,
    /// The silo, for the orifice at the floor.
    silo: Silo,
    /// Diffusion time (d^2) the flow has at the floor: a sunken source's `b(0) * depth`.
    tau_at_floor: f64,
    /// The source's extent `(lo, hi)` across x (d) where it is not the orifice's own.
    source_x: Option<(f64, f64)>,
}

impl ExactField {
    /// The field of `profile` with `b(z)` on `silo`, the source at the floor.
    pub(super) fn new(profile: ExactProfile, b: BLaw, silo: Silo) -> Self {
        Self {
            profile,
            b,
            silo,
            tau_at_floor: 0.0,
            source_x: None,
        }
    }

    /// The exact field of the CKM configured by `cfg` on `silo` (its source's width and
    /// depth included), or `None` where no exact solution exists (a disc orifice).
    pub(super) fn of_config(cfg: &CkmConfig, silo: &Silo) -> Option<Self> {
        let (profile, source_x) = source_profile(cfg, silo)?;
        Some(Self {
            tau_at_floor: cfg.tau(0.0),
            source_x,
            ..Self::new(profile, cfg.b.clone(), silo.clone())
        })
    }

    /// The exact field of `silo` with constant `b` (d), the orifice as its source; `None` where
    /// no exact solution exists (a disc orifice).
    pub fn of_silo(silo: &Silo, b: f64) -> Option<Self> {
        let profile = exact_profile(silo, CkmSource::Orifice)?;
        Some(Self::new(profile, BLaw::Constant(b), silo.clone()))
    }

    /// The underlying product solution.
    pub fn profile(&self) -> &ExactProfile {
        &self.profile
    }
}

impl SteadyField for ExactField {
    fn sample(&self, p: Point3<f64>) -> FieldSample {
        let tau = self.b.tau(p.z.max(0.0)) + self.tau_at_floor;
        if tau <= 0.0 {
            let open = match self.source_x {
                Some((lo, hi)) => {
                    (lo..=hi).contains(&p.x)
                        && self
                            .silo
                            .orifice_contains(self.silo.orifice().center().0, p.y)
                }
                None => self.silo.orifice_contains(p.x, p.y),
            };
            return FieldSample {
                down: if open { self.profile.scale } else { 0.0 },
                horizontal: [0.0; 2],
            };
        }
        let (down, grad) = self.profile.eval(p.x, p.y, tau);
        let b = self.b.at(p.z);
        FieldSample {
            down,
            horizontal: [b * grad[0], b * grad[1]],
        }
    }
}

/// The exact solution for the CKM of `cfg` on `silo`, with the source's width across x where
/// it is not the orifice's (returned as `(lo, hi)` in d), or `None` where none exists.
pub(super) fn source_profile(
    cfg: &CkmConfig,
    silo: &Silo,
) -> Option<(ExactProfile, Option<(f64, f64)>)> {
    let mut profile = exact_profile(silo, cfg.source)?;
    let Some(width) = cfg.source_width else {
        return Some((profile, None));
    };
    let cx = silo.orifice().center().0;
    let (lo, hi) = (cx - width / 2.0, cx + width / 2.0);
    profile.x = Source1d::Interval { lo, hi };
    Some((profile, Some((lo, hi))))
}

/// The exact solution for `source` on `silo`, or `None` where none exists (disc orifice).
/// The velocity scale is 1 on the orifice (point sources: unit flux).
pub fn exact_profile(silo: &Silo, source: CkmSource) -> Option<ExactProfile> {
    let thickness = silo.thickness().unwrap_or(1.0);
    let (cx, cy) = silo.orifice().center();
    let (x, mut y) = match (source, silo.orifice()) {
        (CkmSource::Point, _) => (
            Source1d::Point { at: cx },
            if silo.is_3d() {
                Source1d::Point { at: cy }
            } else {
                Source1d::Uniform
            },
        ),
        (CkmSource::Orifice, Orifice::Slot { half_width, .. }) => (
            Source1d::Interval {
                lo: cx - half_width,
                hi: cx + half_width,
            },
            Source1d::Uniform,
        ),
        (CkmSource::Orifice, Orifice::Rect { half_x, half_y, .. }) => (
            Source1d::Interval {
                lo: cx - half_x,
                hi: cx + half_x,
            },
            Source1d::Interval {
                lo: cy - half_y,
                hi: cy + half_y,
            },
        ),
        (CkmSource::Orifice, Orifice::Disc { .. }) => return None,
    };
    if silo.periodic_y() {
        // Periodic images in y (the translates by k T) instead of the walls' mirror images.
        y = match y {
            Source1d::Interval { lo, hi } => Source1d::PeriodicInterval { lo, hi },
            Source1d::Point { at } => Source1d::PeriodicPoint { at },
            other => other,
        };
    }
    Some(ExactProfile {
        x,
        y,
        width: silo.width(),
        thickness,
        scale: 1.0,
    })
}

/// A field known on grid levels: Catmull-Rom (C1) across, linear between levels in z; below
/// the first level and above the last it takes the nearest level.
#[derive(Debug, Clone)]
pub struct GridField {
    // `pub(super)` for the solver (`solve.rs`), which builds the levels and compares grids.
    /// The grid the levels are on.
    pub(super) grid: Grid,
    /// Heights (d) of the stored levels, increasing.
    pub(super) levels: Vec<f64>,
    /// The downward velocity at each level's cells, `data[k][j * nx + i]`.
    pub(super) data: Vec<Vec<f64>>,
    /// The kinematic parameter `b(z)` (d), for the horizontal velocity `b grad v`.
    pub(super) b: BLaw,
    /// Whether `y` is periodic (the grid's rows wrap instead of mirroring at the walls).
    pub(super) periodic_y: bool,
}

/// Catmull-Rom weights and their derivatives at `t` in `[0, 1)`.
pub(super) fn catmull_rom(t: f64) -> ([f64; 4], [f64; 4]) {
    let (t2, t3) = (t * t, t * t * t);
    (
        [
            0.5 * (-t + 2.0 * t2 - t3),
            0.5 * (2.0 - 5.0 * t2 + 3.0 * t3),
            0.5 * (t + 4.0 * t2 - 3.0 * t3),
            0.5 * (-t2 + t3),
        ],
        [
            0.5 * (-1.0 + 4.0 * t - 3.0 * t2),
            0.5 * (-10.0 * t + 9.0 * t2),
            0.5 * (1.0 + 8.0 * t - 9.0 * t2),
            0.5 * (-2.0 * t + 3.0 * t2),
        ],
    )
}

/// Cell indices `i-1..=i+2` around coordinate `x` on `n` cells of size `h`, mirrored at the
/// walls (the no-flux ghost cells), and the fraction `t` between cells `i` and `i+1`.
fn stencil(x: f64, h: f64, n: usize) -> ([usize; 4], f64) {
    let s = (x / h - 0.5).clamp(-0.5, n as f64 - 0.5);
    let i = s.floor();
    let t = s - i;
    let mirror = |k: i64| -> usize {
        let n = n as i64;
        let k = if k < 0 { -k - 1 } else { k };
        (if k >= n { 2 * n - 1 - k } else { k }).clamp(0, n - 1) as usize
    };
    let i = i as i64;
    ([mirror(i - 1), mirror(i), mirror(i + 1), mirror(i + 2)], t)
}

/// [`stencil`] on a periodic axis: `x` (d) taken modulo the period `n h`, the indices wrapped.
fn periodic_stencil(x: f64, h: f64, n: usize) -> ([usize; 4], f64) {
    let s = (x / h - 0.5).rem_euclid(n as f64);
    let i = s.floor();
    let t = s - i;
    let wrap = |k: i64| k.rem_euclid(n as i64) as usize;
    let i = i as i64;
    ([wrap(i - 1), wrap(i), wrap(i + 1), wrap(i + 2)], t)
}

impl GridField {
    /// The value and horizontal gradient at `(x, y)` (d) of one level's `data`.
    fn level_sample(&self, data: &[f64], x: f64, y: f64) -> (f64, [f64; 2]) {
        let g = self.grid;
        let (ix, tx) = stencil(x, g.dx, g.nx);
        let (wx, dwx) = catmull_rom(tx);
        if !g.is_3d() {
            let (mut v, mut dv) = (0.0, 0.0);
            for k in 0..4 {
                v += wx[k] * data[ix[k]];
                dv += dwx[k] * data[ix[k]];
            }
            return (v, [dv / g.dx, 0.0]);
        }
        let (iy, ty) = if self.periodic_y {
            periodic_stencil(y, g.dy, g.ny)
        } else {
            stencil(y, g.dy, g.ny)
        };
        let (wy, dwy) = catmull_rom(ty);
        let (mut v, mut dvx, mut dvy) = (0.0, 0.0, 0.0);
        for a in 0..4 {
            for c in 0..4 {
                let value = data[iy[a] * g.nx + ix[c]];
                v += wy[a] * wx[c] * value;
                dvx += wy[a] * dwx[c] * value;
                dvy += dwy[a] * wx[c] * value;
            }
        }
        (v, [dvx / g.dx, dvy / g.dy])
    }

    /// The grid.
    pub fn grid(&self) -> Grid {
        self.grid
    }
    /// The stored level heights (d) and data.
    pub fn levels(&self) -> (&[f64], &[Vec<f64>]) {
        (&self.levels, &self.data)
    }
}

impl SteadyField for GridField {
    fn sample(&self, p: Point3<f64>) -> FieldSample {
        let k = self.levels.partition_point(|&z| z <= p.z);
        let (down, grad) = if k == 0 || k == self.levels.len() {
            let k = k.min(self.levels.len() - 1);
            self.level_sample(&self.data[k], p.x, p.y)
        } else {
            let t = (p.z - self.levels[k - 1]) / (self.levels[k] - self.levels[k - 1]);
            let (v0, g0) = self.level_sample(&self.data[k - 1], p.x, p.y);
            let (v1, g1) = self.level_sample(&self.data[k], p.x, p.y);
            let mix = |a: f64, b: f64| a + t * (b - a);
            (mix(v0, v1), [mix(g0[0], g1[0]), mix(g0[1], g1[1])])
        };
        let b = self.b.at(p.z);
        FieldSample {
            down,
            horizontal: [b * grad[0], b * grad[1]],
        }
    }
}
