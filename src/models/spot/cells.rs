//! A cell list that holds the particles themselves, cell by cell, for the neighbour queries
//! of spot moves.
//!
//! Each cell stores its particles' positions contiguously with their ids, so a query streams
//! through memory instead of chasing ids into a global array. Cells are one influence range
//! wide, so a query visits at most 3 x 3 x 3 cells, skipping those whose nearest point is out
//! of range; the candidate loop is branch-free. (Measured on the thesis headline case: cells
//! of 1/3, 1/2 and 0.7 of the range ran 50 %, 19 % and 8 % slower.) Each entry carries the
//! distance it has drifted since it was binned (an upper bound, the sum of its moves' largest
//! components); once that exceeds [`SKIN`] it is re-binned. Queries widen their cell pruning
//! by the skin, so they stay exact, and a spot-model shift (~1e-3 d) costs one add instead
//! of a cell computation. Nothing is ever rebuilt wholesale.
//!
//! In a slab periodic in y the particles are stored wrapped into `0 <= y < T`, and the
//! `*_images` queries look from every image `p + k T y` of the query point whose range
//! reaches the box: a particle within range of two images (a slab thinner than twice the
//! range) is found once through each, with its distance to that image.

/// Largest distance (d, per axis) a particle may stray outside its cell before re-binning.
pub const SKIN: f64 = 0.05;

/// Marks a particle that is in no cell (drained).
pub const NOWHERE: u32 = u32::MAX;

/// A particle as stored in its cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Entry {
    /// Position (d).
    pub position: [f64; 3],
    /// Particle id.
    pub id: u32,
    /// Drift since binning (d), an upper bound per axis.
    pub drift: f32,
}

/// A particle found by a query: where it is stored and its squared distance (d^2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Found {
    /// Cell index.
    pub cell: u32,
    /// Index within the cell.
    pub index: u32,
    /// Squared distance to the query point (d^2).
    pub r2: f64,
}

/// Particles binned by position.
#[derive(Debug, Clone)]
pub struct CellList {
    size: f64,
    inv_size: f64,
    dims: [usize; 3],
    cells: Vec<Vec<Entry>>,
    /// `(cell, index)` of each particle id, `cell == NOWHERE` when absent.
    slot: Vec<(u32, u32)>,
}

impl CellList {
    /// Cells at least `range` (d) wide over a box `extent` (d), for `particles` ids.
    pub fn new(extent: [f64; 3], range: f64, particles: usize) -> Self {
        let target = range.max(1e-3);
        let dims = extent.map(|e| ((e / target).floor() as usize).max(1));
        // Cubic cells at least `target` wide; the last row of cells absorbs what is left over.
        let size = (0..3)
            .map(|a| extent[a] / dims[a] as f64)
            .fold(f64::INFINITY, f64::min)
            .max(target);
        Self {
            size,
            inv_size: 1.0 / size,
            dims,
            cells: vec![Vec::new(); dims.iter().product()],
            slot: vec![(NOWHERE, 0); particles],
        }
    }

    #[inline]
    fn coord(&self, v: f64, axis: usize) -> usize {
        ((v * self.inv_size).max(0.0) as usize).min(self.dims[axis] - 1)
    }

    #[inline]
    fn cell_of_point(&self, p: [f64; 3]) -> usize {
        (self.coord(p[2], 2) * self.dims[1] + self.coord(p[1], 1)) * self.dims[0]
            + self.coord(p[0], 0)
    }

    /// Puts particle `id` at `p` (d).
    pub fn insert(&mut self, id: u32, p: [f64; 3]) {
        let cell = self.cell_of_point(p);
        self.slot[id as usize] = (cell as u32, self.cells[cell].len() as u32);
        self.cells[cell].push(Entry {
            position: p,
            id,
            drift: 0.0,
        });
    }

    /// Takes particle `id` out.
    pub fn remove(&mut self, id: u32) {
        let (cell, index) = self.slot[id as usize];
        if cell == NOWHERE {
            return;
        }
        let list = &mut self.cells[cell as usize];
        list.swap_remove(index as usize);
        if let Some(moved) = list.get(index as usize) {
            self.slot[moved.id as usize] = (cell, index);
        }
        self.slot[id as usize] = (NOWHERE, 0);
    }

    /// Where particle `id` is (d), if present.
    #[inline]
    pub fn position(&self, id: u32) -> Option<[f64; 3]> {
        let (cell, index) = self.slot[id as usize];
        (cell != NOWHERE).then(|| self.cells[cell as usize][index as usize].position)
    }

    /// The entry a query found.
    #[inline]
    pub fn entry(&self, found: &Found) -> Entry {
        self.cells[found.cell as usize][found.index as usize]
    }

    /// Moves a found entry to `p` (d), a step of largest component `step` (d), without
    /// re-binning; returns whether its drift now exceeds the skin (re-bin it with
    /// [`CellList::rebin`] once the query's results are no longer needed, since re-binning
    /// moves entries).
    #[inline]
    pub fn set_position(&mut self, found: &Found, p: [f64; 3], step: f64) -> bool {
        let e = &mut self.cells[found.cell as usize][found.index as usize];
        e.position = p;
        e.drift += step as f32;
        e.drift > SKIN as f32
    }

    /// Moves particle `id` to the cell its stored position belongs to, drift reset.
    pub fn rebin(&mut self, id: u32) {
        if let Some(p) = self.position(id) {
            self.remove(id);
            self.insert(id, p);
        }
    }

