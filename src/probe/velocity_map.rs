//! The velocity field on a grid of cells: per cell the mean `v_x`, `v_z` and their standard
//! deviations (the granular temperature), with the model's step as the time unit.
//!
//! Particle models are measured as the thesis measured them (Guaqueta 2003, 5.5-5.6, the
//! static frame of reference): every particle in the packing at the start and the end of a
//! step is one sample of its cell (the cell it was in at the start: where its first move of
//! the step began, or where it is if nothing moved it), its sample the whole displacement of
//! that step (the sum of its moves: a spot model moves a particle once per spot in range; a
//! particle no move touched contributes zero). Mean and variance are over these
//! particle-steps, `Var = <d^2> - <d>^2`. A particle that drained or was put back on top since
//! the last sampled step gives no sample (its last displacement is not a flow velocity).
//! With `every = k` only every k-th step is sampled (the first, then every k-th): the
//! estimates stay unbiased, with fewer samples, for a k-th of the probe's cost. A DEM particle
//! that crossed a periodic boundary in a step has no move and counts as still.
//!
//! A steady field (the CKM) gives the mean only: the cell average of its velocity times the
//! time a step lasts ([`crate::model::View::step_duration`]), by Gauss quadrature; its spreads
//! are NaN, "not predicted", and so is its sample count.
//!
//! `v_z` is the downward speed (positive down, as in the velocity profiles), `v_x` positive
//! towards larger x.

use super::{GAUSS3, Probe, Table};
use crate::model::{MoveFilter, Needs, Request, SteadyField, StepTotals, View};
use crate::silo::{Orifice, Silo};
use nalgebra::Point3;

/// A cell index meaning "in no cell" (out of the packing).
const NONE: u32 = u32::MAX;

/// The grid of cells: `nx` x `ny` x `nz` boxes tiling the silo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapGrid {
    /// Cells across x.
    pub nx: usize,
    /// Cells through y (1 in a 2D silo or when the map is averaged through the thickness).
    pub ny: usize,
    /// Cells up z.
    pub nz: usize,
    /// Cell size along x, y and z (d); y is the whole thickness (or 1 in 2D) when `ny = 1`.
    pub size: [f64; 3],
}

impl MapGrid {
    /// Cells of about `cell` (d) across and up `silo`, rounded so that they tile its width
    /// and height, and of about `cell_y` (d) through a 3D silo's thickness (the whole
    /// thickness, one cell, by default).
    pub fn new(silo: &Silo, cell: f64, cell_y: Option<f64>) -> Self {
        let nx = ((silo.width() / cell).round() as usize).max(1);
        let nz = ((silo.height() / cell).round() as usize).max(1);
        let (ny, sy) = match (silo.thickness(), cell_y) {
            (Some(t), Some(c)) => {
                let ny = ((t / c).round() as usize).max(1);
                (ny, t / ny as f64)
            }
            (Some(t), None) => (1, t),
            (None, _) => (1, 1.0),
        };
        Self {
            nx,
            ny,
            nz,
            size: [silo.width() / nx as f64, sy, silo.height() / nz as f64],
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.nx * self.ny * self.nz
    }

    /// Whether the grid has no cells (never: every axis has at least one).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cell holding `p` (d): x and y clamped onto the grid, z from the floor up (a point
    /// above the top row counts in it; one below the floor is in no cell).
    pub fn cell(&self, p: &Point3<f64>) -> Option<usize> {
        if p.z < 0.0 || !p.z.is_finite() {
            return None;
        }
        let index = |v: f64, size: f64, n: usize| ((v / size).max(0.0) as usize).min(n - 1);
        let ix = index(p.x, self.size[0], self.nx);
        let iy = if self.ny == 1 {
            0
        } else {
            index(p.y, self.size[1], self.ny)
        };
        let iz = index(p.z, self.size[2], self.nz);
        Some((iz * self.ny + iy) * self.nx + ix)
    }

    /// The centre (d) of cell `k`; y is 0 in a 2D silo.
    pub fn centre(&self, k: usize, is_3d: bool) -> [f64; 3] {
        let (ix, iy, iz) = (
            k % self.nx,
            (k / self.nx) % self.ny,
            k / (self.nx * self.ny),
        );
        [
            (ix as f64 + 0.5) * self.size[0],
            if is_3d {
                (iy as f64 + 0.5) * self.size[1]
            } else {
                0.0
            },
            (iz as f64 + 0.5) * self.size[2],
        ]
    }
}

/// One cell's moments of the particle-step displacements: count, sums and sums of squares of
/// `d_x` and of the drop `-d_z` (d).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Moments {
    n: f64,
    x: f64,
    z: f64,
    xx: f64,
    zz: f64,
}

