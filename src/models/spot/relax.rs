//! Packing relaxation (Rycroft, Bazant, Grest and Landry 2006): one simultaneous (Jacobi) pass
//! that pushes every overlapping pair of particles apart along its line of centres, and a random
//! initial packing built from a loose fill by gravity-like compaction with the same pass.
//!
//! Without it the spot model's packings develop overlaps and holes in the sheared zones (the
//! thesis's sections 5.2 and 6.3); with it after every spot move g(r) stays zero below about
//! 0.99 d. A pair at distance `r < d` overlaps by `delta = d - r`; each mobile particle of it
//! moves `push * delta / 2` away from a mobile partner and `push * delta` away from a fixed one
//! or a wall (Rycroft's `push = 0.8`). Displacements are all computed from the positions before
//! the pass and applied together, so the result does not depend on the order of particles.
//!
//! The pass bins its particles into a small grid of 1 d cells by counting sort, so that the
//! cells `cx - 1 ..= cx + 1` of one row are one contiguous run: each particle's neighbours are
//! 9 runs of a sorted array rather than 27 scattered cells.

use super::sift::{self, Path};
use crate::rng::SimRng;
use crate::silo::Silo;
use rand::RngExt;
use rayon::prelude::*;
use std::ops::Range;

/// Particle diameter (d): the overlap cutoff and the grid's cell size.
const D: f64 = 1.0;

/// Scratch space for relaxation passes, reused between calls so the hot path never allocates
/// once it has seen its largest neighbourhood.
#[derive(Debug, Clone, Default)]
pub struct Relaxer {
    /// Cell of each input point.
    cell_of: Vec<u32>,
    /// First sorted index of each cell (prefix sums of the counts), one more than the cells.
    start: Vec<u32>,
    /// Next free sorted slot of each cell while sorting.
    fill: Vec<u32>,
    /// Sorted coordinates and the push share of each sorted particle (1/2 mobile, 1 fixed).
    xs: Vec<f64>,
    ys: Vec<f64>,
    zs: Vec<f64>,
    share: Vec<f64>,
    /// Sorted indices of one point's overlapping partners (scratch; only the first few valid).
    hits: Vec<u32>,
    /// The same scratch for each chunk of a pass run in parallel.
    chunk_hits: Vec<Vec<u32>>,
    /// Largest overlap (d) a mobile point had in the last pass, before it.
    pub largest_overlap: f64,
}

