//! The continuum kinematic model (Nedderman and Tuzun 1979): `dv/dz = b lap_h v`.
//!
//! Solved once, in `setup`, either exactly ([`exact`]) where the orifice is a slot or rectangle
//! (any `b(z)`), or by finite differences ([`fd`]) otherwise or on request. `step` then advects
//! tracers through the steady field ([`tracer`]) for the time in which one step's volume drains.

pub mod blaw;
pub mod exact;
pub mod fd;
pub mod settings;
pub mod tracer;

use crate::error::{Error, InvalidField, Result};
use crate::model::{
    FieldSample, Model, Needs, Request, SteadyField, StepInfo, Tracer, View, WorkCounters,
};
use crate::rng::SimRng;
use crate::silo::{Orifice, Silo};
use blaw::BLaw;
use exact::{ExactProfile, Source1d};
use fd::{FdMethod, Grid, Marcher};
use nalgebra::Point3;
use std::f64::consts::PI;

/// How the field is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CkmMethod {
    /// Exact where it applies, else the cheapest finite-difference run that meets the tolerance.
    Auto,
    /// The exact solution; an error where it does not apply (disc orifice).
    Exact,
    /// A finite-difference method on a given grid.
    Fd(FdMethod),
}

impl CkmMethod {
    /// Parses the scene's `method` string.
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "auto" => CkmMethod::Auto,
            "exact" => CkmMethod::Exact,
            "explicit" => CkmMethod::Fd(FdMethod::Explicit),
            "backward-euler" => CkmMethod::Fd(FdMethod::BackwardEuler),
            "crank-nicolson" => CkmMethod::Fd(FdMethod::CrankNicolson),
            "adi" => CkmMethod::Fd(FdMethod::Adi),
            _ => return None,
        })
    }
}

/// What feeds the flow at the floor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CkmSource {
    /// The silo's orifice with uniform speed on it.
    Orifice,
    /// A point source at the orifice centre (the idealisation with parabolic streamlines).
    Point,
}

/// Everything a CKM model needs besides the silo.
#[derive(Debug, Clone, PartialEq)]
pub struct CkmConfig {
    /// Name in the scene.
    pub name: String,
    /// Field path for error messages, e.g. `model[0]`.
    pub field_path: String,
    /// The kinematic parameter `b(z)` (d).
    pub b: BLaw,
    /// Solution method.
    pub method: CkmMethod,
    /// Floor data.
    pub source: CkmSource,
    /// Cells across the width (finite differences); `None` picks a default.
    pub cells_x: Option<usize>,
    /// Cells through the thickness (3D finite differences); `None` picks a default.
    pub cells_y: Option<usize>,
    /// Largest z-step (d); `None` picks a default.
    pub dz: Option<f64>,
    /// Target relative L2 error of `auto` finite differences.
    pub tolerance: f64,
    /// Initial Crank-Nicolson / ADI steps replaced by two backward-Euler half-steps each.
    pub rannacher_steps: usize,
    /// Height (d) from which finite differences start from the exact solution (0: the floor).
    pub start_height: f64,
    /// Solid fraction of the packing (dimensionless), to turn flux into drained particle volumes.
    pub packing_fraction: f64,
    /// Drained volume per step (particle volumes).
    pub drain_per_step: f64,
}

/// Length tolerance (d) of tracer and streamline integration per step.
pub const TRACER_TOLERANCE: f64 = 1e-10;

/// The exact field on a silo, with `b(z)`.
#[derive(Debug, Clone)]
pub struct ExactField {
    profile: ExactProfile,
    b: BLaw,
    silo: Silo,
}

impl ExactField {
    /// The underlying product solution.
    pub fn profile(&self) -> &ExactProfile {
        &self.profile
    }
}