impl Moments {
    fn add(&mut self, dx: f64, drop: f64) {
        self.n += 1.0;
        self.x += dx;
        self.z += drop;
        self.xx += dx * dx;
        self.zz += drop * drop;
    }

    /// `(mean, standard deviation)` of `sum`, `squares` over the count; NaN without samples
    /// (the deviation also with one sample, where none can be told).
    fn stats(&self, sum: f64, squares: f64) -> (f64, f64) {
        if self.n == 0.0 {
            return (f64::NAN, f64::NAN);
        }
        let mean = sum / self.n;
        let sd = if self.n < 2.0 {
            f64::NAN
        } else {
            // Rounding can take <d^2> - <d>^2 a hair below zero for a uniform translation.
            (squares / self.n - mean * mean).max(0.0).sqrt()
        };
        (mean, sd)
    }
}

/// The velocity map of one model's run.
pub struct VelocityMap {
    grid: MapGrid,
    silo: Silo,
    /// Steps between sampled steps.
    every: u64,
    /// Whether the model's spreads are asked for (dropped for a mean-field model).
    temperature: bool,
    cells: Vec<Moments>,
    /// Per particle id: its returns count when last seen; a change voids its next sample.
    returns_at: Vec<u32>,
    /// The sampled step's particle-steps, summed here from the moves when the model does not
    /// sum them itself ([`View::totals`]).
    moved: StepTotals,
    steps: u64,
}

impl VelocityMap {
    /// A map of `silo` on `grid`, sampling every `every` steps (at least 1).
    pub fn new(silo: &Silo, grid: MapGrid, every: u64) -> Self {
        Self {
            grid,
            silo: silo.clone(),
            every: every.max(1),
            temperature: true,
            cells: vec![Moments::default(); grid.len()],
            returns_at: Vec::new(),
            moved: StepTotals::default(),
            steps: 0,
        }
    }

    /// Room for `count` particle ids; an id first seen now gives no sample until it is seen
    /// again (its returns are not known before).
    fn grow(&mut self, count: usize) {
        if self.returns_at.len() < count {
            self.returns_at.resize(count, NONE);
        }
    }

    /// Cell averages of `(u_x, v)` (d per unit time) of a steady field: Gauss-Legendre on two
    /// halves of each cell in x and z, and through the thickness (one node row for a slot,
    /// whose field does not depend on y; three per 1 d slab otherwise).
    fn field_cell(&self, field: &dyn SteadyField, k: usize) -> [f64; 2] {
        let c = self.grid.centre(k, self.silo.is_3d());
        let [sx, sy, sz] = self.grid.size;
        let halves: Vec<(f64, f64)> = [-0.25, 0.25]
            .iter()
            .flat_map(|&h| {
                GAUSS3
                    .iter()
                    .map(move |&(node, w)| (h + 0.25 * node, 0.25 * w))
            })
            .collect();
        let y_nodes: Vec<(f64, f64)> = match (self.silo.is_3d(), self.silo.orifice()) {
            (false, _) | (true, Orifice::Slot { .. }) => vec![(c[1], 1.0)],
            (true, _) => {
                let slabs = (sy.ceil() as usize).max(1);
                let slab = sy / slabs as f64;
                let y0 = c[1] - 0.5 * sy;
                (0..slabs)
                    .flat_map(|s| {
                        GAUSS3.iter().map(move |&(node, w)| {
                            (
                                y0 + (s as f64 + 0.5 + 0.5 * node) * slab,
                                0.5 * w / slabs as f64,
                            )
                        })
                    })
                    .collect()
            }
        };
        let mut acc = [0.0; 2];
        for &(ux, wx) in &halves {
            for &(uz, wz) in &halves {
                for &(y, wy) in &y_nodes {
                    let s = field.sample(Point3::new(c[0] + ux * sx, y, c[2] + uz * sz));
                    acc[0] += wx * wz * wy * s.horizontal[0];
                    acc[1] += wx * wz * wy * s.down;
                }
            }
        }
        acc
    }
}