impl Relaxer {
    /// One Jacobi pass over `points` (d), of which the first `mobile` may move and the rest are
    /// fixed. Each mobile point moves `push` (dimensionless, 0.8 for Rycroft) times its overlaps
    /// along their lines of centres, half of an overlap with another mobile point, plus
    /// `wall(p)` (d), the wall's push on a point at `p`. Writes the displacements of the mobile
    /// points (d) to `moves`, in input order.
    pub fn pass(
        &mut self,
        points: &[[f64; 3]],
        mobile: usize,
        push: f64,
        wall: impl Fn([f64; 3]) -> [f64; 3] + Sync,
        moves: &mut Vec<[f64; 3]>,
    ) {
        moves.clear();
        self.largest_overlap = 0.0;
        if points.is_empty() {
            return;
        }
        let mut lo = points[0];
        let mut hi = points[0];
        for p in points {
            for a in 0..3 {
                // Comparisons rather than f64::min and max: positions are never NaN.
                lo[a] = if p[a] < lo[a] { p[a] } else { lo[a] };
                hi[a] = if p[a] > hi[a] { p[a] } else { hi[a] };
            }
        }
        // The grid has an empty layer of cells all round, so that every point's 27 cells
        // exist and its 9 runs lie at the same offsets from its cell.
        let dims = [0, 1, 2].map(|a| ((hi[a] - lo[a]) / D) as usize + 3);
        let coord = |p: &[f64; 3], a: usize| (((p[a] - lo[a]) / D) as usize).min(dims[a] - 3) + 1;
        let cells = dims[0] * dims[1] * dims[2];
        let (row, layer) = (dims[0], dims[0] * dims[1]);
        let runs_at: [usize; sift::RUNS] = std::array::from_fn(|k| (k / 3) * layer + (k % 3) * row);
        let n = points.len();
        self.start.clear();
        self.start.resize(cells + 1, 0);
        self.cell_of.clear();
        self.cell_of.resize(n, 0);
        // Local slices, so that the loops keep the arrays' addresses in registers.
        let start = &mut self.start[..];
        for (cell_of, p) in self.cell_of.iter_mut().zip(points) {
            let cell = (coord(p, 2) * dims[1] + coord(p, 1)) * dims[0] + coord(p, 0);
            *cell_of = cell as u32;
            start[cell + 1] += 1;
        }
        for c in 0..cells {
            start[c + 1] += start[c];
        }
        // Every sorted slot below n is written by the sort and the padding is read only to be
        // masked off, so the arrays are not zeroed: values an earlier pass left past n stay.
        for v in [&mut self.xs, &mut self.ys, &mut self.zs, &mut self.share] {
            if v.len() < n + sift::PAD {
                v.resize(n + sift::PAD, 0.0);
            }
        }
        // Counting sort: `fill` walks each cell's slots from its start.
        self.fill.clear();
        self.fill.extend_from_slice(&start[..cells]);
        let (fill, xs, ys, zs) = (
            &mut self.fill[..],
            &mut self.xs[..],
            &mut self.ys[..],
            &mut self.zs[..],
        );
        let share = &mut self.share[..];
        for (i, (p, &c)) in points.iter().zip(&self.cell_of).enumerate() {
            let k = fill[c as usize] as usize;
            fill[c as usize] += 1;
            xs[k] = p[0];
            ys[k] = p[1];
            zs[k] = p[2];
            share[k] = if i < mobile { 0.5 } else { 1.0 };
        }
        let grid = SortedGrid {
            // Cut to this pass's points and padding, so that the overlap test's bound checks
            // hold against them, not against what earlier, larger passes left.
            xyz: [
                &self.xs[..n + sift::PAD],
                &self.ys[..n + sift::PAD],
                &self.zs[..n + sift::PAD],
            ],
            share: &self.share[..n + sift::PAD],
            start: &self.start,
            runs_at,
            back: layer + row + 1,
            path: Path::detect(),
            push,
        };
        let cell_of = &self.cell_of;
        // The moves of the mobile points from `first` on into `out`, with `hits` as scratch;
        // returns their largest overlap.
        let relax_run = |first: usize, out: &mut [[f64; 3]], hits: &mut Vec<u32>| {
            if hits.len() < n + sift::PAD {
                hits.resize(n + sift::PAD, 0);
            }
            let mut largest = 0.0f64;
            for (k, m) in out.iter_mut().enumerate() {
                let i = first + k;
                let (moved, overlap) =
                    grid.relax_point(points[i], cell_of[i] as usize, &wall, hits);
                *m = moved;
                largest = largest.max(overlap);
            }
            largest
        };
        moves.resize(mobile, [0.0; 3]);
        self.largest_overlap = if mobile >= PARALLEL_FROM && rayon::current_num_threads() > 1 {
            // A whole packing's pass (the random fill): its points in chunks on the threads,
            // each with its own scratch. Each point's move is computed as serially and the
            // largest overlap is a maximum, so the result is the same on any number of threads.
            self.chunk_hits
                .resize_with(mobile.div_ceil(PARALLEL_CHUNK), Vec::new);
            moves
                .par_chunks_mut(PARALLEL_CHUNK)
                .zip(self.chunk_hits.par_iter_mut())
                .enumerate()
                .map(|(c, (out, hits))| relax_run(c * PARALLEL_CHUNK, out, hits))
                .reduce(|| 0.0, f64::max)
        } else {
            relax_run(0, moves, &mut self.hits)
        };
    }

