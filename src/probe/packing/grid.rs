//! [`NeighbourGrid`]: the cell list every pair search of the packing measurements goes
//! through, so that they cost O(N) rather than O(N^2).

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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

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
    fn grid_survives_a_far_outlier() {
        let positions = [[0.0; 3], [0.5, 0.0, 0.0], [1e12, 1e12, 1e12]];
        let grid = NeighbourGrid::new(&positions, 1.0);
        assert!(grid.cell_size() > 1e6);
        let mut found = Vec::new();
        grid.for_each_pair_within(1.0, |i, j, r| found.push((i, j, r)));
        assert_eq!(found, vec![(0, 1, 0.5)]);
    }
}