impl Probe for VelocityMap {
    fn fit(&mut self, provides: Needs) {
        self.temperature = provides.contains(Needs::TEMPERATURE);
    }

    fn request(&self) -> Request {
        Request {
            needs: Needs::VELOCITY
                | Needs::MAP
                | if self.temperature {
                    Needs::TEMPERATURE
                } else {
                    Needs::NONE
                },
            heights: Vec::new(),
            tracer_seeds: Vec::new(),
            tracer_every: u64::MAX,
            // Only the sampled steps' particle-steps are read.
            moves: MoveFilter::totals_every(self.every),
            top_of_interest: self.silo.height(),
        }
    }

    fn start(&mut self, view: &View<'_>) {
        if let Some(set) = view.particles {
            self.grow(set.count());
            for id in 0..set.count() {
                self.returns_at[id] = set.returns(id);
            }
        }
    }

    fn observe(&mut self, view: &View<'_>) {
        let Some(set) = view.particles else {
            return;
        };
        self.steps += 1;
        if !(self.steps - 1).is_multiple_of(self.every) {
            return;
        }
        self.grow(set.count());
        let totals = match view.totals {
            Some(totals) => {
                // The driver observes after every step, so the model's step is this probe's.
                debug_assert_eq!(totals.step(), self.steps, "particle-steps of another step");
                totals
            }
            None => {
                self.moved.begin(self.steps, set.count());
                for m in view.moves {
                    self.moved.add(m.id, &m.from, &m.to);
                }
                &self.moved
            }
        };
        let grid = &self.grid;
        for id in 0..set.count() {
            let returns = set.returns(id);
            let same = returns == self.returns_at[id];
            self.returns_at[id] = returns;
            let Some(now) = set.position(id).filter(|_| same) else {
                continue;
            };
            let (cell, dx, drop) = match totals.get(id) {
                Some(e) => (grid.cell(&e.from).map_or(NONE, |c| c as u32), e.dx, e.drop),
                None => (grid.cell(&now).map_or(NONE, |c| c as u32), 0.0, 0.0),
            };
            if cell != NONE {
                self.cells[cell as usize].add(dx, drop);
            }
        }
    }

    fn finish(&mut self, view: &View<'_>) -> Table {
        let mut table = Table::new(
            "velocity_map",
            &[
                "x [d]",
                "y [d]",
                "z [d]",
                "samples",
                "v_x [d/step]",
                "v_z [d/step]",
                "std v_x [d/step]",
                "std v_z [d/step]",
            ],
        );
        let is_3d = self.silo.is_3d();
        for k in 0..self.grid.len() {
            let c = self.grid.centre(k, is_3d);
            let row = match view.field {
                // Masked by the shape: a steady field is defined everywhere, but a cell whose
                // centre lies outside the walls (beside a hopper's incline, a round silo's
                // corners) holds no material (a particle model's has no samples there).
                Some(_) if !self.silo.contains(c[0], c[1], c[2]) => [f64::NAN; 5],
                Some(field) => {
                    let [ux, down] = self.field_cell(field, k);
                    let t = view.step_duration;
                    [f64::NAN, ux * t, down * t, f64::NAN, f64::NAN]
                }
                None => {
                    let m = &self.cells[k];
                    let (vx, sx) = m.stats(m.x, m.xx);
                    let (vz, sz) = m.stats(m.z, m.zz);
                    let (sx, sz) = if self.temperature {
                        (sx, sz)
                    } else {
                        (f64::NAN, f64::NAN)
                    };
                    [m.n, vx, vz, sx, sz]
                }
            };
            table.push(&[c[0], c[1], c[2], row[0], row[1], row[2], row[3], row[4]]);
        }
        table
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Move, ParticleSet};