    /// [`Relaxer::pass`] in a box periodic in y with `period` (d, at least 2 d, so a pair
    /// overlaps through one image at most): `points` have `0 <= y < period`, pairs are taken
    /// at their nearest image, and the local grid's rows in y tile the period (at least 1 d
    /// each) with the first and last rows neighbours. `wall` should push in x and z only.
    pub fn pass_periodic_y(
        &mut self,
        points: &[[f64; 3]],
        mobile: usize,
        push: f64,
        period: f64,
        wall: impl Fn([f64; 3]) -> [f64; 3],
        moves: &mut Vec<[f64; 3]>,
    ) {
        moves.clear();
        self.largest_overlap = 0.0;
        if points.is_empty() {
            return;
        }
        let (mut lo, mut hi) = (points[0], points[0]);
        for p in points {
            for a in [0, 2] {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let ny = ((period / D).floor() as usize).max(1);
        let row_size = period / ny as f64;
        let dims = [
            ((hi[0] - lo[0]) / D) as usize + 1,
            ny,
            ((hi[2] - lo[2]) / D) as usize + 1,
        ];
        let coord = |p: &[f64; 3], a: usize| match a {
            1 => ((p[1] / row_size) as usize).min(ny - 1),
            _ => (((p[a] - lo[a]) / D) as usize).min(dims[a] - 1),
        };
        let cells = dims[0] * dims[1] * dims[2];
        self.start.clear();
        self.start.resize(cells + 1, 0);
        self.cell_of.clear();
        for p in points {
            let cell = (coord(p, 2) * dims[1] + coord(p, 1)) * dims[0] + coord(p, 0);
            self.cell_of.push(cell as u32);
            self.start[cell + 1] += 1;
        }
        for c in 0..cells {
            self.start[c + 1] += self.start[c];
        }
        let n = points.len();
        for v in [&mut self.xs, &mut self.ys, &mut self.zs, &mut self.share] {
            v.clear();
            v.resize(n, 0.0);
        }
        self.fill.clear();
        self.fill.extend_from_slice(&self.start[..cells]);
        for (i, p) in points.iter().enumerate() {
            let c = self.cell_of[i] as usize;
            let k = self.fill[c] as usize;
            self.fill[c] += 1;
            self.xs[k] = p[0];
            self.ys[k] = p[1];
            self.zs[k] = p[2];
            self.share[k] = if i < mobile { 0.5 } else { 1.0 };
        }
        // The neighbouring rows in y, each once (with one or two rows, all of them).
        let rows_near = |cy: usize| -> ([usize; 3], usize) {
            match ny {
                1 => ([0, 0, 0], 1),
                2 => ([0, 1, 0], 2),
                _ => ([(cy + ny - 1) % ny, cy, (cy + 1) % ny], 3),
            }
        };
        for (i, p) in points[..mobile].iter().enumerate() {
            let c = self.cell_of[i] as usize;
            let cx = c % dims[0];
            let cy = (c / dims[0]) % dims[1];
            let cz = c / (dims[0] * dims[1]);
            let (x0, x1) = (cx.saturating_sub(1), (cx + 1).min(dims[0] - 1));
            let (rows, nrows) = rows_near(cy);
            let mut m = wall(*p);
            let mut largest = self.largest_overlap;
            for z in cz.saturating_sub(1)..=(cz + 1).min(dims[2] - 1) {
                for &y in &rows[..nrows] {
                    let row = (z * dims[1] + y) * dims[0];
                    let run = self.start[row + x0] as usize..self.start[row + x1 + 1] as usize;
                    for j in run {
                        let dx = p[0] - self.xs[j];
                        let mut dy = p[1] - self.ys[j];
                        dy -= period * (dy / period).round();
                        let dz = p[2] - self.zs[j];
                        let r2 = dx * dx + dy * dy + dz * dz;
                        // r2 == 0 is the point itself (or an exact duplicate).
                        if r2 < D * D && r2 > 0.0 {
                            let r = r2.sqrt();
                            let f = push * self.share[j] * (D - r) / r;
                            // A comparison rather than f64::max (no NaN here): one instruction on the chain.
                            largest = if D - r > largest { D - r } else { largest };
                            m[0] += f * dx;
                            m[1] += f * dy;
                            m[2] += f * dz;
                        }
                    }
                }
            }
            self.largest_overlap = largest;
            moves.push(m);
        }
    }
}

/// Passes with at least this many mobile points (a whole packing's, in the random fill) run
/// on rayon's threads, in chunks of [`PARALLEL_CHUNK`] points; a relaxation after a spot move
/// (about 220 mobile points) stays on its own thread.
const PARALLEL_FROM: usize = 4096;
const PARALLEL_CHUNK: usize = 1024;

/// A pass's points sorted by cell, what each mobile point's move is computed from.
struct SortedGrid<'a> {
    /// Sorted coordinates (d), padded by [`sift::PAD`].
    xyz: [&'a [f64]; 3],
    /// Push share of each sorted point (1/2 mobile, 1 fixed).
    share: &'a [f64],
    /// First sorted index of each cell.
    start: &'a [u32],
    /// A point's 9 runs start at the cells x - 1 of the rows y - 1 ..= y + 1 of the layers
    /// z - 1 ..= z + 1 about its own, in the sorted order: `back` cells before its own (the
    /// first of them), then `runs_at` after that one.
    back: usize,
    runs_at: [usize; sift::RUNS],
    path: Path,
    /// Push fraction (dimensionless).
    push: f64,
}

impl SortedGrid<'_> {
    /// The move (d) of a mobile point at `p` (d) in cell `cell`, and its largest overlap (d):
    /// the walls' push `wall(p)` and its partners' pushes, added in the sorted order. `hits`
    /// is scratch, at least as long as the points and [`sift::PAD`].
    #[inline]
    fn relax_point(
        &self,
        p: [f64; 3],
        cell: usize,
        wall: &impl Fn([f64; 3]) -> [f64; 3],
        hits: &mut [u32],
    ) -> ([f64; 3], f64) {
        let runs: [Range<usize>; sift::RUNS] = std::array::from_fn(|k| {
            let c = cell - self.back + self.runs_at[k];
            self.start[c] as usize..self.start[c + 3] as usize
        });
        // First the overlapping partners (`sift::overlaps`), then their pushes: a branch on
        // the overlap inside the candidate loop measured 50 us a relaxation.
        let count = sift::overlaps(self.path, self.xyz, &runs, p, hits);
        let [xs, ys, zs] = self.xyz;
        let mut m = wall(p);
        let mut largest = 0.0f64;
        for &j in &hits[..count] {
            let j = j as usize;
            let (dx, dy, dz) = (p[0] - xs[j], p[1] - ys[j], p[2] - zs[j]);
            let r = (dx * dx + dy * dy + dz * dz).sqrt();
            let f = self.push * self.share[j] * (D - r) / r;
            // A comparison rather than f64::max (no NaN here): one instruction on the chain.
            largest = if D - r > largest { D - r } else { largest };
            m[0] += f * dx;
            m[1] += f * dy;
            m[2] += f * dz;
        }
        (m, largest)
    }
}

/// The walls' push on a particle centred at `p` (d): `push` times its overlap with each side
/// wall (and, in 3D, front and back), and with the floor where the floor is closed. `open(x, y)`
/// says whether the floor is open (the orifice) under `(x, y)`; a 2D silo passes thickness 0.
pub fn wall_push(
    p: [f64; 3],
    width: f64,
    thickness: f64,
    push: f64,
    open: impl Fn(f64, f64) -> bool,
) -> [f64; 3] {
    let r = 0.5 * D;
    let side = |v: f64, extent: f64| {
        if v < r {
            push * (r - v)
        } else if v > extent - r {
            -push * (v - (extent - r))
        } else {
            0.0
        }
    };
    let floor = if p[2] < r && !open(p[0], p[1]) {
        push * (r - p[2])
    } else {
        0.0
    };
    [
        side(p[0], width),
        if thickness > 0.0 {
            side(p[1], thickness)
        } else {
            0.0
        },
        floor,
    ]
}

/// Adds to `m` (d) the inclined or curved side walls' push on a particle centred at `p` (d):
/// `push` times its overlap with the nearest, along that wall's inward normal (the flat walls
/// are [`wall_push`]'s). Nothing below the floor, where a particle is leaving.
pub fn add_side_wall_push(m: &mut [f64; 3], p: [f64; 3], silo: &Silo, push: f64) {
    if p[2] < 0.0 {
        return;
    }
    let wall = silo.nearest_side_wall(p[0], p[1], p[2]);
    let overlap = 0.5 * D - wall.distance;
    if overlap > 0.0 {
        for (m, n) in m.iter_mut().zip(wall.normal) {
            *m += push * overlap * n;
        }
    }
}

/// Solid fraction of the loose fill, over the whole column (below random sequential
/// addition's jamming limit, 0.38 in 3D and 0.55 in 2D; counted over the volume centres can
/// reach it is higher, 0.35 in the 50 x 8 d silo, so insertion gives up on 1-2 % of the
/// particles there and on more in thinner silos, which [`super::SpotState::new`] refuses below
/// 90 %), and of the compacted packing, the whole silo's including its looser wall layers
/// (below random close packing, 0.64 in 3D and 0.84 for discs, so the overlaps can always be
/// relaxed away; the bulk away from the walls comes out near 0.58).
const LOOSE_3D: f64 = 0.30;
const LOOSE_2D: f64 = 0.45;
const DENSE_3D: f64 = 0.56;
const DENSE_2D: f64 = 0.80;
/// Each compaction step lowers the lid by this fraction of the column.
const COMPACTION_STEP: f64 = 0.005;
/// Push fraction while compacting: Rycroft's, which converges without overshooting.
const FILL_PUSH: f64 = 0.8;

/// How a random packing came out.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomFill {
    /// Particle centres (d), sorted by height.
    pub positions: Vec<[f64; 3]>,
    /// Particles aimed for; fewer are placed when random sequential addition gives up.
    pub target: usize,
    /// Relaxation passes spent compacting.
    pub passes: usize,
    /// Largest overlap between two particles (d) in the last pass, before that pass.
    pub max_overlap: f64,
}