    /// The lowest and highest cell coordinates that points within `reach` (d) of `p` can be in.
    #[inline]
    fn cell_range(&self, p: [f64; 3], reach: f64) -> ([usize; 3], [usize; 3]) {
        let corner = |sign: f64| [0, 1, 2].map(|a| self.coord(p[a] + sign * reach, a));
        (corner(-1.0), corner(1.0))
    }

    /// Some particle within `range` (d) of `p`, if any (the lattice walk's occupancy test).
    pub fn first_within(&self, p: [f64; 3], range: f64) -> Option<u32> {
        let range2 = range * range;
        let reach = range + SKIN;
        let (lo, hi) = self.cell_range(p, reach);
        for cz in lo[2]..=hi[2] {
            for cy in lo[1]..=hi[1] {
                for cx in lo[0]..=hi[0] {
                    let cell = (cz * self.dims[1] + cy) * self.dims[0] + cx;
                    for e in &self.cells[cell] {
                        let r2 = (e.position[0] - p[0]).powi(2)
                            + (e.position[1] - p[1]).powi(2)
                            + (e.position[2] - p[2]).powi(2);
                        if r2 <= range2 {
                            return Some(e.id);
                        }
                    }
                }
            }
        }
        None
    }

    /// Writes to `out[..count]` every particle within `range` (d) of `p` (squared distance
    /// `<= range^2`) and returns `count`, skipping cells entirely out of range (by more than
    /// the skin allows). `out` is scratch: it only grows, and entries past `count` are junk.
    #[inline]
    pub fn query(&self, p: [f64; 3], range: f64, out: &mut Vec<Found>) -> usize {
        self.query_into(p, range, out, 0)
    }

    /// The images `y + k period` of a query at height `y` (d) whose range (d) reaches the box
    /// `0 <= y < period`, as shifts `k period` (d).
    fn image_shifts(y: f64, range: f64, period: f64) -> impl Iterator<Item = f64> {
        let lo = ((-range - y) / period).floor() as i64;
        let hi = ((period + range - y) / period).ceil() as i64;
        (lo..=hi)
            .map(move |k| k as f64 * period)
            .filter(move |&shift| y + shift + range >= 0.0 && y + shift - range <= period)
    }

    /// [`CellList::query`] in a box periodic in y with `period` (d): every (particle, image of
    /// `p`) pair within `range`, so a particle near two images of `p` is found twice, each
    /// time with its squared distance to that image. Returns the count.
    pub fn query_images(
        &self,
        p: [f64; 3],
        range: f64,
        period: f64,
        out: &mut Vec<Found>,
    ) -> usize {
        let mut count = 0;
        for shift in Self::image_shifts(p[1], range, period) {
            count = self.query_into([p[0], p[1] + shift, p[2]], range, out, count);
        }
        count
    }

    /// [`CellList::first_within`] in a box periodic in y with `period` (d).
    pub fn first_within_images(&self, p: [f64; 3], range: f64, period: f64) -> Option<u32> {
        Self::image_shifts(p[1], range + SKIN, period)
            .find_map(|shift| self.first_within([p[0], p[1] + shift, p[2]], range))
    }

    /// [`CellList::query`] appending after the first `start` entries of `out`; returns the
    /// new count.
    #[inline]
    fn query_into(&self, p: [f64; 3], range: f64, out: &mut Vec<Found>, start: usize) -> usize {
        let range2 = range * range;
        let reach = range + SKIN;
        let prune2 = (range + 3f64.sqrt() * SKIN).powi(2);
        let (lo, hi) = self.cell_range(p, reach);
        // Squared distance from p to the slab of cell c along one axis.
        let gap = |c: usize, v: f64, axis: usize| {
            let a = c as f64 * self.size;
            let b = if c + 1 == self.dims[axis] {
                f64::INFINITY
            } else {
                a + self.size
            };
            let d = if v < a {
                a - v
            } else if v > b {
                v - b
            } else {
                0.0
            };
            d * d
        };
        let mut count = start;
        for cz in lo[2]..=hi[2] {
            let gz = gap(cz, p[2], 2);
            for cy in lo[1]..=hi[1] {
                let gy = gz + gap(cy, p[1], 1);
                if gy > prune2 {
                    continue;
                }
                let row = (cz * self.dims[1] + cy) * self.dims[0];
                for cx in lo[0]..=hi[0] {
                    if gy + gap(cx, p[0], 0) > prune2 {
                        continue;
                    }
                    let cell = row + cx;
                    let entries = &self.cells[cell];
                    if out.len() < count + entries.len() {
                        out.resize(
                            2 * (count + entries.len()),
                            Found {
                                cell: 0,
                                index: 0,
                                r2: 0.0,
                            },
                        );
                    }
                    // Branch-free compaction: about half the candidates are inside, so a
                    // branch on it would be mispredicted half the time.
                    let slots = &mut out[count..count + entries.len()];
                    let mut k = 0;
                    for (index, e) in entries.iter().enumerate() {
                        let r2 = (e.position[0] - p[0]).powi(2)
                            + (e.position[1] - p[1]).powi(2)
                            + (e.position[2] - p[2]).powi(2);
                        slots[k] = Found {
                            cell: cell as u32,
                            index: index as u32,
                            r2,
                        };
                        k += (r2 <= range2) as usize;
                    }
                    count += k;
                }
            }
        }
        count
    }
}