impl SteadyField for ExactField {
    fn sample(&self, p: Point3<f64>) -> FieldSample {
        let tau = self.b.tau(p.z.max(0.0));
        if tau <= 0.0 {
            let open = self.silo.orifice_contains(p.x, p.y);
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

/// The exact solution for `source` on `silo`, or `None` where none exists (disc orifice).
/// The velocity scale is 1 on the orifice (point sources: unit flux).
pub fn exact_profile(silo: &Silo, source: CkmSource) -> Option<ExactProfile> {
    let thickness = silo.thickness().unwrap_or(1.0);
    let (cx, cy) = silo.orifice().center();
    let (x, y) = match (source, silo.orifice()) {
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
    grid: Grid,
    levels: Vec<f64>,
    data: Vec<Vec<f64>>,
    b: BLaw,
}

/// Catmull-Rom weights and their derivatives at `t` in `[0, 1)`.
fn catmull_rom(t: f64) -> ([f64; 4], [f64; 4]) {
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

impl GridField {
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
        let (iy, ty) = stencil(y, g.dy, g.ny);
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

/// Cell averages of the orifice's indicator: exact overlaps for slots and rectangles, 16 x 16
/// sub-samples per cell for a disc.
pub fn orifice_cell_averages(silo: &Silo, grid: Grid) -> Vec<f64> {
    let overlap = |lo: f64, hi: f64, a: f64, b: f64| ((hi.min(b) - lo.max(a)) / (b - a)).max(0.0);
    let (cx, cy) = silo.orifice().center();
    let mut v = vec![0.0; grid.len()];
    for j in 0..grid.ny {
        let (y0, y1) = (j as f64 * grid.dy, (j + 1) as f64 * grid.dy);
        for i in 0..grid.nx {
            let (x0, x1) = (i as f64 * grid.dx, (i + 1) as f64 * grid.dx);
            v[j * grid.nx + i] = match silo.orifice() {
                Orifice::Slot { half_width, .. } => {
                    overlap(cx - half_width, cx + half_width, x0, x1)
                }
                Orifice::Rect { half_x, half_y, .. } => {
                    overlap(cx - half_x, cx + half_x, x0, x1)
                        * overlap(cy - half_y, cy + half_y, y0, y1)
                }
                Orifice::Disc { .. } => {
                    const SUB: usize = 16;
                    let mut inside = 0;
                    for a in 0..SUB {
                        for c in 0..SUB {
                            let x = x0 + (c as f64 + 0.5) / SUB as f64 * grid.dx;
                            let y = y0 + (a as f64 + 0.5) / SUB as f64 * grid.dy;
                            inside += silo.orifice_contains(x, y) as usize;
                        }
                    }
                    inside as f64 / (SUB * SUB) as f64
                }
            };
        }
    }
    v
}

/// The kinematic model on one silo.
pub struct CkmModel {
    config: CkmConfig,
    silo: Option<Silo>,
    field: Option<Box<dyn SteadyField>>,
    /// Description of how the field was computed, for manifests.
    solution: String,
    tracers: Vec<Tracer>,
    /// Drained particle volumes per unit model time.
    drain_rate: f64,
    /// Tracers are advected every this many steps (and at the end).
    tracer_every: u64,
    /// Model time not yet applied to the tracers.
    pending_time: f64,
    drained: f64,
    work: WorkCounters,
}

impl CkmModel {
    /// A model with `config`; nothing is computed before `setup`.
    pub fn new(config: CkmConfig) -> Self {
        Self {
            config,
            silo: None,
            field: None,
            solution: String::new(),
            tracers: Vec::new(),
            drain_rate: 1.0,
            tracer_every: 1,
            pending_time: 0.0,
            drained: 0.0,
            work: WorkCounters::default(),
        }
    }

    /// Moves the tracers through the time accumulated since they last moved.
    fn advect_tracers(&mut self) {
        let (Some(field), dt) = (self.field.as_deref(), self.pending_time) else {
            return;
        };
        if dt <= 0.0 {
            return;
        }
        for tracer in self.tracers.iter_mut().filter(|t| !t.drained) {
            let (p, drained, tries) = tracer::advect(field, tracer.position, dt, TRACER_TOLERANCE);
            tracer.position = p;
            tracer.drained = drained;
            self.work.tracer_steps += tries;
        }
        self.pending_time = 0.0;
    }

    fn invalid(&self, field: &str, problem: impl Into<String>) -> Error {
        Error::Invalid(InvalidField::new(
            format!("{}.{field}", self.config.field_path),
            problem,
        ))
    }

    fn default_grid(&self, silo: &Silo) -> Grid {
        let cells = |given: Option<usize>, extent: f64| {
            given.unwrap_or((8.0 * extent).ceil() as usize).max(2)
        };
        let nx = cells(self.config.cells_x, silo.width());
        grid_over(
            silo,
            nx,
            silo.thickness().map(|t| cells(self.config.cells_y, t)),
        )
    }

    /// Marches finite differences on `grid` and keeps levels at `heights` (all steps when
    /// `every_step`). Returns the field and the grid-point updates.
    fn solve_fd(
        &self,
        silo: &Silo,
        (method, grid, dz): (FdMethod, Grid, f64),
        heights: &[f64],
        top: f64,
        every_step: bool,
    ) -> Result<(GridField, u64)> {
        let cfg = &self.config;
        let z0 = cfg.start_height;
        let mut v = if z0 > 0.0 {
            let exact = exact_profile(silo, cfg.source).ok_or_else(|| {
                self.invalid(
                    "start_height",
                    "starting above the floor needs the exact solution, which a disc orifice lacks",
                )
            })?;
            let tau = cfg.b.tau(z0);
            let mut v = vec![0.0; grid.len()];
            for j in 0..grid.ny {
                for i in 0..grid.nx {
                    v[j * grid.nx + i] = exact.eval(grid.x(i), grid.y(j), tau).0;
                }
            }
            v
        } else if cfg.source == CkmSource::Point {
            return Err(self.invalid(
                "start_height",
                "a point source is singular at the floor: finite differences must start above it (start_height > 0)",
            ));
        } else {
            orifice_cell_averages(silo, grid)
        };
        let mut marcher = Marcher::new(grid, method, cfg.rannacher_steps)
            .map_err(|e| self.invalid(&e.field, e.problem))?;
        let mut levels = vec![z0];
        let mut data = vec![v.clone()];
        let mut targets: Vec<f64> = heights.iter().copied().filter(|&h| h > z0).collect();
        targets.push(top);
        targets.sort_by(f64::total_cmp);
        targets.dedup();
        let mut z = z0;
        let mut updates = 0;
        for target in targets {
            if target <= z {
                continue;
            }
            let work = marcher
                .march(
                    &mut v,
                    &cfg.b,
                    z,
                    target,
                    dz,
                    z == z0 && z0 == 0.0,
                    |zs, vs| {
                        if every_step && zs < target {
                            levels.push(zs);
                            data.push(vs.to_vec());
                        }
                    },
                )
                .map_err(|e| self.invalid(&e.field, e.problem))?;
            updates += work.point_updates;
            z = target;
            levels.push(z);
            data.push(v.clone());
        }
        Ok((
            GridField {
                grid,
                levels,
                data,
                b: cfg.b.clone(),
            },
            updates,
        ))
    }

    /// `auto` without an exact solution: ADI (3D) or Crank-Nicolson (2D) with dz = dx, the grid
    /// doubled until the Richardson estimate of the error at the requested heights is below the
    /// tolerance.
    fn solve_auto_fd(
        &self,
        silo: &Silo,
        heights: &[f64],
        top: f64,
        every_step: bool,
    ) -> Result<(GridField, u64, String)> {
        let method = if silo.is_3d() {
            FdMethod::Adi
        } else {
            FdMethod::CrankNicolson
        };
        let probe_heights: Vec<f64> = if heights.is_empty() {
            vec![top]
        } else {
            heights.to_vec()
        };
        let mut cells = 16usize;
        let mut previous: Option<GridField> = None;
        let mut updates = 0;
        const MAX_CELLS: usize = 4096;
        loop {
            let grid = self.grid_with_cells(silo, cells);
            let (field, work) =
                self.solve_fd(silo, (method, grid, grid.dx), &probe_heights, top, false)?;
            updates += work;
            if let Some(coarse) = &previous {
                let estimate = richardson_estimate(coarse, &field, &probe_heights);
                if estimate < self.config.tolerance {
                    let (field, work) = if every_step {
                        self.solve_fd(silo, (method, grid, grid.dx), heights, top, true)?
                    } else {
                        (field, 0)
                    };
                    updates += work;
                    let text = format!(
                        "auto: {} on {}x{} cells, dz = {:.4} d, estimated error {estimate:.2e}",
                        method.name(),
                        grid.nx,
                        grid.ny,
                        grid.dx
                    );
                    return Ok((field, updates, text));
                }
                if cells * 2 > MAX_CELLS || (silo.is_3d() && cells * 2 > 512) {
                    return Err(self.invalid(
                        "tolerance",
                        format!(
                            "{} not reached: {estimate:.2e} on the finest grid tried ({} cells across)",
                            self.config.tolerance, cells
                        ),
                    ));
                }
            }
            previous = Some(field);
            cells *= 2;
        }
    }

    fn grid_with_cells(&self, silo: &Silo, cells_across_shorter: usize) -> Grid {
        // Square cells, `cells_across_shorter` across the shorter horizontal side.
        let shorter = silo
            .thickness()
            .map_or(silo.width(), |t| t.min(silo.width()));
        let h = shorter / cells_across_shorter as f64;
        let count = |extent: f64| (extent / h).round().max(2.0) as usize;
        grid_over(silo, count(silo.width()), silo.thickness().map(count))
    }
}

/// A grid of `nx` cells across the silo and `ny` through its thickness (3D only).
fn grid_over(silo: &Silo, nx: usize, ny: Option<usize>) -> Grid {
    let (ny, dy) = match (ny, silo.thickness()) {
        (Some(ny), Some(t)) => (ny, t / ny as f64),
        _ => (1, 1.0),
    };
    Grid {
        nx,
        ny,
        dx: silo.width() / nx as f64,
        dy,
    }
}

/// Relative L2 difference between a coarse and a twice-finer solution at `heights`, the fine
/// one restricted to the coarse cells (finite-volume averages), over 3 (second order).
fn richardson_estimate(coarse: &GridField, fine: &GridField, heights: &[f64]) -> f64 {
    let (cg, fg) = (coarse.grid, fine.grid);
    let rx = fg.nx / cg.nx;
    let ry = (fg.ny / cg.ny).max(1);
    let mut worst: f64 = 0.0;
    for &h in heights {
        let at = |f: &GridField| {
            f.levels
                .iter()
                .position(|&z| (z - h).abs() < 1e-9)
                .map(|k| f.data[k].clone())
        };
        let (Some(c), Some(f)) = (at(coarse), at(fine)) else {
            continue;
        };
        let (mut num, mut den) = (0.0, 0.0);
        for j in 0..cg.ny {
            for i in 0..cg.nx {
                let mut avg = 0.0;
                for a in 0..ry {
                    for b in 0..rx {
                        avg += f[(j * ry + a) * fg.nx + i * rx + b];
                    }
                }
                avg /= (rx * ry) as f64;
                num += (avg - c[j * cg.nx + i]).powi(2);
                den += avg * avg;
            }
        }
        worst = worst.max((num / den).sqrt() / 3.0);
    }
    worst
}

impl Model for CkmModel {
    fn name(&self) -> &str {
        &self.config.name
    }

    fn kind(&self) -> &'static str {
        "ckm"
    }

    fn provides(&self) -> Needs {
        Needs::VELOCITY | Needs::TRACERS | Needs::PATHS
    }

    fn setup(&mut self, silo: &Silo, request: &Request, _rng: &mut SimRng) -> Result<()> {
        let cfg = self.config.clone();
        cfg.b
            .validate(&format!("{}.b", cfg.field_path), silo.height())
            .map_err(Error::Invalid)?;
        let seeds_top = request.tracer_seeds.iter().map(|p| p.z).fold(0.0, f64::max);
        let top = request
            .heights
            .iter()
            .copied()
            .fold(seeds_top, f64::max)
            .max(request.top_of_interest)
            .min(silo.height())
            .max(cfg.start_height);
        let every_step =
            request.needs.contains(Needs::TRACERS) || request.needs.contains(Needs::PATHS);
        if let Some(&h) = request.heights.iter().find(|&&h| h < cfg.start_height) {
            return Err(self.invalid(
                "start_height",
                format!("{} d is above the requested height {h} d", cfg.start_height),
            ));
        }
        let exact = exact_profile(silo, cfg.source);
        let (field, solution, updates): (Box<dyn SteadyField>, String, u64) = match (
            cfg.method, exact,
        ) {
            (CkmMethod::Auto | CkmMethod::Exact, Some(profile)) => (
                Box::new(ExactField {
                    profile,
                    b: cfg.b.clone(),
                    silo: silo.clone(),
                }),
                "exact (image sum / cosine series)".to_string(),
                0,
            ),
            (CkmMethod::Exact, None) => {
                return Err(self.invalid(
                    "method",
                    "exact needs a slot or rectangular orifice (this silo has a disc); use auto or a finite-difference method",
                ));
            }
            (CkmMethod::Auto, None) => {
                let (field, updates, text) =
                    self.solve_auto_fd(silo, &request.heights, top, every_step)?;
                (Box::new(field), text, updates)
            }
            (CkmMethod::Fd(method), _) => {
                let grid = self.default_grid(silo);
                let dz = match (cfg.dz, method) {
                    (Some(dz), _) => dz,
                    (None, FdMethod::Explicit) => {
                        0.9 * Marcher::explicit_limit(grid, cfg.b.max_on(0.0, top))
                    }
                    (None, _) => grid.dx,
                };
                if !(dz.is_finite() && dz > 0.0) {
                    return Err(
                        self.invalid("dz", format!("must be a positive length in d (got {dz})"))
                    );
                }
                let (field, updates) =
                    self.solve_fd(silo, (method, grid, dz), &request.heights, top, every_step)?;
                let text = format!(
                    "{} on {}x{} cells, dz = {dz:.4} d",
                    method.name(),
                    grid.nx,
                    grid.ny
                );
                (Box::new(field), text, updates)
            }
        };
        self.tracers = request
            .tracer_seeds
            .iter()
            .enumerate()
            .map(|(seed, &position)| Tracer {
                seed,
                position,
                drained: false,
            })
            .collect();
        let particle_volume = if silo.is_3d() { PI / 6.0 } else { PI / 4.0 };
        let flux = match cfg.source {
            CkmSource::Orifice => silo.orifice_measure(),
            CkmSource::Point => silo.thickness().filter(|_| !silo.is_3d()).unwrap_or(1.0),
        };
        self.drain_rate = cfg.packing_fraction * flux / particle_volume;
        self.tracer_every = request.tracer_every.max(1);
        self.work.grid_point_updates = updates;
        self.field = Some(field);
        self.solution = solution;
        self.silo = Some(silo.clone());
        Ok(())
    }

    fn step(&mut self, _rng: &mut SimRng) -> Result<StepInfo> {
        if self.field.is_none() {
            return Err(Error::Model {
                model: self.config.name.clone(),
                message: "step called before setup".into(),
            });
        }
        self.pending_time += self.config.drain_per_step / self.drain_rate;
        self.work.steps += 1;
        if self.work.steps.is_multiple_of(self.tracer_every) {
            self.advect_tracers();
        }
        self.drained += self.config.drain_per_step;
        Ok(StepInfo {
            drained: self.drained,
            stop: None,
        })
    }

    fn finish(&mut self) {
        self.advect_tracers();
    }

    fn view(&self) -> View<'_> {
        View {
            drained: self.drained,
            field: self.field.as_deref(),
            tracers: &self.tracers,
            moves: &[],
            particles: None,
        }
    }

    fn work(&self) -> WorkCounters {
        self.work
    }

    fn describe(&self) -> String {
        self.solution.clone()
    }
}