/// A random packing of `silo` up to its height, aimed at solid fraction 0.56 over the silo
/// (3D; 0.80 for 2D discs): random sequential addition of that many particles into a column
/// tall enough for a loose fill, then gravity-like compaction: a lid comes down in steps of
/// 0.5 % of the column, squeezing the particles' heights towards the floor, and after each step
/// relaxation passes (pushing off each other, the walls, the closed floor and the lid) run
/// until no overlap between two particles exceeds 1e-2 d; finally passes without the lid run
/// until none exceeds 1e-4 d (or 1,000 passes).
///
/// In a shaped silo (inclined or curved walls) the fill is drawn inside the walls, the walls
/// push as the flat ones do ([`add_side_wall_push`]), and the lid squeezes the volume below
/// each particle rather than its height, so that a hopper's narrow bottom is not packed
/// tighter than its top.
pub fn random_fill(silo: &Silo, rng: &mut SimRng) -> RandomFill {
    let w = silo.width();
    let t = silo.thickness().unwrap_or(0.0);
    let h = silo.height();
    let shaped = !silo.is_box();
    let (loose, dense, volume, particle) = if silo.is_3d() {
        (LOOSE_3D, DENSE_3D, w * t * h, std::f64::consts::PI / 6.0)
    } else {
        (LOOSE_2D, DENSE_2D, w * h, std::f64::consts::PI / 4.0)
    };
    // A box's own product, bit for bit as before; a shape's exact volume.
    let volume = if shaped { silo.volume_below(h) } else { volume };
    let count = (dense * volume / particle) as usize;
    let mut lid = h * dense / loose;
    let fits = |p: &[f64; 3]| !shaped || silo.clear_of_side_walls(*p, 0.5 * D);
    let mut points = random_sequential_addition(w, t, lid, count, fits, rng);
    let volumes = shaped.then(|| VolumeTable::new(silo, lid));
    let mut relaxer = Relaxer::default();
    let mut moves = Vec::new();
    let closed = |_: f64, _: f64| false;
    let mut passes = 0;
    // Runs passes until the largest overlap is below `tolerance` (d) or `most` passes have run;
    // returns that overlap and the passes run.
    let mut relax_until = |points: &mut Vec<[f64; 3]>, lid: f64, tolerance: f64, most: usize| {
        let walls = |p: [f64; 3]| {
            let mut m = wall_push(p, w, t, FILL_PUSH, closed);
            if shaped {
                add_side_wall_push(&mut m, p, silo, FILL_PUSH);
            }
            if p[2] > lid - 0.5 * D {
                m[2] -= FILL_PUSH * (p[2] - (lid - 0.5 * D));
            }
            m
        };
        for k in 1..=most {
            relaxer.pass(points, points.len(), FILL_PUSH, walls, &mut moves);
            for (p, m) in points.iter_mut().zip(moves.iter()) {
                for a in 0..3 {
                    p[a] += m[a];
                }
            }
            if relaxer.largest_overlap < tolerance || k == most {
                return (relaxer.largest_overlap, k);
            }
        }
        (0.0, 0)
    };
    while lid > h {
        let next = (lid * (1.0 - COMPACTION_STEP)).max(h);
        // Centres between the floor's and the lid's contact heights keep their order.
        match &volumes {
            None => {
                let squeeze = (next - D) / (lid - D);
                for p in points.iter_mut() {
                    p[2] = 0.5 * D + (p[2] - 0.5 * D) * squeeze;
                }
            }
            Some(table) => {
                let low = table.volume(0.5 * D);
                let squeeze =
                    (table.volume(next - 0.5 * D) - low) / (table.volume(lid - 0.5 * D) - low);
                for p in points.iter_mut() {
                    p[2] = table.height(low + (table.volume(p[2]) - low) * squeeze);
                    *p = silo.keep_off_side_walls(*p, 0.5 * D);
                }
            }
        }
        lid = next;
        passes += relax_until(&mut points, lid, 1e-2, 50).1;
    }
    // The last passes run without the lid, so that the packing's top is free and no pressure
    // holds overlaps in place (its top springs up about 0.1 d).
    let (max_overlap, last) = relax_until(&mut points, f64::INFINITY, 1e-4, 1000);
    passes += last;
    if shaped {
        // The passes' soft pushes leave overlaps with the walls of up to the tolerance; a
        // shaped silo's particles start where its confinement would put them.
        for p in points.iter_mut() {
            *p = silo.keep_off_side_walls(*p, 0.5 * D);
        }
    }
    points.sort_by(|a, b| a[2].total_cmp(&b[2]));
    RandomFill {
        positions: points,
        target: count,
        passes,
        max_overlap,
    }
}