    /// Particles on fixed ids, moved by hand.
    struct Set(Vec<Option<Point3<f64>>>);
    impl ParticleSet for Set {
        fn count(&self) -> usize {
            self.0.len()
        }
        fn position(&self, id: usize) -> Option<Point3<f64>> {
            self.0[id]
        }
        fn origin(&self, id: usize) -> Point3<f64> {
            self.0[id].unwrap_or_default()
        }
        fn returns(&self, _: usize) -> u32 {
            0
        }
    }

    fn silo() -> Silo {
        Silo::new(
            4.0,
            None,
            4.0,
            Orifice::Slot {
                center_x: 2.0,
                half_width: 1.0,
            },
        )
        .expect("a valid silo")
    }

    fn view<'a>(set: &'a Set, moves: &'a [Move]) -> View<'a> {
        View::of_particles(set, moves, 0.0)
    }

    /// A uniform translation (every particle moved by the same step, the moves of one step
    /// split in two) has the translation as its mean and exactly zero temperature; and a
    /// particle no move touched counts as a zero displacement of its cell.
    #[test]
    fn a_uniform_translation_has_zero_temperature() {
        let grid = MapGrid::new(&silo(), 1.0, None);
        let mut probe = VelocityMap::new(&silo(), grid, 1);
        let mut positions: Vec<Option<Point3<f64>>> = (0..16)
            .map(|i| Some(Point3::new(0.5 + (i % 4) as f64, 0.0, 0.5 + (i / 4) as f64)))
            .collect();
        probe.start(&view(&Set(positions.clone()), &[]));
        let (dx, dz) = (0.0123, -0.0456);
        for _ in 0..10 {
            let mut moves = Vec::new();
            for (id, p) in positions.iter_mut().enumerate() {
                let from = p.expect("in the packing");
                let half = Point3::new(from.x + dx / 2.0, 0.0, from.z + dz / 2.0);
                let to = Point3::new(from.x + dx, 0.0, from.z + dz);
                moves.push(Move {
                    id: id as u32,
                    from,
                    to: half,
                });
                moves.push(Move {
                    id: id as u32,
                    from: half,
                    to,
                });
                *p = Some(to);
            }
            probe.observe(&view(&Set(positions.clone()), &moves));
        }
        let table = probe.finish(&view(&Set(positions.clone()), &[]));
        let occupied: Vec<&Vec<String>> = table.rows.iter().filter(|r| r[3] != "0").collect();
        assert_eq!(occupied.len(), 16, "each particle stays in its cell");
        for row in occupied {
            let v: Vec<f64> = row.iter().map(|c| c.parse().expect("a number")).collect();
            assert_eq!(v[3], 10.0);
            assert!((v[4] - dx).abs() < 1e-15 && (v[5] + dz).abs() < 1e-15);
            assert!(
                v[6].abs() < 1e-9 && v[7].abs() < 1e-9,
                "temperature {row:?}"
            );
        }
        // Half the particles still: their cells' spreads are those of 0 and the step.
        let mut probe = VelocityMap::new(&silo(), grid, 1);
        let set = Set(vec![Some(Point3::new(0.5, 0.0, 0.5)); 2]);
        probe.start(&view(&set, &[]));
        let moves = [Move {
            id: 0,
            from: Point3::new(0.5, 0.0, 0.5),
            to: Point3::new(0.5 + dx, 0.0, 0.5),
        }];
        probe.observe(&view(&set, &moves));
        let table = probe.finish(&view(&set, &[]));
        let v: Vec<f64> = table.rows[0].iter().map(|c| c.parse().unwrap()).collect();
        assert_eq!(v[3], 2.0);
        assert!((v[4] - dx / 2.0).abs() < 1e-15);
        assert!((v[6] - dx / 2.0).abs() < 1e-12, "sd of {{0, dx}} is dx / 2");
    }
}
