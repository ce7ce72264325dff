//! Structure of a packing of equal spheres (or, in a 2D silo, discs): overlap badness, the
//! radial distribution g(r), a solid-fraction map on the (x, z) grid, and the fraction of
//! first-neighbour pairs that a packing keeps as it moves.
//!
//! Every length is in particle diameters `d` (so a particle has diameter 1). The box is
//! [`PackingBox`]: side walls at `x = 0` and `x = width`, in 3D walls at `y = 0` and
//! `y = thickness`, the floor at `z = 0` and a free surface on top. In 2D every centre has
//! `y = 0` and the particles are discs of diameter 1 in the x-z plane.
//!
//! All functions are pure: they read centre positions from a slice and build what they need.
//! Pair searches go through [`NeighbourGrid`], a cell list with a half stencil, so they cost
//! O(N) rather than O(N^2) (about 15 ms for the first-neighbour pairs of 50,000 particles in
//! a release build). They panic on a coordinate or cutoff that is not finite: that is a bug
//! upstream, not a packing.

use crate::model::{Needs, Request, View};
use crate::probe::{Probe, Table};
use std::f64::consts::PI;

/// Default cutoff (d) for first neighbours: 1.2.
///
/// The first minimum of g(r) in dense random packings lies near 1.2 to 1.4 d, so pairs closer
/// than 1.2 d are the touching or nearly touching first shell. In FCC the first shell is at
/// exactly 1 d and the second at sqrt(2) = 1.414 d, so 1.2 d counts exactly the 12 touching
/// neighbours there (6 in the 2D triangular lattice, whose second shell is at sqrt(3) d).
pub const FIRST_NEIGHBOUR_CUTOFF: f64 = 1.2;

/// Sub-sample points per particle in [`packing_fraction_map`] (a Fibonacci number, for the
/// Fibonacci lattice they come from).
const SUBSAMPLES: usize = 144;

/// The silo box a packing sits in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PackingBox {
    /// Width across x (d): side walls at `x = 0` and `x = width`.
    pub width: f64,
    /// Thickness across y (d) in 3D, walls at `y = 0` and `y = thickness`; `None` for a 2D silo
    /// of discs with every centre at `y = 0`.
    pub thickness: Option<f64>,
}

impl PackingBox {
    /// Number of dimensions: 2 without thickness, 3 with.
    pub fn dims(&self) -> usize {
        if self.thickness.is_some() { 3 } else { 2 }
    }

    /// Volume of one sphere, pi/6 (d^3), in 3D; area of one disc, pi/4 (d^2), in 2D.
    pub fn particle_measure(&self) -> f64 {
        if self.thickness.is_some() {
            PI / 6.0
        } else {
            PI / 4.0
        }
    }
}

/// The 13 neighbouring cells `[dx, dy, dz]` that follow a cell in storage order (x fastest,
/// then y, then z). Visiting only these, plus pairs inside the cell itself, meets every
/// unordered pair of adjacent cells exactly once.
const HALF_STENCIL: [[isize; 3]; 13] = [
    [1, 0, 0],
    [-1, 1, 0],
    [0, 1, 0],
    [1, 1, 0],
    [-1, -1, 1],
    [0, -1, 1],
    [1, -1, 1],
    [-1, 0, 1],
    [0, 0, 1],
    [1, 0, 1],
    [-1, 1, 1],
    [0, 1, 1],
    [1, 1, 1],
];

/// A cell list over a set of centres for pair searches within a cutoff no larger than its
/// cells.
///
/// The cells tile the bounding box of the centres, so any positions work (walls are not
/// needed). Positions are copied in cell order, so a search streams through memory.
#[derive(Debug, Clone)]
pub struct NeighbourGrid {
    /// Largest cutoff (d) a search may use: the cell width asked for.
    max_cutoff: f64,
    /// Actual cell width (d), at least `max_cutoff`.
    cell: f64,
    /// Corner of the first cell (d): the lowest coordinates of the centres.
    origin: [f64; 3],
    /// Cells along x, y and z.
    dims: [usize; 3],
    /// `start[c]..start[c + 1]` are cell `c`'s entries in `sorted` and `ids`.
    start: Vec<usize>,
    /// Centres (d) in cell order.
    sorted: Vec<[f64; 3]>,
    /// Index into the original slice of each entry of `sorted`.
    ids: Vec<u32>,
}