/// The volume of a shaped silo below each height (d^2 in 2D, d^3 in 3D) on a grid 0.02 d
/// apart up to a top, for the fill's squeeze: [`Silo::volume_below`] once per grid height,
/// then linear interpolation both ways.
struct VolumeTable {
    volumes: Vec<f64>,
}

impl VolumeTable {
    const SPACING: f64 = 0.02;

    fn new(silo: &Silo, top: f64) -> Self {
        let n = (top / Self::SPACING).ceil() as usize + 2;
        Self {
            volumes: (0..n)
                .map(|k| silo.volume_below(k as f64 * Self::SPACING))
                .collect(),
        }
    }

    /// The volume below `z` (d), clamped to the table.
    fn volume(&self, z: f64) -> f64 {
        let x = (z / Self::SPACING).clamp(0.0, (self.volumes.len() - 1) as f64);
        let k = (x as usize).min(self.volumes.len() - 2);
        let f = x - k as f64;
        self.volumes[k] + f * (self.volumes[k + 1] - self.volumes[k])
    }

    /// The height (d) below which the volume is `v`.
    fn height(&self, v: f64) -> f64 {
        let k = self
            .volumes
            .partition_point(|&u| u <= v)
            .clamp(1, self.volumes.len() - 1);
        let (lo, hi) = (self.volumes[k - 1], self.volumes[k]);
        let f = if hi > lo {
            ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (k as f64 - 1.0 + f) * Self::SPACING
    }
}

/// `count` particle centres placed uniformly at random in `[0.5, w - 0.5] x [0.5, t - 0.5] x
/// [0.5, height]` (y = 0 when `t` is 0) where `fits` (inside a shape's walls), each at least
/// 1 d from those before it; gives up on a particle after 1,000 misses (fewer particles then,
/// never a hang).
fn random_sequential_addition(
    w: f64,
    t: f64,
    height: f64,
    count: usize,
    fits: impl Fn(&[f64; 3]) -> bool,
    rng: &mut SimRng,
) -> Vec<[f64; 3]> {
    let r = 0.5 * D;
    let dims = [
        (w / D) as usize + 1,
        (t / D) as usize + 1,
        (height / D) as usize + 2,
    ];
    let cell = |p: &[f64; 3]| {
        let c = |a: usize| ((p[a] / D) as usize).min(dims[a] - 1);
        (c(2) * dims[1] + c(1)) * dims[0] + c(0)
    };
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); dims.iter().product()];
    let mut points: Vec<[f64; 3]> = Vec::with_capacity(count);
    'particles: for _ in 0..count {
        for _ in 0..1000 {
            let p = [
                r + (w - D) * rng.random::<f64>(),
                if t > 0.0 {
                    r + (t - D) * rng.random::<f64>()
                } else {
                    0.0
                },
                r + (height - r) * rng.random::<f64>(),
            ];
            if !fits(&p) {
                continue;
            }
            let c = [0, 1, 2].map(|a| ((p[a] / D) as usize).min(dims[a] - 1));
            let near = |a: usize| c[a].saturating_sub(1)..=(c[a] + 1).min(dims[a] - 1);
            let clear = near(2).all(|z| {
                near(1).all(|y| {
                    near(0).all(|x| {
                        grid[(z * dims[1] + y) * dims[0] + x].iter().all(|&q| {
                            let q = points[q as usize];
                            (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)
                                >= D * D
                        })
                    })
                })
            });
            if clear {
                grid[cell(&p)].push(points.len() as u32);
                points.push(p);
                continue 'particles;
            }
        }
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng;
    use crate::silo::Orifice;

    fn no_wall(_: [f64; 3]) -> [f64; 3] {
        [0.0; 3]
    }

    #[test]
    fn a_mobile_pair_shares_the_push_and_a_fixed_partner_takes_none() {
        let mut relaxer = Relaxer::default();
        let mut moves = Vec::new();
        let pair = [[5.0, 5.0, 5.0], [5.9, 5.0, 5.0]];
        relaxer.pass(&pair, 2, 0.8, no_wall, &mut moves);
        // Overlap 0.1: each moves 0.8 * 0.1 / 2 = 0.04 away from the other.
        assert!((moves[0][0] + 0.04).abs() < 1e-12 && (moves[1][0] - 0.04).abs() < 1e-12);
        assert!((relaxer.largest_overlap - 0.1).abs() < 1e-12);
        relaxer.pass(&pair, 1, 0.8, no_wall, &mut moves);
        assert_eq!(moves.len(), 1);
        assert!((moves[0][0] + 0.08).abs() < 1e-12, "{:?}", moves[0]);
        // Apart by more than d: nothing moves.
        relaxer.pass(&[[0.0; 3], [1.0, 0.0, 0.0]], 2, 0.8, no_wall, &mut moves);
        assert_eq!(moves, vec![[0.0; 3]; 2]);
    }

    #[test]
    fn walls_push_off_the_whole_overlap_share_and_the_orifice_lets_through() {
        let closed = |_: f64, _: f64| false;
        let p = wall_push([0.4, 9.8, 0.3], 10.0, 10.0, 0.8, closed);
        assert!((p[0] - 0.08).abs() < 1e-12);
        assert!((p[1] + 0.8 * 0.3).abs() < 1e-12);
        assert!((p[2] - 0.8 * 0.2).abs() < 1e-12);
        let open = |_: f64, _: f64| true;
        assert_eq!(wall_push([5.0, 5.0, 0.3], 10.0, 10.0, 0.8, open)[2], 0.0);
        // 2D: no front and back walls.
        assert_eq!(wall_push([5.0, 0.0, 3.0], 10.0, 0.0, 0.8, closed), [0.0; 3]);
    }

    #[test]
    fn a_pass_does_not_depend_on_the_order_of_its_points() {
        let mut rng = rng::stream(3, 0, 0);
        let points: Vec<[f64; 3]> = (0..400)
            .map(|_| [0, 1, 2].map(|_| 6.0 * rng.random::<f64>()))
            .collect();
        let mut relaxer = Relaxer::default();
        let (mut forward, mut backward) = (Vec::new(), Vec::new());
        relaxer.pass(&points, 300, 0.8, no_wall, &mut forward);
        // Reverse the mobile points among themselves; the fixed ones stay behind them.
        let mut reordered: Vec<[f64; 3]> = points[..300].iter().rev().copied().collect();
        reordered.extend_from_slice(&points[300..]);
        relaxer.pass(&reordered, 300, 0.8, no_wall, &mut backward);
        for (k, m) in forward.iter().enumerate() {
            let other = backward[299 - k];
            // Sums of the same terms in another order: equal to rounding.
            for a in 0..3 {
                assert!((m[a] - other[a]).abs() < 1e-12, "{k}: {m:?} vs {other:?}");
            }
        }
        // And the pass agrees with a brute-force sum over all pairs.
        for (i, m) in forward.iter().enumerate() {
            let mut want = [0.0; 3];
            for (j, q) in points.iter().enumerate() {
                let d = [0, 1, 2].map(|a| points[i][a] - q[a]);
                let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if j != i && r < 1.0 {
                    let share = if j < 300 { 0.5 } else { 1.0 };
                    for a in 0..3 {
                        want[a] += 0.8 * share * (1.0 - r) * d[a] / r;
                    }
                }
            }
            for a in 0..3 {
                assert!((m[a] - want[a]).abs() < 1e-12, "{i}: {m:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn a_whole_packing_pass_is_the_same_on_any_number_of_threads() {
        // 6,000 points in a 16 d box, about 1.5 per d^3 (many overlaps), all mobile: the pass
        // runs in chunks on the threads when there are several.
        let mut rng = rng::stream(11, 0, 0);
        let points: Vec<[f64; 3]> = (0..6000)
            .map(|_| [0, 1, 2].map(|_| 16.0 * rng.random::<f64>()))
            .collect();
        let wall = |p: [f64; 3]| wall_push(p, 16.0, 16.0, 0.8, |_, _| false);
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut relaxer = Relaxer::default();
                let mut moves = Vec::new();
                relaxer.pass(&points, points.len(), 0.8, wall, &mut moves);
                let bits: Vec<[u64; 3]> = moves.iter().map(|m| m.map(f64::to_bits)).collect();
                (bits, relaxer.largest_overlap.to_bits())
            })
        };
        // One thread takes the serial loop, more the chunked one.
        let serial = on(1);
        assert!(f64::from_bits(serial.1) > 0.1, "the points overlap");
        assert_eq!(serial, on(2));
        assert_eq!(serial, on(3));
    }

    #[test]
    fn a_reused_relaxer_gives_a_fresh_ones_moves() {
        // The sorted arrays are not cleared between passes: a small pass after a large one
        // (and after a periodic pass, which shares them) must not see what they left. Both
        // clouds fill one 3 d box away from the origin, so what a large pass leaves past a
        // small one's points lies among them (a fresh relaxer's padding, zeros, far off):
        // an unmasked padding lane would count as a partner.
        let mut rng = rng::stream(5, 0, 0);
        let mut cloud = |n: usize| -> Vec<[f64; 3]> {
            (0..n)
                .map(|_| [0, 1, 2].map(|_| 20.0 + 3.0 * rng.random::<f64>()))
                .collect()
        };
        let (large, small) = (cloud(400), cloud(40));
        let wall = |p: [f64; 3]| wall_push(p, 50.0, 50.0, 0.8, |_, _| false);
        let bits = |relaxer: &mut Relaxer, points: &[[f64; 3]]| {
            let mut moves = Vec::new();
            relaxer.pass(points, points.len() / 2, 0.8, wall, &mut moves);
            let m: Vec<[u64; 3]> = moves.iter().map(|m| m.map(f64::to_bits)).collect();
            (m, relaxer.largest_overlap.to_bits())
        };
        let fresh = bits(&mut Relaxer::default(), &small);
        assert!(f64::from_bits(fresh.1) > 0.0, "the small cloud overlaps");
        let mut reused = Relaxer::default();
        bits(&mut reused, &large);
        assert_eq!(bits(&mut reused, &small), fresh);
        let mut moves = Vec::new();
        reused.pass_periodic_y(&large, 200, 0.8, 50.0, |_| [0.0; 3], &mut moves);
        bits(&mut reused, &large);
        assert_eq!(bits(&mut reused, &small), fresh);
    }

    #[test]
    fn a_random_fill_is_dense_free_of_overlaps_and_reproducible() {
        let silo = Silo::new(
            12.0,
            Some(8.0),
            14.0,
            Orifice::Slot {
                center_x: 6.0,
                half_width: 2.0,
            },
        )
        .unwrap();
        let fill = random_fill(&silo, &mut rng::stream(7, 0, 0));
        let n = fill.positions.len();
        // Solid fraction by centres in the interior box 2 d from the walls and floor, to 11 d.
        let interior = fill
            .positions
            .iter()
            .filter(|p| p[0] > 2.0 && p[0] < 10.0 && p[1] > 2.0 && p[1] < 6.0)
            .filter(|p| p[2] > 2.0 && p[2] < 11.0)
            .count();
        let phi = interior as f64 * std::f64::consts::PI / 6.0 / (8.0 * 4.0 * 9.0);
        eprintln!(
            "random fill: {n} particles, interior solid fraction {phi:.3}, {} passes, largest overlap {:.2e} d",
            fill.passes, fill.max_overlap
        );
        // Random close packing is 0.64; gravity-compacted frictionless fills land near 0.6.
        assert!((0.55..0.66).contains(&phi), "solid fraction {phi}");
        assert!(
            fill.max_overlap < 1e-3,
            "largest overlap {}",
            fill.max_overlap
        );
        for p in &fill.positions {
            assert!(p[0] >= 0.5 - 1e-3 && p[0] <= 11.5 + 1e-3 && p[1] >= 0.5 - 1e-3);
            assert!(p[1] <= 7.5 + 1e-3 && p[2] >= 0.5 - 1e-3 && p[2] <= 13.5 + 0.2);
        }
        assert_eq!(fill, random_fill(&silo, &mut rng::stream(7, 0, 0)));
    }
}
