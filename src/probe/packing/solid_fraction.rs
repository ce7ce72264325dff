//! Solid fraction: the bulk value in the packing's interior (away from walls, floor and free
//! surface) and the map on an (x, z) grid, each particle spread over the cells it covers by a
//! fixed set of sub-sample points.

use super::PackingBox;
use std::f64::consts::PI;

/// Sub-sample points per particle in [`packing_fraction_map`] (a Fibonacci number, for the
/// Fibonacci lattice they come from).
const SUBSAMPLES: usize = 144;

/// Width (d) of the columns in which the free surface is found: the highest centre per column.
const SURFACE_COLUMN: f64 = 1.0;

/// The interior region of a packing: a box across x and y (y ignored in 2D) from the floor up to
/// a ceiling that follows the free surface column by column (d), so that a cratered surface
/// (a silo drained from its middle) does not count empty space as packing.
#[derive(Debug, Clone)]
pub(super) struct Interior {
    /// Lowest x, y and z (d) of the region (y is minus infinity in 2D).
    lo: [f64; 3],
    /// Highest x and y (d) of the region (y is infinity in 2D); the top is `ceiling`.
    hi: [f64; 2],
    /// Per surface column of [`SURFACE_COLUMN`] d: the highest interior height (d).
    ceiling: Vec<f64>,
    /// Number of dimensions, 2 or 3, as [`PackingBox::dims`].
    dims: usize,
}

impl Interior {
    /// Where a ball of radius `margin` (d) about a centre lies wholly where centres can be: at
    /// least `margin + 1/2` from the side walls (and y walls in 3D) and the floor, because a
    /// wall keeps centres half a diameter away, and at least `margin` below the highest centre
    /// of every surface column within `margin` across x. `None` when that leaves nothing (or
    /// there are no particles).
    pub(super) fn of(positions: &[[f64; 3]], geometry: &PackingBox, margin: f64) -> Option<Self> {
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

    /// Top (d) of the interior over `x`: the ceiling of its surface column.
    fn ceiling_at(&self, x: f64) -> f64 {
        let k = ((x / SURFACE_COLUMN).max(0.0) as usize).min(self.ceiling.len() - 1);
        self.ceiling[k]
    }

    pub(super) fn contains(&self, p: &[f64; 3]) -> bool {
        (0..2).all(|a| p[a] >= self.lo[a] && p[a] <= self.hi[a])
            && p[2] >= self.lo[2]
            && p[2] <= self.ceiling_at(p[0])
    }

    /// Volume (d^3) in 3D, area (d^2) in 2D: column by column, the part of each surface
    /// column inside the side margins times its interior height.
    pub(super) fn measure(&self) -> f64 {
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
/// `margin`), divided by the volume (area) of that region. This is the `rho` that
/// [`radial_distribution`](super::radial_distribution) uses with `margin = r_max`. `None` when
/// no centre qualifies.
///
/// - `positions`: particle centres (d).
/// - `geometry`: the box.
/// - `margin`: distance (d) a centre must keep from the region where centres can be.
pub fn interior_density(positions: &[[f64; 3]], geometry: &PackingBox, margin: f64) -> Option<f64> {
    let interior = Interior::of(positions, geometry, margin)?;
    let n = positions.iter().filter(|p| interior.contains(p)).count();
    (n > 0).then(|| n as f64 / interior.measure())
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::probe::packing::kept::{FIRST_NEIGHBOUR_CUTOFF, neighbour_pairs};
    use crate::probe::packing::test_lattices::{degrees, fcc, relative, triangular};
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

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
}