impl NeighbourGrid {
    /// Bins `positions` (particle centres, d) into cells at least `cell` (d) wide.
    ///
    /// The cells are made a hair wider (1e-6 relative) so that rounding while binning can never
    /// put two centres closer than `cell` two cells apart, and a spread-out set (more than
    /// about 8 cells per centre) gets cells a power of two wider, so memory stays O(N).
    ///
    /// # Panics
    /// If `cell` is not finite and positive, if a coordinate is not finite, or if there are
    /// `u32::MAX` or more positions.
    pub fn new(positions: &[[f64; 3]], cell: f64) -> Self {
        assert!(
            cell.is_finite() && cell > 0.0,
            "cell width must be finite and positive, got {cell}"
        );
        assert!(
            positions.len() < u32::MAX as usize,
            "at most u32::MAX - 1 positions"
        );
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in positions {
            assert!(
                p.iter().all(|v| v.is_finite()),
                "positions must be finite, got {p:?}"
            );
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        if positions.is_empty() {
            (lo, hi) = ([0.0; 3], [0.0; 3]);
        }
        let limit = (8 * positions.len() + 1024) as f64;
        // Counted in f64 so that a far outlier cannot overflow before it is caught.
        let count = |size: f64| [0, 1, 2].map(|a| ((hi[a] - lo[a]) * (1.0 / size)).floor() + 1.0);
        let mut size = cell * (1.0 + 1e-6);
        while count(size).iter().product::<f64>() > limit {
            size *= 2.0;
        }
        let dims = count(size).map(|n| n as usize);
        let inv = 1.0 / size;
        let cell_of = |p: &[f64; 3]| {
            let c = [0, 1, 2].map(|a| (((p[a] - lo[a]) * inv).floor() as usize).min(dims[a] - 1));
            (c[2] * dims[1] + c[1]) * dims[0] + c[0]
        };
        // Counting sort by cell: counts, prefix sums, then placement.
        let cells: Vec<usize> = positions.iter().map(cell_of).collect();
        let mut start = vec![0usize; dims[0] * dims[1] * dims[2] + 1];
        for &c in &cells {
            start[c + 1] += 1;
        }
        for c in 1..start.len() {
            start[c] += start[c - 1];
        }
        let mut next = start.clone();
        let mut sorted = vec![[0.0; 3]; positions.len()];
        let mut ids = vec![0u32; positions.len()];
        for (i, &c) in cells.iter().enumerate() {
            sorted[next[c]] = positions[i];
            ids[next[c]] = i as u32;
            next[c] += 1;
        }
        Self {
            max_cutoff: cell,
            cell: size,
            origin: lo,
            dims,
            start,
            sorted,
            ids,
        }
    }

    /// Actual cell width (d): at least the `cell` asked for.
    pub fn cell_size(&self) -> f64 {
        self.cell
    }

    /// Corner of the first cell (d): the lowest x, y and z among the centres.
    pub fn origin(&self) -> [f64; 3] {
        self.origin
    }

    /// Calls `visit(i, j, r)` once for every unordered pair of centres closer than `cutoff`
    /// (d), with indices `i < j` into the slice the grid was built from and their distance `r`
    /// (d). "Closer" compares squared distances: `dx^2 + dy^2 + dz^2 < cutoff^2`. Pairs come in
    /// cell order, not sorted.
    ///
    /// # Panics
    /// If `cutoff` exceeds the `cell` width the grid was built with.
    pub fn for_each_pair_within(&self, cutoff: f64, mut visit: impl FnMut(usize, usize, f64)) {
        assert!(
            cutoff <= self.max_cutoff,
            "cutoff {cutoff} exceeds the grid's cells of {}",
            self.max_cutoff
        );
        let cutoff2 = cutoff * cutoff;
        let [nx, ny, nz] = self.dims;
        let mut check = |p: usize, q: usize| {
            let (a, b) = (self.sorted[p], self.sorted[q]);
            let r2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
            if r2 < cutoff2 {
                let (i, j) = (self.ids[p] as usize, self.ids[q] as usize);
                visit(i.min(j), i.max(j), r2.sqrt());
            }
        };
        for cz in 0..nz {
            for cy in 0..ny {
                for cx in 0..nx {
                    let here = (cz * ny + cy) * nx + cx;
                    let (h0, h1) = (self.start[here], self.start[here + 1]);
                    if h0 == h1 {
                        continue;
                    }
                    for p in h0..h1 {
                        for q in p + 1..h1 {
                            check(p, q);
                        }
                    }
                    for [ox, oy, oz] in HALF_STENCIL {
                        let (x, y, z) = (
                            cx.wrapping_add_signed(ox),
                            cy.wrapping_add_signed(oy),
                            cz.wrapping_add_signed(oz),
                        );
                        // Below zero wraps to a huge value, so one comparison per axis.
                        if x >= nx || y >= ny || z >= nz {
                            continue;
                        }
                        let there = (z * ny + y) * nx + x;
                        for p in h0..h1 {
                            for q in self.start[there]..self.start[there + 1] {
                                check(p, q);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Overlap badness of Rycroft et al. (2006, 2010): `B = (1/p) sum (delta^2 / d^2)` over the
/// overlapping pairs, `delta = d - r_ij > 0` (d), `p` the number of particles; no wall term.
/// A packing without overlaps has `B = 0`, and so does an empty one.
///
/// - `positions`: particle centres (d).
pub fn badness(positions: &[[f64; 3]]) -> f64 {
    if positions.is_empty() {
        return 0.0;
    }
    // Overlapping pairs are closer than one diameter, so 1 d cells suffice.
    let grid = NeighbourGrid::new(positions, 1.0);
    let mut sum = 0.0;
    grid.for_each_pair_within(1.0, |_, _, r| sum += (1.0 - r).powi(2));
    sum / positions.len() as f64
}

/// Number of pairs closer than `r` per particle: (pairs with `r_ij < r`) / (particles). Every
/// such pair involves two particles, so a particle has on average twice this many neighbours
/// closer than `r`. With `r = 0.99` it measures how much of g(r) lies below 0.99 d (overlap by
/// more than 1 %). Zero for an empty packing or `r <= 0`.
///
/// - `positions`: particle centres (d).
/// - `r`: distance (d).
pub fn pairs_closer_than(positions: &[[f64; 3]], r: f64) -> f64 {
    if positions.is_empty() || r.is_nan() || r <= 0.0 {
        return 0.0;
    }
    let grid = NeighbourGrid::new(positions, r);
    let mut pairs = 0u64;
    grid.for_each_pair_within(r, |_, _, _| pairs += 1);
    pairs as f64 / positions.len() as f64
}

/// Width (d) of the columns in which the free surface is found: the highest centre per column.
const SURFACE_COLUMN: f64 = 1.0;

/// The interior region of a packing: a box across x and y (y ignored in 2D) from the floor up to
/// a ceiling that follows the free surface column by column (d), so that a cratered surface
/// (a silo drained from its middle) does not count empty space as packing.
#[derive(Debug, Clone)]
struct Interior {
    lo: [f64; 3],
    hi: [f64; 2],
    /// Per surface column of [`SURFACE_COLUMN`] d: the highest interior height (d).
    ceiling: Vec<f64>,
    dims: usize,
}

impl Interior {
    /// Where a ball of radius `margin` (d) about a centre lies wholly where centres can be: at
    /// least `margin + 1/2` from the side walls (and y walls in 3D) and the floor, because a
    /// wall keeps centres half a diameter away, and at least `margin` below the highest centre
    /// of every surface column within `margin` across x. `None` when that leaves nothing (or
    /// there are no particles).
    fn of(positions: &[[f64; 3]], geometry: &PackingBox, margin: f64) -> Option<Self> {
        let columns = ((geometry.width / SURFACE_COLUMN).ceil() as usize).max(1);
        let mut top = vec![f64::NEG_INFINITY; columns];
        for p in positions {
            let k = ((p[0] / SURFACE_COLUMN).max(0.0) as usize).min(columns - 1);
            top[k] = top[k].max(p[2]);
        }
        let reach = (margin / SURFACE_COLUMN).ceil() as usize;
        let ceiling: Vec<f64> = (0..columns)
            .map(|k| {
                let near = &top[k.saturating_sub(reach)..(k + reach + 1).min(columns)];
                near.iter().copied().fold(f64::INFINITY, f64::min) - margin
            })
            .collect();
        let wall = margin + 0.5;
        let (y_lo, y_hi) = match geometry.thickness {
            Some(t) => (wall, t - wall),
            None => (f64::NEG_INFINITY, f64::INFINITY),
        };
        let interior = Self {
            lo: [wall, y_lo, wall],
            hi: [geometry.width - wall, y_hi],
            ceiling,
            dims: geometry.dims(),
        };
        // `>` is false for NaN too, so a NaN bound also means no interior.
        let open = interior.hi[0] > interior.lo[0]
            && interior.hi[1] > interior.lo[1]
            && interior.measure() > 0.0;
        open.then_some(interior)
    }

    fn ceiling_at(&self, x: f64) -> f64 {
        let k = ((x / SURFACE_COLUMN).max(0.0) as usize).min(self.ceiling.len() - 1);
        self.ceiling[k]
    }

    fn contains(&self, p: &[f64; 3]) -> bool {
        (0..2).all(|a| p[a] >= self.lo[a] && p[a] <= self.hi[a])
            && p[2] >= self.lo[2]
            && p[2] <= self.ceiling_at(p[0])
    }

    /// Volume (d^3) in 3D, area (d^2) in 2D: column by column, the part of each surface
    /// column inside the side margins times its interior height.
    fn measure(&self) -> f64 {
        let base: f64 = self
            .ceiling
            .iter()
            .enumerate()
            .map(|(k, &c)| {
                let (a, b) = (k as f64 * SURFACE_COLUMN, (k + 1) as f64 * SURFACE_COLUMN);
                let width = (b.min(self.hi[0]) - a.max(self.lo[0])).max(0.0);
                width * (c - self.lo[2]).max(0.0)
            })
            .sum();
        if self.dims == 3 {
            base * (self.hi[1] - self.lo[1])
        } else {
            base
        }
    }
}

/// Number density (particles per d^3 in 3D, per d^2 in 2D) of the interior of the packing:
/// the centres at least `margin + 1/2` from the side walls (y walls in 3D) and the floor and at
/// least `margin` below the free surface (the highest centre of each 1 d column across x, within
/// `margin`), divided by the volume (area) of that region. This
/// is the `rho` that [`radial_distribution`] uses with `margin = r_max`. `None` when no centre
/// qualifies.
///
/// - `positions`: particle centres (d).
/// - `geometry`: the box.
/// - `margin`: distance (d) a centre must keep from the region where centres can be.
pub fn interior_density(positions: &[[f64; 3]], geometry: &PackingBox, margin: f64) -> Option<f64> {
    let interior = Interior::of(positions, geometry, margin)?;
    let n = positions.iter().filter(|p| interior.contains(p)).count();
    (n > 0).then(|| n as f64 / interior.measure())
}

/// Radial distribution function g(r) in bins of width `bin` (d) from 0 up to `r_max` (d),
/// as `(bin middle r (d), g)` pairs.
///
/// Centres `i` are only the interior particles (see [`interior_density`] with
/// `margin = r_max`): each one's ball of radius `r_max` lies wholly where centres can be, so no
/// shell is cut by a wall, the floor or the free surface. Partners `j` are any particles.
/// `g = count / (n_centres * rho * shell)`, with `rho` the interior number density and `shell`
/// the bin's volume `4/3 pi (r2^3 - r1^3)` in 3D or area `pi (r2^2 - r1^2)` in 2D. Because of
/// that, `rho * sum(g * shell)` over the bins below `r` is exactly the mean number of
/// neighbours closer than `r` of the interior particles (the coordination number for `r` at the
/// first minimum).
///
/// Bins that do not fit within `r_max` are dropped (`r_max` is rounded down to a whole number
/// of bins, to within 1e-9 of a bin). Empty when no particle qualifies as a centre (a packing
/// too small for `r_max`) or `bin > r_max`.
///
/// - `positions`: particle centres (d).
/// - `geometry`: the box.
/// - `r_max`: largest distance (d).
/// - `bin`: bin width (d).
///
/// # Panics
/// If `r_max` or `bin` is not finite and positive.
pub fn radial_distribution(
    positions: &[[f64; 3]],
    geometry: &PackingBox,
    r_max: f64,
    bin: f64,
) -> Vec<(f64, f64)> {
    assert!(
        r_max.is_finite() && r_max > 0.0 && bin.is_finite() && bin > 0.0,
        "r_max ({r_max}) and bin ({bin}) must be finite and positive"
    );
    let ratio = r_max / bin;
    // A whole number of bins spoilt by rounding (1.5 / 0.01 = 149.99999999999997) keeps its
    // last bin.
    let bins = if (ratio - ratio.round()).abs() < 1e-9 {
        ratio.round()
    } else {
        ratio.floor()
    } as usize;
    if bins == 0 {
        return Vec::new();
    }
    let Some(interior) = Interior::of(positions, geometry, r_max) else {
        return Vec::new();
    };
    let centre: Vec<bool> = positions.iter().map(|p| interior.contains(p)).collect();
    let n_centres = centre.iter().filter(|&&c| c).count();
    if n_centres == 0 {
        return Vec::new();
    }
    let rho = n_centres as f64 / interior.measure();
    let reach = bins as f64 * bin;
    let mut counts = vec![0u64; bins];
    NeighbourGrid::new(positions, reach).for_each_pair_within(reach, |i, j, r| {
        // A pair counts once for each of its particles that is a centre.
        let k = ((r / bin) as usize).min(bins - 1);
        counts[k] += u64::from(centre[i]) + u64::from(centre[j]);
    });
    let shell = |r1: f64, r2: f64| {
        if geometry.dims() == 3 {
            4.0 / 3.0 * PI * (r2.powi(3) - r1.powi(3))
        } else {
            PI * (r2 * r2 - r1 * r1)
        }
    };
    counts
        .iter()
        .enumerate()
        .map(|(k, &count)| {
            let (r1, r2) = (k as f64 * bin, (k + 1) as f64 * bin);
            let g = count as f64 / (n_centres as f64 * rho * shell(r1, r2));
            ((k as f64 + 0.5) * bin, g)
        })
        .collect()
}

/// Solid fraction on a regular (x, z) grid of square cells, averaged across the whole
/// thickness in 3D.
#[derive(Debug, Clone, PartialEq)]
pub struct SolidFractionMap {
    /// Cells across the width.
    pub nx: usize,
    /// Cells up from the floor.
    pub nz: usize,
    /// Cell side (d); cell `(ix, iz)` spans `x` in `[ix, ix + 1) * bin`, `z` in
    /// `[iz, iz + 1) * bin`.
    pub bin: f64,
    /// Volume of one cell column, `bin * bin * thickness` (d^3), in 3D; area `bin * bin`
    /// (d^2) in 2D.
    pub cell_measure: f64,
    /// Solid fraction of each cell, row-major with z outer: `values[iz * nx + ix]`.
    pub values: Vec<f64>,
}

impl SolidFractionMap {
    /// Solid fraction of cell `(ix, iz)`.
    ///
    /// # Panics
    /// If `ix >= nx` or `iz >= nz`.
    pub fn cell(&self, ix: usize, iz: usize) -> f64 {
        assert!(
            ix < self.nx && iz < self.nz,
            "cell ({ix}, {iz}) is off the grid"
        );
        self.values[iz * self.nx + ix]
    }

    /// Solid fraction of the cell containing `(x, z)` (d); `None` off the grid.
    pub fn at(&self, x: f64, z: f64) -> Option<f64> {
        let (fx, fz) = ((x / self.bin).floor(), (z / self.bin).floor());
        let inside = fx >= 0.0 && fx < self.nx as f64 && fz >= 0.0 && fz < self.nz as f64;
        inside.then(|| self.cell(fx as usize, fz as usize))
    }

    /// Centre `(x, z)` (d) of cell `(ix, iz)`.
    pub fn cell_centre(&self, ix: usize, iz: usize) -> (f64, f64) {
        ((ix as f64 + 0.5) * self.bin, (iz as f64 + 0.5) * self.bin)
    }

    /// Solid volume (d^3; area d^2 in 2D) on the grid: the values times the cell measure.
    pub fn total(&self) -> f64 {
        self.values.iter().sum::<f64>() * self.cell_measure
    }
}

/// Inverse of a continuous increasing `cdf` on `[-1, 1]` at `u` in `(0, 1)`, by bisection
/// (64 halvings of the interval reach below f64 resolution).
fn inverse_cdf(cdf: impl Fn(f64) -> f64, u: f64) -> f64 {
    let (mut lo, mut hi) = (-1.0f64, 1.0f64);
    for _ in 0..64 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < u {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// CDF on `[-1, 1]` of the semicircle density `(2 / pi) sqrt(1 - t^2)`: where a chord of the
/// unit disc cuts off that fraction of its area.
fn semicircle_cdf(t: f64) -> f64 {
    0.5 + (t * (1.0 - t * t).max(0.0).sqrt() + t.asin()) / PI
}

/// CDF on `[-1, 1]` of `t = x / R` for a particle of radius `R` seen along y: the fraction of
/// it with `x < t R`. A sphere's cap `(1 + t)^2 (2 - t) / 4` in 3D, a disc's segment (the
/// semicircle CDF) in 2D. By symmetry z has the same distribution.
fn marginal_cdf(dims: usize, t: f64) -> f64 {
    if dims == 3 {
        (1.0 + t).powi(2) * (2.0 - t) / 4.0
    } else {
        semicircle_cdf(t)
    }
}

/// Offsets `(x, z)` (d) of the `m` fixed points that stand for one particle of diameter 1 in
/// [`packing_fraction_map`]: a disc in 2D, in 3D a sphere seen along y.
///
/// A column average through the whole thickness sees only a sphere's x-z projection, whose
/// density is the sphere's chord length along y, so in 3D the points sample that projected
/// density (as sampling the ball uniformly and dropping y would). Construction:
/// 1. the `m`-point Fibonacci lattice `((k + 1/2) / m, frac((k + 1/2) f / m))` of the unit
///    square, `f` the Fibonacci number before `m`, spreads points evenly in 2D;
/// 2. the Rosenblatt transform carries it into the disc with the right density: the first
///    coordinate through the inverse CDF of x, the second through that of z given x;
/// 3. along each axis in turn, the values are replaced by the exact quantiles
///    `R F^-1((rank + 1/2) / m)` in the same order. This keeps the 2D arrangement but makes x
///    and z both exactly stratified: any plane `x = c` or `z = c` splits the points within half
///    a point (`1/(2m)` of the volume) of the exact split (step 2 alone leaves z about 5 times
///    worse).
///
/// The set is symmetric under `(x, z) -> (-x, -z)` (the lattice is, under `(u, v) ->
/// (1 - u, 1 - v)`); the halves are built as exact mirror images, so the centroid is exactly
/// the particle's centre and a particle centred on a cell boundary splits exactly in half.
///
/// `m` must be an even Fibonacci number (144 in use; finer sets in the tests).
fn subsample_offsets(dims: usize, m: usize) -> Vec<[f64; 2]> {
    let (mut before, mut fib) = (1usize, 1usize);
    while fib < m {
        (before, fib) = (fib, before + fib);
    }
    assert!(
        fib == m && m.is_multiple_of(2),
        "{m} is not an even Fibonacci number"
    );
    let radius = 0.5;
    let mut points: Vec<[f64; 2]> = (0..m / 2)
        .flat_map(|k| {
            let u = (k as f64 + 0.5) / m as f64;
            let v = ((k as f64 + 0.5) * before as f64 / m as f64).fract();
            let t = inverse_cdf(|t| marginal_cdf(dims, t), u);
            // z given x: in 3D the semicircle over the section's chord, in 2D uniform on it.
            let s = if dims == 3 {
                inverse_cdf(semicircle_cdf, v)
            } else {
                2.0 * v - 1.0
            };
            let chord = (1.0 - t * t).max(0.0).sqrt();
            let (x, z) = (radius * t, radius * chord * s);
            [[x, z], [-x, -z]]
        })
        .collect();
    // Quantiles, the upper half mirrored from the lower so that mirror images stay exact.
    let lower: Vec<f64> = (0..m / 2)
        .map(|k| radius * inverse_cdf(|t| marginal_cdf(dims, t), (k as f64 + 0.5) / m as f64))
        .collect();
    let quantiles: Vec<f64> = lower
        .iter()
        .copied()
        .chain(lower.iter().rev().map(|q| -q))
        .collect();
    for axis in [0, 1] {
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|&i, &j| points[i][axis].total_cmp(&points[j][axis]));
        for (&i, &q) in order.iter().zip(&quantiles) {
            points[i][axis] = q;
        }
    }
    points
}

/// Solid fraction map: on square cells of side about `bin` (d) from the floor up to `height`
/// (d), the volume of sphere inside each cell column (through the whole thickness) over the
/// column's volume `bin * bin * thickness`; in 2D the area of disc over `bin * bin`.
///
/// The cells tile the width, as the velocity profiles' do: `nx = round(width / bin)` (at
/// least 1) and the side is `width / nx`; `nz` rows cover `height` (the last may reach above
/// it). Each particle is split between cells smoothly, not by its centre: it is sampled by a
/// fixed set of 144 points (see `subsample_offsets`), each carrying 1/144 of its volume, so
/// the total over a grid that holds every particle is exactly `N * pi/6` (`N * pi/4` in 2D)
/// up to rounding. A cell face splits each particle it cuts within 1/288 of the particle's
/// volume of the exact split; over a cell, measured against an 18 times finer set, that
/// leaves up to about 1e-2 in the solid fraction with 1 d cells and 3e-3 with 2 d cells (on
/// lattices, where the errors of the cut particles add up coherently; see the tests). Solid
/// beyond the walls, below the floor or above the grid is dropped. Cells at the walls read
/// lower, because a wall keeps particles half a diameter away: that is the packing, not an
/// artefact.
///
/// - `positions`: particle centres (d).
/// - `geometry`: the box.
/// - `bin`: requested cell side (d); 1 d matches the default velocity grid.
/// - `height`: top of the grid (d); `None` for the top of the particles (highest centre plus
///   1/2; zero rows when there are no particles).
///
/// # Panics
/// If `bin`, the width or the thickness is not finite and positive.
pub fn packing_fraction_map(
    positions: &[[f64; 3]],
    geometry: &PackingBox,
    bin: f64,
    height: Option<f64>,
) -> SolidFractionMap {
    let offsets = subsample_offsets(geometry.dims(), SUBSAMPLES);
    fraction_map_sampled(positions, geometry, bin, height, &offsets)
}

/// [`packing_fraction_map`] with the sub-sample `offsets` given (the tests compare against
/// finer sets).
fn fraction_map_sampled(
    positions: &[[f64; 3]],
    geometry: &PackingBox,
    bin: f64,
    height: Option<f64>,
    offsets: &[[f64; 2]],
) -> SolidFractionMap {
    assert!(
        bin.is_finite() && bin > 0.0,
        "bin must be finite and positive, got {bin}"
    );
    assert!(
        geometry.width.is_finite() && geometry.width > 0.0,
        "width must be finite and positive, got {}",
        geometry.width
    );
    if let Some(t) = geometry.thickness {
        assert!(
            t.is_finite() && t > 0.0,
            "thickness must be finite and positive, got {t}"
        );
    }
    let nx = ((geometry.width / bin).round() as usize).max(1);
    let side = geometry.width / nx as f64;
    let top = height.unwrap_or_else(|| {
        positions
            .iter()
            .map(|p| p[2] + 0.5)
            .fold(f64::NEG_INFINITY, f64::max)
    });
    let nz = if top > 0.0 {
        (top / side).ceil() as usize
    } else {
        0
    };
    // Points are counted, not weights summed: integer counts are exact, so the total is
    // N * V up to a few roundings in the final scaling.
    let mut counts = vec![0u64; nx * nz];
    let inv = 1.0 / side;
    for p in positions {
        for o in offsets {
            let (x, z) = (p[0] + o[0], p[2] + o[1]);
            // NaN fails these comparisons and is dropped. On non-negative values truncation is
            // floor (and cheaper: floor is a library call on baseline x86-64); a huge value
            // saturates and fails the bound below.
            if x >= 0.0 && z >= 0.0 {
                let (ix, iz) = ((x * inv) as usize, (z * inv) as usize);
                if ix < nx && iz < nz {
                    counts[iz * nx + ix] += 1;
                }
            }
        }
    }
    let cell_measure = side * side * geometry.thickness.unwrap_or(1.0);
    let per_point = geometry.particle_measure() / offsets.len() as f64 / cell_measure;
    SolidFractionMap {
        nx,
        nz,
        bin: side,
        cell_measure,
        values: counts.iter().map(|&c| c as f64 * per_point).collect(),
    }
}

/// Every pair of particles closer than `cutoff` (d), as indices `(i, j)` into `positions` with
/// `i < j`, sorted. Record them at the start with [`FIRST_NEIGHBOUR_CUTOFF`] and give them
/// later to [`fraction_kept`].
///
/// - `positions`: particle centres (d).
/// - `cutoff`: distance (d); pairs with `r^2 < cutoff^2` count.
///
/// # Panics
/// If `cutoff` is not finite and positive, or there are `u32::MAX` or more positions.
pub fn neighbour_pairs(positions: &[[f64; 3]], cutoff: f64) -> Vec<(u32, u32)> {
    let mut pairs = Vec::new();
    NeighbourGrid::new(positions, cutoff)
        .for_each_pair_within(cutoff, |i, j, _| pairs.push((i as u32, j as u32)));
    pairs.sort_unstable();
    pairs
}

/// Fraction of a packing's neighbour pairs that it keeps: of the `pairs` whose two particles
/// are both still present, the fraction still closer than `cutoff` (d). NaN when no pair has
/// both particles present.
///
/// - `pairs`: index pairs recorded earlier, e.g. by [`neighbour_pairs`].
/// - `now`: the current centre (d) of a particle, `None` once it has left (drained).
/// - `cutoff`: distance (d); pairs with `r^2 < cutoff^2` are kept (use the cutoff the pairs
///   were recorded with).
pub fn fraction_kept(
    pairs: &[(u32, u32)],
    now: impl Fn(u32) -> Option<[f64; 3]>,
    cutoff: f64,
) -> f64 {
    let cutoff2 = cutoff * cutoff;
    let (mut present, mut kept) = (0u64, 0u64);
    for &(i, j) in pairs {
        if let (Some(a), Some(b)) = (now(i), now(j)) {
            present += 1;
            let r2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
            kept += u64::from(r2 < cutoff2);
        }
    }
    if present == 0 {
        f64::NAN
    } else {
        kept as f64 / present as f64
    }
}

/// Distance (d) below which a pair counts as an unphysical overlap in the probe's summary:
/// Rycroft et al. (2006) find g(r) zero below about 0.99 d in relaxed packings and in DEM.
pub const CLOSE_PAIR: f64 = 0.99;
/// Largest distance (d) and bin width (d) of the probe's g(r).
const G_MAX: f64 = 3.0;
const G_BIN: f64 = 0.02;
/// Margin (d) from walls, floor and free surface of the region the bulk solid fraction is
/// measured in.
const INTERIOR_MARGIN: f64 = 2.0;

/// The packing's structure at snapshots of drained volume, as one long table `packing` with
/// columns `quantity, snapshot, drained, x [d], z [d], value`:
/// - every snapshot: `badness` (B), `close_pairs` (pairs closer than [`CLOSE_PAIR`] per
///   particle), `kept` (fraction of the first-neighbour pairs at the start still within
///   [`FIRST_NEIGHBOUR_CUTOFF`]), `solid_fraction` (interior) and `particles`, with x, z empty;
/// - the start and the last snapshot: `g` (x = r) and `phi` (the solid-fraction map, x and z
///   the cell centre).
///
/// Snapshot 0 is the start, snapshot `k` of `1..snapshots` is due at `k / snapshots` of the
/// run's target drained volume (taken after the first step that reaches it; a step that passes
/// several due points takes the last of them, the others are left out), and snapshot
/// `snapshots` is the end of the run, whatever stopped it.
pub struct PackingProbe {
    geometry: PackingBox,
    total: f64,
    snapshots: usize,
    /// The index of the next snapshot due (after the start).
    taken: usize,
    bin: f64,
    start_pairs: Vec<(u32, u32)>,
    rows: Vec<(String, usize, f64, f64, f64, f64)>,
}

impl PackingProbe {
    /// A probe of a packing in `geometry` over a run draining `total` particle volumes,
    /// `snapshots` after the start, maps with cells `bin` (d) wide.
    pub fn new(geometry: PackingBox, total: f64, snapshots: usize, bin: f64) -> Self {
        Self {
            geometry,
            total,
            snapshots,
            taken: 0,
            bin,
            start_pairs: Vec::new(),
            rows: Vec::new(),
        }
    }

    /// Present particles: ids and positions (d).
    fn gather(view: &View<'_>) -> (Vec<u32>, Vec<[f64; 3]>) {
        let Some(set) = view.particles else {
            return (Vec::new(), Vec::new());
        };
        (0..set.count())
            .filter_map(|id| set.position(id).map(|p| (id as u32, [p.x, p.y, p.z])))
            .unzip()
    }

    /// Takes snapshot `index` of the view; `full` adds g(r) and the map.
    fn snapshot(&mut self, view: &View<'_>, index: usize, full: bool) {
        let (ids, positions) = Self::gather(view);
        let drained = view.drained;
        if index == 0 {
            self.start_pairs = neighbour_pairs(&positions, FIRST_NEIGHBOUR_CUTOFF)
                .into_iter()
                .map(|(i, j)| (ids[i as usize], ids[j as usize]))
                .collect();
        }
        let kept = {
            let set = view.particles;
            fraction_kept(
                &self.start_pairs,
                |id| {
                    set.and_then(|s| s.position(id as usize))
                        .map(|p| [p.x, p.y, p.z])
                },
                FIRST_NEIGHBOUR_CUTOFF,
            )
        };
        let phi = interior_density(&positions, &self.geometry, INTERIOR_MARGIN)
            .map_or(f64::NAN, |rho| rho * self.geometry.particle_measure());
        for (quantity, value) in [
            ("badness", badness(&positions)),
            ("close_pairs", pairs_closer_than(&positions, CLOSE_PAIR)),
            ("kept", kept),
            ("solid_fraction", phi),
            ("particles", positions.len() as f64),
        ] {
            self.rows
                .push((quantity.into(), index, drained, f64::NAN, f64::NAN, value));
        }
        if full {
            for (r, g) in radial_distribution(&positions, &self.geometry, G_MAX, G_BIN) {
                self.rows.push(("g".into(), index, drained, r, f64::NAN, g));
            }
            let map = packing_fraction_map(&positions, &self.geometry, self.bin, None);
            for iz in 0..map.nz {
                for ix in 0..map.nx {
                    let (x, z) = map.cell_centre(ix, iz);
                    self.rows
                        .push(("phi".into(), index, drained, x, z, map.cell(ix, iz)));
                }
            }
        }
    }
}

impl Probe for PackingProbe {
    fn request(&self) -> Request {
        Request {
            needs: Needs::PACKING,
            ..Request::default()
        }
    }

    fn start(&mut self, view: &View<'_>) {
        self.snapshot(view, 0, true);
        self.taken = 1;
    }

    fn observe(&mut self, view: &View<'_>) {
        // The last due point this step has reached; the end waits for finish.
        let reached = (view.drained / self.total * self.snapshots as f64).floor();
        let due = (reached.max(0.0) as usize).min(self.snapshots - 1);
        if due >= self.taken {
            self.snapshot(view, due, false);
            self.taken = due + 1;
        }
    }

    fn finish(&mut self, view: &View<'_>) -> Table {
        self.snapshot(view, self.snapshots, true);
        let mut table = Table::new(
            "packing",
            &["quantity", "snapshot", "drained", "x [d]", "z [d]", "value"],
        );
        for (q, index, drained, x, z, v) in &self.rows {
            let cell = |v: f64| {
                if v.is_nan() {
                    String::new()
                } else {
                    v.to_string()
                }
            };
            table.rows.push(vec![
                q.clone(),
                index.to_string(),
                drained.to_string(),
                cell(*x),
                cell(*z),
                v.to_string(),
            ]);
        }
        table
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// A fixed set of particles, all present, for driving the probe.
    struct Fixed(Vec<[f64; 3]>);

    impl crate::model::ParticleSet for Fixed {
        fn count(&self) -> usize {
            self.0.len()
        }
        fn position(&self, id: usize) -> Option<nalgebra::Point3<f64>> {
            Some(nalgebra::Point3::from(self.0[id]))
        }
        fn origin(&self, id: usize) -> nalgebra::Point3<f64> {
            nalgebra::Point3::from(self.0[id])
        }
        fn returns(&self, _: usize) -> u32 {
            0
        }
    }

    #[test]
    fn the_probe_takes_its_snapshots_by_index() {
        let set = Fixed(fcc([3, 3, 3], FCC_SPACING, [0.5; 3]));
        let view = |drained: f64| View {
            drained,
            field: None,
            tracers: &[],
            moves: &[],
            particles: Some(&set),
        };
        // Target 4 particle volumes, 4 snapshots: 1, 2, 3 due at 1, 2, 3; 4 is the end.
        let mut probe = PackingProbe::new(
            PackingBox {
                width: 5.0,
                thickness: Some(5.0),
            },
            4.0,
            4,
            1.0,
        );
        probe.start(&view(0.0));
        // Not yet due; then a step past both 1 and 2 takes 2 only; 3 once; the end at finish.
        for drained in [0.5, 2.6, 2.9, 3.1, 3.5] {
            probe.observe(&view(drained));
        }
        let table = probe.finish(&view(4.0));
        let snapshots: Vec<(String, String)> = table
            .rows
            .iter()
            .filter(|r| r[0] == "badness")
            .map(|r| (r[1].clone(), r[2].clone()))
            .collect();
        let expected = [("0", "0"), ("2", "2.6"), ("3", "3.1"), ("4", "4")];
        assert_eq!(
            snapshots,
            expected
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .to_vec()
        );
        // g and the map at the start and the end only.
        let full: std::collections::BTreeSet<&str> = table
            .rows
            .iter()
            .filter(|r| r[0] == "phi")
            .map(|r| r[1].as_str())
            .collect();
        assert_eq!(full.into_iter().collect::<Vec<_>>(), vec!["0", "4"]);
    }

    /// FCC sites: `cells` cubic cells of side `sqrt(2) * spacing` (nearest neighbours at
    /// `spacing`), 4 sites each, the lowest site at `offset`.
    fn fcc(cells: [usize; 3], spacing: f64, offset: [f64; 3]) -> Vec<[f64; 3]> {
        let a = 2f64.sqrt() * spacing;
        let basis = [
            [0.0, 0.0, 0.0],
            [0.5, 0.5, 0.0],
            [0.5, 0.0, 0.5],
            [0.0, 0.5, 0.5],
        ];
        let mut out = Vec::new();
        for k in 0..cells[2] {
            for j in 0..cells[1] {
                for i in 0..cells[0] {
                    for b in basis {
                        let cell = [i, j, k];
                        out.push([0, 1, 2].map(|ax| offset[ax] + (cell[ax] as f64 + b[ax]) * a));
                    }
                }
            }
        }
        out
    }

    /// Triangular lattice of spacing 1 in the x-z plane: `rows` rows `sqrt(3)/2` apart of
    /// `per_row` discs, odd rows shifted by 1/2, the first disc at `offset` (x, z).
    fn triangular(rows: usize, per_row: usize, offset: [f64; 2]) -> Vec<[f64; 3]> {
        let row_gap = 3f64.sqrt() / 2.0;
        (0..rows)
            .flat_map(|r| {
                let shift = if r % 2 == 1 { 0.5 } else { 0.0 };
                (0..per_row).map(move |m| {
                    [
                        offset[0] + m as f64 + shift,
                        0.0,
                        offset[1] + r as f64 * row_gap,
                    ]
                })
            })
            .collect()
    }

    /// How many pairs each particle is in.
    fn degrees(n: usize, pairs: &[(u32, u32)]) -> Vec<usize> {
        let mut degree = vec![0; n];
        for &(i, j) in pairs {
            degree[i as usize] += 1;
            degree[j as usize] += 1;
        }
        degree
    }

    fn relative(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    /// Volume (3D) or area (2D) of the shell between `r1` and `r2`, as the module uses.
    fn shell(dims: usize, r1: f64, r2: f64) -> f64 {
        if dims == 3 {
            4.0 / 3.0 * PI * (r2.powi(3) - r1.powi(3))
        } else {
            PI * (r2 * r2 - r1 * r1)
        }
    }

    // Nearest neighbours at 1 + 1e-9 rather than 1: at exactly 1 the computed distances of
    // about half the pairs round to just below 1 and give a badness of ~1e-30, not 0.
    const FCC_SPACING: f64 = 1.0 + 1e-9;

    #[test]
    fn a_cratered_surface_does_not_dilute_the_interior_density() {
        // Uniform random centres at density 1 per d^3 in a 60 x 10 x 60 d box, with a V-shaped
        // crater cut into the top as a silo drained from its middle leaves it. The interior
        // follows the surface column by column, so its density stays 1, where one flat ceiling
        // at the highest centre would count the crater as packing (about 0.6). About 8,000
        // centres fall in the interior (Poisson), so the estimate's relative standard deviation
        // is 1.1 %: 7 % is over 6 sigma, a false failure rarer than 1e-8.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let (w, t, h) = (60.0, 10.0, 60.0);
        let positions: Vec<[f64; 3]> = (0..(w * t * h) as usize)
            .map(|_| [w, t, h].map(|e| e * rng.random::<f64>()))
            .filter(|p| p[2] <= 0.25 * h + 1.5 * (p[0] - w / 2.0).abs())
            .collect();
        let geometry = PackingBox {
            width: w,
            thickness: Some(t),
        };
        let rho = interior_density(&positions, &geometry, 2.0).unwrap();
        assert!((rho - 1.0).abs() < 0.07, "density {rho}");
    }

    #[test]
    fn fcc_block_has_no_overlap_and_twelve_first_neighbours() {
        let cells = 6;
        let positions = fcc([cells; 3], FCC_SPACING, [0.5; 3]);
        assert_eq!(badness(&positions), 0.0);
        assert_eq!(pairs_closer_than(&positions, 0.99), 0.0);
        let pairs = neighbour_pairs(&positions, FIRST_NEIGHBOUR_CUTOFF);
        assert!(pairs.windows(2).all(|w| w[0] < w[1]), "sorted, no repeats");
        assert!(pairs.iter().all(|&(i, j)| i < j));
        // A site at least half a cubic cell (the largest offset of a first neighbour along an
        // axis) inside every face of the block has all 12 of its neighbours present.
        let a = 2f64.sqrt() * FCC_SPACING;
        let (lo, hi) = (0.5 + 0.5 * a - 1e-6, 0.5 + (cells as f64 - 1.0) * a + 1e-6);
        let degree = degrees(positions.len(), &pairs);
        let mut interior = 0;
        for (p, &d) in positions.iter().zip(&degree) {
            assert!(d <= 12);
            if p.iter().all(|&v| v >= lo && v <= hi) {
                assert_eq!(d, 12, "interior site {p:?}");
                interior += 1;
            }
        }
        // Half-cell indices 1..=2 cells - 2 on each axis, half of them sites.
        assert_eq!(interior, (2 * cells - 2).pow(3) / 2);
    }

    #[test]
    fn fcc_radial_distribution_counts_the_shells_exactly() {
        let cells = 8;
        let a = 2f64.sqrt() * FCC_SPACING;
        let positions = fcc([cells; 3], FCC_SPACING, [0.5; 3]);
        // Walls touching the outermost particles.
        let side = 1.0 + (cells as f64 - 0.5) * a;
        let geometry = PackingBox {
            width: side,
            thickness: Some(side),
        };
        let (r_max, bin) = (1.5, 0.01);
        let g = radial_distribution(&positions, &geometry, r_max, bin);
        assert_eq!(g.len(), 150);
        for (k, &(r, _)) in g.iter().enumerate() {
            assert!(relative(r, (k as f64 + 0.5) * bin) < 1e-12);
        }
        // Nothing closer than 0.99 d, the first shell all in the bin [1.00, 1.01) that holds
        // 1.0 (and 1.0 + 1e-9), then nothing up to the second shell at sqrt(2).
        let nonzero: Vec<usize> = (0..g.len()).filter(|&k| g[k].1 != 0.0).collect();
        assert_eq!(nonzero, vec![100, (a / bin) as usize]);
        assert!(g[..99].iter().all(|&(_, v)| v == 0.0));
        // rho * integral of g over shells up to 1.2 d is the mean number of neighbours within
        // 1.2 d of the centres, all of which are interior: 12, up to rounding.
        let rho = interior_density(&positions, &geometry, r_max).expect("centres");
        let coordination: f64 = (0..120)
            .map(|k| rho * g[k].1 * shell(3, k as f64 * bin, (k + 1) as f64 * bin))
            .sum();
        assert!(relative(coordination, 12.0) < 1e-9, "{coordination}");
    }

    #[test]
    fn badness_of_overlapping_pairs() {
        let two = [[0.0, 0.0, 0.0], [0.9, 0.0, 0.0]];
        assert!(relative(badness(&two), 0.01 / 2.0) < 1e-12);
        let three = [[0.0, 0.0, 0.0], [0.9, 0.0, 0.0], [1.8, 0.0, 0.0]];
        assert!(relative(badness(&three), 2.0 * 0.01 / 3.0) < 1e-12);
        assert!(relative(pairs_closer_than(&three, 0.99), 2.0 / 3.0) < 1e-15);
        // Touching (r = 1 exactly) is no overlap.
        assert_eq!(badness(&[[0.0; 3], [0.0, 0.0, 1.0]]), 0.0);
    }

    /// Every pair `(i, j, r)` with `i < j` and `r^2 < cutoff^2`, by checking them all.
    fn brute_force(positions: &[[f64; 3]], cutoff: f64) -> Vec<(usize, usize, f64)> {
        let mut out = Vec::new();
        for i in 0..positions.len() {
            for j in i + 1..positions.len() {
                let (a, b) = (positions[i], positions[j]);
                let r2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
                if r2 < cutoff * cutoff {
                    out.push((i, j, r2.sqrt()));
                }
            }
        }
        out
    }

    fn grid_matches_brute_force(dims: usize) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        // About one point per d^3 (d^2 in 2D).
        let side = if dims == 3 { 12.5 } else { 44.7 };
        let mut draw = |scale: f64| scale * rng.random::<f64>();
        for (cell, cutoff) in [(1.0, 1.0), (1.0, 0.7), (1.3, 1.3)] {
            let mut positions: Vec<[f64; 3]> = vec![[0.0; 3]];
            while positions.len() < 1800 {
                let y = if dims == 3 { draw(side) } else { 0.0 };
                positions.push([draw(side), y, draw(side)]);
            }
            // The point at the origin pins the grid's first cell corner at 0, so the cell
            // boundaries are the multiples of the cell size.
            let size = NeighbourGrid::new(&positions, cell).cell_size();
            let on_boundary = |k: f64| (k * size).min(side);
            while positions.len() < 2000 {
                let (kx, ky, kz) = (draw(10.0).floor(), draw(10.0).floor(), draw(10.0).floor());
                let y = if dims == 3 { on_boundary(ky) } else { 0.0 };
                // A point on a boundary in every axis, one on an x boundary only, and a pair
                // exactly one cell size apart across a boundary.
                positions.push([on_boundary(kx), y, on_boundary(kz)]);
                positions.push([on_boundary(kx), y, draw(side)]);
                positions.push([on_boundary(kx + 1.0), y, on_boundary(kz)]);
                // A pair exactly `cutoff` apart where that is exact (integer coordinates and
                // cutoff 1): not closer than the cutoff, so not a pair.
                positions.push([kx, y, kz]);
                positions.push([kx + 1.0, y, kz]);
            }
            let grid = NeighbourGrid::new(&positions, cell);
            assert_eq!(grid.cell_size(), size);
            assert_eq!(grid.origin(), [0.0; 3]);
            let mut found = Vec::new();
            grid.for_each_pair_within(cutoff, |i, j, r| found.push((i, j, r)));
            found.sort_by_key(|a| (a.0, a.1));
            let expected = brute_force(&positions, cutoff);
            assert!(
                expected.len() > 1000,
                "{dims}D, cutoff {cutoff}: too few pairs to test"
            );
            assert_eq!(found, expected, "{dims}D, cell {cell}, cutoff {cutoff}");
        }
    }

    #[test]
    fn grid_pairs_match_brute_force_in_3d() {
        grid_matches_brute_force(3);
    }

    #[test]
    fn grid_pairs_match_brute_force_in_2d() {
        grid_matches_brute_force(2);
    }

    #[test]
    fn fifty_thousand_particles() {
        // 23 x 23 x 24 FCC cells, 50,784 sites. Along each of the 6 first-neighbour directions
        // (a diagonal in the plane of axes a and b) the pairs are the half-cell indices with
        // room for the step: (2 n_a - 1)(2 n_b - 1)(2 n_c) / 2, two diagonals per plane.
        let n = [23, 23, 24];
        let positions = fcc(n, FCC_SPACING, [0.5; 3]);
        assert_eq!(positions.len(), 50_784);
        let per_plane = |a: usize, b: usize, c: usize| 2 * (2 * n[a] - 1) * (2 * n[b] - 1) * n[c];
        let expected = per_plane(0, 1, 2) + per_plane(0, 2, 1) + per_plane(1, 2, 0);
        assert_eq!(
            neighbour_pairs(&positions, FIRST_NEIGHBOUR_CUTOFF).len(),
            expected
        );
        assert_eq!(badness(&positions), 0.0);
    }

    #[test]
    fn grid_survives_a_far_outlier() {
        let positions = [[0.0; 3], [0.5, 0.0, 0.0], [1e12, 1e12, 1e12]];
        let grid = NeighbourGrid::new(&positions, 1.0);
        assert!(grid.cell_size() > 1e6);
        let mut found = Vec::new();
        grid.for_each_pair_within(1.0, |i, j, r| found.push((i, j, r)));
        assert_eq!(found, vec![(0, 1, 0.5)]);
    }

    /// Uniform random points at one per d^3 (d^2 in 2D) in a box of side `side` (thickness
    /// `side` in 3D), `r_max` being the radius g(r) will use: exactly one per unit volume in
    /// the interior region that `radial_distribution` takes its centres from and exactly one
    /// per unit volume in the rest, the highest a row at `z = side` exactly, one in every
    /// surface column (which fixes the interior's top). Returns the points, the box, and the number in the interior and in
    /// the rest.
    fn poisson_box(dims: usize, side: f64, r_max: f64) -> (Vec<[f64; 3]>, PackingBox, f64, f64) {
        let geometry = PackingBox {
            width: side,
            thickness: (dims == 3).then_some(side),
        };
        let wall = r_max + 0.5;
        let inside = |p: &[f64; 3]| {
            let y_ok = dims == 2 || (p[1] >= wall && p[1] <= side - wall);
            p[0] >= wall && p[0] <= side - wall && y_ok && p[2] >= wall && p[2] <= side - r_max
        };
        let across = side - 2.0 * wall;
        let interior_volume = across.powi(dims as i32 - 1) * (side - r_max - wall);
        let (n_in, n_out) = (interior_volume, side.powi(dims as i32) - interior_volume);
        assert!(
            n_in.fract() == 0.0 && n_out.fract() == 0.0,
            "whole numbers of points"
        );
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let y_top = if dims == 3 { side / 2.0 } else { 0.0 };
        // One point at the top of every 1 d surface column: the free surface is flat.
        let mut positions: Vec<[f64; 3]> = (0..side as usize)
            .map(|k| [k as f64 + 0.5, y_top, side])
            .collect();
        let (mut got_in, mut got_out) = (0.0, positions.len() as f64);
        while got_in < n_in || got_out < n_out {
            let x = side * rng.random::<f64>();
            let y = if dims == 3 {
                side * rng.random::<f64>()
            } else {
                0.0
            };
            let p = [x, y, side * rng.random::<f64>()];
            let (counter, limit) = if inside(&p) {
                (&mut got_in, n_in)
            } else {
                (&mut got_out, n_out)
            };
            if *counter < limit {
                *counter += 1.0;
                positions.push(p);
            }
        }
        (positions, geometry, n_in, n_out)
    }

    fn poisson_g_is_flat(dims: usize, side: f64) {
        let (r_max, bin) = (2.5, 0.1);
        let (positions, geometry, n_in, n_out) = poisson_box(dims, side, r_max);
        assert_eq!(interior_density(&positions, &geometry, r_max), Some(1.0));
        let g = radial_distribution(&positions, &geometry, r_max, bin);
        assert_eq!(g.len(), 25);
        // Given the construction, each interior centre sees the other n_in - 1 interior points
        // spread uniformly over the interior and n_out - 1 random exterior ones over the rest
        // (the fixed top points are never within r_max of a centre), so E[g] lies between
        // 1 - 1/n_in - 1/n_out and 1: that is the finite-size correction. The count in a bin
        // is a sum over pairs in a thin shell, as good as Poisson in the number of pairs, but
        // a pair of two centres counts twice, so its variance is at most 2 * expected. The
        // first two bins expect too few counts for a normal approximation and are skipped;
        // the others expect more than 2,000 (3D) or 3,000 (2D), where the count is normal to
        // well within a factor 2 in the tail at 6 sigma, so a bin strays past 6 sigma with
        // probability below 2 * 2e-9. Over 23 bins and two tests that is below 2e-7, so a
        // false failure (another seed, another platform's rounding) is rarer than 1e-6.
        let finite_size = 1.0 / n_in + 1.0 / n_out;
        for (k, &(r, value)) in g.iter().enumerate().skip(2) {
            let expected = n_in * shell(dims, k as f64 * bin, (k + 1) as f64 * bin);
            let tolerance = 6.0 * (2.0 * expected).sqrt() / expected + finite_size;
            assert!(
                (value - 1.0).abs() <= tolerance,
                "{dims}D: g({r}) = {value}, tolerance {tolerance}"
            );
        }
    }

    #[test]
    fn poisson_points_have_flat_g_in_3d() {
        poisson_g_is_flat(3, 36.0);
    }

    #[test]
    fn poisson_points_have_flat_g_in_2d() {
        poisson_g_is_flat(2, 150.0);
    }

    #[test]
    fn too_small_or_empty_packings_give_no_nan() {
        let geometry = PackingBox {
            width: 4.0,
            thickness: Some(4.0),
        };
        let few = fcc([2; 3], FCC_SPACING, [0.5; 3]);
        assert!(radial_distribution(&few, &geometry, 2.0, 0.1).is_empty());
        assert!(radial_distribution(&[], &geometry, 1.0, 0.1).is_empty());
        assert!(radial_distribution(&few, &geometry, 0.05, 0.1).is_empty());
        assert_eq!(interior_density(&few, &geometry, 2.0), None);
        assert_eq!(badness(&[]), 0.0);
        assert_eq!(pairs_closer_than(&[], 1.0), 0.0);
        assert!(neighbour_pairs(&[], 1.2).is_empty());
        let map = packing_fraction_map(&[], &geometry, 1.0, None);
        assert_eq!((map.nx, map.nz, map.values.len()), (4, 0, 0));
        assert!(fraction_kept(&[], |_| None, 1.2).is_nan());
    }

    #[test]
    fn subsample_points_are_stratified_centred_and_inside() {
        for dims in [2, 3] {
            let points = subsample_offsets(dims, SUBSAMPLES);
            assert_eq!(points.len(), SUBSAMPLES);
            assert!(points.iter().all(|p| p[0].hypot(p[1]) < 0.5));
            for axis in 0..2 {
                assert_eq!(points.iter().map(|p| p[axis]).sum::<f64>(), 0.0);
                // The worst split by a plane `axis = c` is just below or above a point.
                let mut values: Vec<f64> = points.iter().map(|p| p[axis]).collect();
                values.sort_by(f64::total_cmp);
                let m = SUBSAMPLES as f64;
                for (k, &v) in values.iter().enumerate() {
                    let exact = marginal_cdf(dims, v / 0.5);
                    let worst = (k as f64 / m - exact)
                        .abs()
                        .max(((k + 1) as f64 / m - exact).abs());
                    assert!(worst <= 0.5 / m + 1e-12, "{dims}D axis {axis}: {worst}");
                }
            }
        }
    }

    #[test]
    fn a_particle_across_a_cell_boundary_is_split_smoothly() {
        let m = SUBSAMPLES as f64;
        // 2D: a disc 0.2 d left of the boundary x = 1 between 1 d cells, rows z in [1, 2).
        let flat = PackingBox {
            width: 2.0,
            thickness: None,
        };
        let map = packing_fraction_map(&[[0.8, 0.0, 1.5]], &flat, 1.0, Some(2.0));
        let left = map.cell(0, 1) / (PI / 4.0);
        assert!(
            (left - semicircle_cdf(0.4)).abs() <= 0.5 / m + 1e-12,
            "{left}"
        );
        assert!(relative(map.cell(0, 1) + map.cell(1, 1), PI / 4.0) < 1e-12);
        assert_eq!(map.at(0.5, 1.5), Some(map.cell(0, 1)));
        assert_eq!(map.at(-0.1, 1.5), None);
        // Centred on the boundary: exactly half each side.
        let map = packing_fraction_map(&[[1.0, 0.0, 1.5]], &flat, 1.0, Some(2.0));
        assert_eq!(map.cell(0, 1), map.cell(1, 1));
        // 3D: a sphere 0.2 d right of the boundary, through a thickness of 1 d.
        let slab = PackingBox {
            width: 2.0,
            thickness: Some(1.0),
        };
        let map = packing_fraction_map(&[[1.2, 0.5, 1.5]], &slab, 1.0, Some(2.0));
        let left = map.cell(0, 1) / (PI / 6.0);
        assert!(
            (left - marginal_cdf(3, -0.4)).abs() <= 0.5 / m + 1e-12,
            "{left}"
        );
    }

    #[test]
    fn fcc_solid_fraction_is_exact_on_whole_lattice_periods() {
        let a = 2f64.sqrt();
        // Seen along y (a cubic axis) and averaged through 4 whole cubic cells of thickness,
        // FCC is a square lattice of columns a/2 apart in x and z, 4 spheres per column.
        // Cells 3a/2 = 2.12 d wide span 3 of those periods each way, so their true solid
        // fraction is exactly the lattice's, pi / (3 sqrt 2). The sub-sampled value is exact
        // too, whatever the point set: a half-open interval 3 periods long holds exactly 3
        // images of each sub-sample point, so the points lost across one face are the points
        // gained across the other. The lattice is shifted so that the faces cut spheres off
        // centre. What is tested is the bookkeeping (cells, weights, the thickness average),
        // to rounding; the quadrature error itself is bounded in the tests above and below.
        let positions = fcc([12, 4, 12], 1.0, [0.3, 0.0, 0.17]);
        let geometry = PackingBox {
            width: 12.0 * a,
            thickness: Some(4.0 * a),
        };
        let map = packing_fraction_map(&positions, &geometry, 1.5 * a, Some(12.0 * a));
        assert_eq!((map.nx, map.nz), (8, 8));
        assert!(relative(map.bin, 1.5 * a) < 1e-15);
        let exact = PI / (3.0 * 2f64.sqrt());
        // Cells 1..=6 have every sphere that reaches them present; the outer ring does not.
        for iz in 1..=6 {
            for ix in 1..=6 {
                assert!((map.cell(ix, iz) - exact).abs() < 1e-12, "({ix}, {iz})");
            }
        }
        // Every particle inside the grid: the total is N pi / 6.
        let inside = fcc([12, 4, 12], 1.0, [0.5, 0.0, 0.5]);
        let geometry = PackingBox {
            width: 1.0 + 11.5 * a,
            thickness: Some(4.0 * a),
        };
        let map = packing_fraction_map(&inside, &geometry, 2.0, None);
        assert!(relative(map.total(), inside.len() as f64 * PI / 6.0) < 1e-12);
    }

    #[test]
    fn triangular_lattice_area_fraction_and_six_neighbours() {
        // 62 rows of 53 discs from (0.3, 0.2): they cover x up to 53.3 and z up to 53.
        let positions = triangular(62, 53, [0.3, 0.2]);
        let geometry = PackingBox {
            width: 52.0,
            thickness: None,
        };
        let map = packing_fraction_map(&positions, &geometry, 13.0, Some(52.0));
        assert_eq!((map.nx, map.nz), (4, 4));
        let exact = PI / (2.0 * 3f64.sqrt());
        // Tolerance, for the inner cells, whose every disc is present:
        // - lattice: 13 d is 13 periods of every row across, but 15 row gaps of sqrt(3)/2 and
        //   a remainder L = 0.0096 d up; the covered fraction of a horizontal line is within
        //   1 of its mean, so the true cell fraction is within L / 13 = 7.4e-4 of the mean;
        // - quadrature: whole periods across make the side faces exact (as in FCC above); a
        //   bottom or top face cuts discs of at most 2 rows, 13 discs of each in the cell,
        //   each split within 1/(2M) of its area (stratified points), so both faces together
        //   are off by at most 4 * 13 * (pi/4) / (2M) / 13^2 = 8.4e-4.
        // Measured: 3e-4.
        let remainder = 13.0 - 15.0 * 3f64.sqrt() / 2.0;
        let tolerance =
            remainder / 13.0 + 4.0 * 13.0 * (PI / 4.0) / (2.0 * SUBSAMPLES as f64) / 169.0;
        for iz in 1..=2 {
            for ix in 1..=2 {
                let v = map.cell(ix, iz);
                assert!((v - exact).abs() <= tolerance, "({ix}, {iz}): {v}");
            }
        }
        // Six first neighbours for every disc away from the lattice's edges.
        let pairs = neighbour_pairs(&positions, FIRST_NEIGHBOUR_CUTOFF);
        let degree = degrees(positions.len(), &pairs);
        let mut interior = 0;
        for (p, &d) in positions.iter().zip(&degree) {
            assert!(d <= 6);
            if p[0] > 1.5 && p[0] < 52.0 && p[2] > 1.5 && p[2] < 52.0 {
                assert_eq!(d, 6, "{p:?}");
                interior += 1;
            }
        }
        assert!(interior > 2500);
        // Every disc inside the grid: the total is N pi / 4.
        let inside = triangular(62, 53, [0.5, 0.5]);
        let geometry = PackingBox {
            width: 54.0,
            thickness: None,
        };
        let map = packing_fraction_map(&inside, &geometry, 1.0, None);
        assert!(relative(map.total(), inside.len() as f64 * PI / 4.0) < 1e-12);
    }

    #[test]
    fn quadrature_error_against_a_finer_point_set() {
        // An even Fibonacci number 18 times 144, whose own error is about 18 times smaller.
        let reference_points = 2584;
        let a = 2f64.sqrt();
        // (particles, box, cell side, tolerance, range of x and z the cells must lie in for
        // every particle that reaches them to be present). Each tolerance is about 1.6 times
        // the worst cell error measured (9.0e-3, 2.6e-3, 4.6e-3, 2.4e-3): the result is
        // deterministic, so this guards the point set against getting worse and states how
        // good it is. The lattices are shifted so that faces cut particles off centre.
        let fcc_block = fcc([12, 4, 12], 1.0, [0.3, 0.0, 0.17]);
        let fcc_box = PackingBox {
            width: 16.0,
            thickness: Some(4.0 * a),
        };
        let sheet = triangular(62, 53, [0.3, 0.2]);
        let sheet_box = PackingBox {
            width: 52.0,
            thickness: None,
        };
        let cases = [
            (&fcc_block, fcc_box, 1.0, 1.5e-2, [1.0, 15.5]),
            (&fcc_block, fcc_box, 2.0, 4e-3, [1.0, 15.5]),
            (&sheet, sheet_box, 1.0, 7.5e-3, [1.0, 52.0]),
            (&sheet, sheet_box, 2.0, 4e-3, [1.0, 52.0]),
        ];
        for (positions, geometry, bin, tolerance, [lo, hi]) in cases {
            let dims = geometry.dims();
            let height = Some(geometry.width);
            let map = packing_fraction_map(positions, &geometry, bin, height);
            let fine = subsample_offsets(dims, reference_points);
            let reference = fraction_map_sampled(positions, &geometry, bin, height, &fine);
            let mut worst: f64 = 0.0;
            for iz in 0..map.nz {
                for ix in 0..map.nx {
                    let (x, z) = map.cell_centre(ix, iz);
                    let half = 0.5 * map.bin;
                    let inner = |v: f64| v - half >= lo && v + half <= hi;
                    if inner(x) && inner(z) {
                        worst = worst.max((map.cell(ix, iz) - reference.cell(ix, iz)).abs());
                    }
                }
            }
            assert!(
                worst > 0.0 && worst <= tolerance,
                "{dims}D cells {bin}: {worst}"
            );
        }
    }

    #[test]
    fn fraction_kept_counts_pairs_still_close() {
        let positions = fcc([5; 3], FCC_SPACING, [0.5; 3]);
        let pairs = neighbour_pairs(&positions, FIRST_NEIGHBOUR_CUTOFF);
        let at = |i: u32| Some(positions[i as usize]);
        assert_eq!(fraction_kept(&pairs, at, FIRST_NEIGHBOUR_CUTOFF), 1.0);
        // One particle with all 12 neighbours moved far away: exactly its pairs are lost.
        let degree = degrees(positions.len(), &pairs);
        let k = degree
            .iter()
            .position(|&d| d == 12)
            .expect("an interior particle") as u32;
        let moved = |i: u32| {
            if i == k { Some([1e3; 3]) } else { at(i) }
        };
        let n = pairs.len();
        let expected = (n - 12) as f64 / n as f64;
        assert_eq!(
            fraction_kept(&pairs, moved, FIRST_NEIGHBOUR_CUTOFF),
            expected
        );
        // Gone (drained) instead: its pairs leave the count altogether.
        let gone = |i: u32| if i == k { None } else { at(i) };
        assert_eq!(fraction_kept(&pairs, gone, FIRST_NEIGHBOUR_CUTOFF), 1.0);
        assert!(fraction_kept(&pairs, |_| None, FIRST_NEIGHBOUR_CUTOFF).is_nan());
        // A uniform dilation by 10 % keeps every first-neighbour pair within 1.2 d; by 25 %,
        // none.
        let dilated = |f: f64| move |i: u32| at(i).map(|p| p.map(|v| v * f));
        assert_eq!(
            fraction_kept(&pairs, dilated(1.1), FIRST_NEIGHBOUR_CUTOFF),
            1.0
        );
        assert_eq!(
            fraction_kept(&pairs, dilated(1.25), FIRST_NEIGHBOUR_CUTOFF),
            0.0
        );
    }
}
