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
//! A [`CellWindow`] is a mutable view of a run of whole cell layers: the spot model's striped
//! schedule moves spots in windows on disjoint layers at once, one thread each, claimed at
//! run time from [`SharedCells`].
//!
//! In a slab periodic in y the particles are stored wrapped into `0 <= y < T`, and the
//! `*_images` queries look from every image `p + k T y` of the query point whose range
//! reaches the box: a particle within range of two images (a slab thinner than twice the
//! range) is found once through each, with its distance to that image.

use super::sift::{self, Path, Sifted, distance2};
use std::marker::PhantomData;
use std::sync::atomic::Ordering::{Acquire, Relaxed, Release};
use std::sync::atomic::{AtomicBool, AtomicU64};

/// Largest distance (d, per axis) a particle may stray outside its cell before re-binning.
pub const SKIN: f64 = 0.05;

/// Marks a particle that is in no cell (drained).
pub const NOWHERE: u32 = u32::MAX;

/// A particle as stored in its cell.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct Entry {
    /// Position (d).
    pub position: [f64; 3],
    /// Particle id.
    pub id: u32,
    /// Drift since binning (d), an upper bound per axis.
    pub drift: f32,
}

impl Entry {
    /// Moves the entry to `p` (d), a step of largest component `step` (d), without re-binning;
    /// returns whether its drift now exceeds the skin (it is due to be re-binned).
    #[inline(always)]
    pub fn advance(&mut self, p: [f64; 3], step: f64) -> bool {
        self.position = p;
        self.drift += step as f32;
        self.drift > SKIN as f32
    }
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

/// The cells' geometry: their size and how many along each axis.
#[derive(Debug, Clone, Copy)]
struct Grid {
    size: f64,
    inv_size: f64,
    dims: [usize; 3],
}

impl Grid {
    #[inline]
    fn coord(&self, v: f64, axis: usize) -> usize {
        ((v * self.inv_size).max(0.0) as usize).min(self.dims[axis] - 1)
    }

    #[inline]
    fn cell_of_point(&self, p: [f64; 3]) -> usize {
        (self.coord(p[2], 2) * self.dims[1] + self.coord(p[1], 1)) * self.dims[0]
            + self.coord(p[0], 0)
    }

    /// Cells in one layer (one z coordinate).
    #[inline]
    fn layer_cells(&self) -> usize {
        self.dims[0] * self.dims[1]
    }

    /// The lowest and highest cell coordinates that points within `reach` (d) of `p` can be
    /// in, the z coordinates kept to `layers` (inclusive).
    #[inline]
    fn cell_range(&self, p: [f64; 3], reach: f64, layers: [usize; 2]) -> ([usize; 3], [usize; 3]) {
        let corner = |sign: f64| [0, 1, 2].map(|a| self.coord(p[a] + sign * reach, a));
        let (mut lo, mut hi) = (corner(-1.0), corner(1.0));
        lo[2] = lo[2].max(layers[0]);
        hi[2] = hi[2].min(layers[1]);
        (lo, hi)
    }
}

/// `(cell, index)` packed in one word, so that a slot can be written through a shared
/// reference ([`CellWindow`]s of disjoint layers write the slots of disjoint particles).
#[inline]
fn pack(cell: u32, index: u32) -> u64 {
    (u64::from(cell) << 32) | u64::from(index)
}

#[inline]
fn unpack(slot: u64) -> (u32, u32) {
    ((slot >> 32) as u32, slot as u32)
}

/// Particles binned by position.
#[derive(Debug)]
pub struct CellList {
    grid: Grid,
    cells: Vec<Vec<Entry>>,
    /// `(cell, index)` of each particle id ([`pack`]), `cell == NOWHERE` when absent. Atomic
    /// only so that windows on disjoint layers can share it safely; every access is
    /// `Relaxed` (a plain load or store on x86 and ARM): a particle's slot is only ever
    /// touched by the window that holds the particle, and windows on one layer one after
    /// another are ordered by their claims' Acquire and Release ([`SharedCells::claim`]).
    slot: Vec<AtomicU64>,
}

impl Clone for CellList {
    fn clone(&self) -> Self {
        Self {
            grid: self.grid,
            cells: self.cells.clone(),
            slot: self
                .slot
                .iter()
                .map(|s| AtomicU64::new(s.load(Relaxed)))
                .collect(),
        }
    }
}

/// A mutable window on a run of whole cell layers `layers[0]..=layers[1]` (z coordinates) of a
/// [`CellList`]: queries see only its layers, and a particle moved out of them is handed back
/// ([`CellWindow::rebin`]) rather than stored. Windows on disjoint layers work in parallel.
#[derive(Debug)]
pub struct CellWindow<'a> {
    grid: Grid,
    /// Index of the window's first cell in the whole list.
    first: usize,
    /// Lowest and highest z coordinate of its layers.
    layers: [usize; 2],
    cells: &'a mut [Vec<Entry>],
    slot: &'a [AtomicU64],
}

/// A [`CellList`]'s cells shared out as windows claimed at run time: [`SharedCells::claim`]
/// hands out a [`Claim`] on a run of layers only while no other live claim holds any of them
/// (each layer's claim is an atomic flag, released when the claim drops), so a schedule that
/// runs windows as their layers come free needs no unsafe code of its own, and a mistake in
/// it is a refused claim rather than two threads on one cell.
pub struct SharedCells<'a> {
    grid: Grid,
    /// The list's first cell; the cells of claimed layers are lent out from here.
    cells: *mut Vec<Entry>,
    slot: &'a [AtomicU64],
    /// Whether a live claim holds each layer.
    claimed: Vec<AtomicBool>,
    /// The cells are borrowed mutably from the list for `'a`.
    _cells: PhantomData<&'a mut [Vec<Entry>]>,
}

// SAFETY: the pointer is turned into slices only for claimed layers (`claim`), which no two
// live claims share, so sharing the `SharedCells` between threads shares no cell.
unsafe impl Send for SharedCells<'_> {}
unsafe impl Sync for SharedCells<'_> {}

impl SharedCells<'_> {
    /// A claim on layers `lo..=hi` (z coordinates), or `None` if the run is empty or out of
    /// the list, or a live claim holds one of its layers.
    pub fn claim(&self, [lo, hi]: [usize; 2]) -> Option<Claim<'_>> {
        if hi < lo || hi >= self.grid.dims[2] {
            return None;
        }
        let flags = &self.claimed[lo..=hi];
        for (k, flag) in flags.iter().enumerate() {
            // Acquire: the last claim on this layer wrote its cells before releasing it.
            if flag.swap(true, Acquire) {
                for taken in &flags[..k] {
                    taken.store(false, Release);
                }
                return None;
            }
        }
        let per_layer = self.grid.layer_cells();
        // SAFETY: layers lo..=hi lie in the list (hi < dims[2]) and are claimed by this claim
        // alone until it drops, so its cells alias no other claim's; the list is borrowed
        // mutably for as long as `self` lives, which outlives the claim.
        let cells = unsafe {
            std::slice::from_raw_parts_mut(self.cells.add(lo * per_layer), flags.len() * per_layer)
        };
        Some(Claim {
            grid: self.grid,
            layers: [lo, hi],
            cells,
            slot: self.slot,
            flags,
        })
    }
}

/// The cell layers `layers[0]..=layers[1]` lent out by [`SharedCells::claim`], released when
/// it drops; its windows ([`Claim::window`]) cannot outlive it.
pub struct Claim<'s> {
    grid: Grid,
    layers: [usize; 2],
    cells: &'s mut [Vec<Entry>],
    slot: &'s [AtomicU64],
    flags: &'s [AtomicBool],
}

impl Claim<'_> {
    /// A window on the claimed layers.
    pub fn window(&mut self) -> CellWindow<'_> {
        CellWindow {
            grid: self.grid,
            first: self.layers[0] * self.grid.layer_cells(),
            layers: self.layers,
            cells: self.cells,
            slot: self.slot,
        }
    }
}

impl Drop for Claim<'_> {
    fn drop(&mut self) {
        // Release: what the claim's windows wrote to its cells happens before the next claim
        // of them.
        for flag in self.flags {
            flag.store(false, Release);
        }
    }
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
            grid: Grid {
                size,
                inv_size: 1.0 / size,
                dims,
            },
            cells: vec![Vec::new(); dims.iter().product()],
            slot: (0..particles)
                .map(|_| AtomicU64::new(pack(NOWHERE, 0)))
                .collect(),
        }
    }

    /// The cell width (d).
    pub fn cell_size(&self) -> f64 {
        self.grid.size
    }

    /// The z coordinate of the cell layer holding height `z` (d).
    pub fn layer_of(&self, z: f64) -> usize {
        self.grid.coord(z, 2)
    }

    /// The number of cell layers.
    pub fn layers(&self) -> usize {
        self.grid.dims[2]
    }

    /// A window on every layer.
    pub fn window(&mut self) -> CellWindow<'_> {
        let top = self.grid.dims[2] - 1;
        CellWindow {
            grid: self.grid,
            first: 0,
            layers: [0, top],
            cells: &mut self.cells,
            slot: &self.slot,
        }
    }

    /// The cells shared out as windows claimed at run time ([`SharedCells`]).
    pub fn shared(&mut self) -> SharedCells<'_> {
        SharedCells {
            grid: self.grid,
            cells: self.cells.as_mut_ptr(),
            slot: &self.slot,
            claimed: (0..self.grid.dims[2])
                .map(|_| AtomicBool::new(false))
                .collect(),
            _cells: PhantomData,
        }
    }

    /// Puts particle `id` at `p` (d).
    pub fn insert(&mut self, id: u32, p: [f64; 3]) {
        let stored = self.window().insert(id, p);
        debug_assert!(stored, "the whole list's window holds every point");
    }

    /// Takes particle `id` out.
    pub fn remove(&mut self, id: u32) {
        self.window().remove(id)
    }

    /// Where particle `id` is (d), if present.
    #[inline]
    pub fn position(&self, id: u32) -> Option<[f64; 3]> {
        let (cell, index) = unpack(self.slot[id as usize].load(Relaxed));
        (cell != NOWHERE).then(|| self.cells[cell as usize][index as usize].position)
    }

    /// Some particle within `range` (d) of `p`, if any (the lattice walk's occupancy test).
    pub fn first_within(&self, p: [f64; 3], range: f64) -> Option<u32> {
        let range2 = range * range;
        let reach = range + SKIN;
        let (lo, hi) = self.grid.cell_range(p, reach, [0, self.grid.dims[2] - 1]);
        let dims = self.grid.dims;
        for cz in lo[2]..=hi[2] {
            for cy in lo[1]..=hi[1] {
                for cx in lo[0]..=hi[0] {
                    let cell = (cz * dims[1] + cy) * dims[0] + cx;
                    for e in &self.cells[cell] {
                        if distance2(e.position, p) <= range2 {
                            return Some(e.id);
                        }
                    }
                }
            }
        }
        None
    }

    /// [`CellList::first_within`] in a box periodic in y with `period` (d).
    pub fn first_within_images(&self, p: [f64; 3], range: f64, period: f64) -> Option<u32> {
        image_shifts(p[1], range + SKIN, period)
            .find_map(|shift| self.first_within([p[0], p[1] + shift, p[2]], range))
    }

    /// Writes to `out[..count]` every particle within `range` (d) of `p` (squared distance
    /// `<= range^2`) and returns `count` (see [`CellWindow::query`]).
    pub fn query(&self, p: [f64; 3], range: f64, out: &mut Vec<Found>) -> usize {
        let top = self.grid.dims[2] - 1;
        query_into(&self.grid, &self.cells, 0, [0, top], p, range, out, 0)
    }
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

/// The cells a query about `p` (d) with `range` (d) must look in, within layers `layers`
/// (inclusive), in the order every query visits them (z, then y, then x): `visit(cell)` sees
/// each cell index of the whole list whose nearest point is within range (widened by what the
/// skin allows).
#[inline(always)]
fn for_each_cell(
    grid: &Grid,
    layers: [usize; 2],
    p: [f64; 3],
    range: f64,
    mut visit: impl FnMut(usize),
) {
    let reach = range + SKIN;
    let prune2 = (range + 3f64.sqrt() * SKIN).powi(2);
    let (lo, hi) = grid.cell_range(p, reach, layers);
    // Squared distance from p to the slab of cell c along one axis.
    let gap = |c: usize, v: f64, axis: usize| {
        let a = c as f64 * grid.size;
        let b = if c + 1 == grid.dims[axis] {
            f64::INFINITY
        } else {
            a + grid.size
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
    for cz in lo[2]..=hi[2] {
        let gz = gap(cz, p[2], 2);
        for cy in lo[1]..=hi[1] {
            let gy = gz + gap(cy, p[1], 1);
            if gy > prune2 {
                continue;
            }
            let row = (cz * grid.dims[1] + cy) * grid.dims[0];
            for cx in lo[0]..=hi[0] {
                if gy + gap(cx, p[0], 0) <= prune2 {
                    visit(row + cx);
                }
            }
        }
    }
}

/// The query of [`CellWindow::query`] over `cells`, the cells of layers `layers` (inclusive)
/// whose first is cell `first` of the whole list, appending after the first `start` entries
/// of `out`; returns the new count.
#[allow(clippy::too_many_arguments)]
#[inline]
fn query_into(
    grid: &Grid,
    cells: &[Vec<Entry>],
    first: usize,
    layers: [usize; 2],
    p: [f64; 3],
    range: f64,
    out: &mut Vec<Found>,
    start: usize,
) -> usize {
    let range2 = range * range;
    let path = Path::detect();
    let mut sifted = Sifted::default();
    let mut count = start;
    for_each_cell(grid, layers, p, range, |cell| {
        let entries = &cells[cell - first];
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
        for (b, run) in entries.chunks(sift::BLOCK).enumerate() {
            let hits = sift::sift(path, run, p, range2, &mut sifted);
            for (slot, (&i, &r2)) in out[count..count + hits]
                .iter_mut()
                .zip(sifted.index.iter().zip(&sifted.dist2))
            {
                *slot = Found {
                    cell: cell as u32,
                    index: (b * sift::BLOCK) as u32 + u32::from(i),
                    r2,
                };
            }
            count += hits;
        }
    });
    count
}

impl CellWindow<'_> {
    /// The cells of `cell`, a cell index of the whole list inside the window.
    #[inline]
    fn list(&mut self, cell: u32) -> &mut Vec<Entry> {
        &mut self.cells[cell as usize - self.first]
    }

    /// Puts particle `id` at `p` (d); returns `false` (and stores nothing) when `p`'s cell
    /// lies outside the window.
    pub fn insert(&mut self, id: u32, p: [f64; 3]) -> bool {
        let z = self.grid.coord(p[2], 2);
        if z < self.layers[0] || z > self.layers[1] {
            return false;
        }
        let cell = self.grid.cell_of_point(p) as u32;
        let list = self.list(cell);
        let index = list.len() as u32;
        list.push(Entry {
            position: p,
            id,
            drift: 0.0,
        });
        self.slot[id as usize].store(pack(cell, index), Relaxed);
        true
    }

    /// Takes particle `id` out (it must be in the window, or absent).
    pub fn remove(&mut self, id: u32) {
        let (cell, index) = unpack(self.slot[id as usize].load(Relaxed));
        if cell == NOWHERE {
            return;
        }
        let list = self.list(cell);
        list.swap_remove(index as usize);
        if let Some(moved) = list.get(index as usize) {
            let moved = moved.id;
            self.slot[moved as usize].store(pack(cell, index), Relaxed);
        }
        self.slot[id as usize].store(pack(NOWHERE, 0), Relaxed);
    }

    /// Where particle `id` is (d), if present (it must be in the window, or absent).
    #[inline]
    pub fn position(&self, id: u32) -> Option<[f64; 3]> {
        let (cell, index) = unpack(self.slot[id as usize].load(Relaxed));
        (cell != NOWHERE).then(|| self.cells[cell as usize - self.first][index as usize].position)
    }

    /// The entry a query found.
    #[inline]
    pub fn entry(&self, found: &Found) -> Entry {
        self.cells[found.cell as usize - self.first][found.index as usize]
    }

    /// The entry a query found, to change in place (by [`Entry::advance`]: re-binning moves
    /// entries).
    #[inline]
    pub fn entry_mut(&mut self, found: &Found) -> &mut Entry {
        &mut self.cells[found.cell as usize - self.first][found.index as usize]
    }

    /// Calls `visit(entry, r2)` on every particle within `range` (d) of `p` in the window's
    /// layers, with its squared distance (d^2), in the order [`CellWindow::query`] finds them:
    /// a query and a pass over what it found in one. `visit` may move the entry (by
    /// [`Entry::advance`]), not re-bin it: entries stay where they are until the visit is
    /// done. Each cell's entries are sifted ([`sift::sift`]) in runs of [`sift::BLOCK`], each
    /// run just before its visits (a visit changes only its own entry).
    #[inline]
    pub fn for_each_within(
        &mut self,
        p: [f64; 3],
        range: f64,
        mut visit: impl FnMut(&mut Entry, f64),
    ) {
        let range2 = range * range;
        let (grid, layers, first) = (self.grid, self.layers, self.first);
        let path = Path::detect();
        let mut sifted = Sifted::default();
        for_each_cell(&grid, layers, p, range, |cell| {
            for run in self.cells[cell - first].chunks_mut(sift::BLOCK) {
                let hits = sift::sift(path, run, p, range2, &mut sifted);
                for k in 0..hits {
                    visit(&mut run[sifted.index[k] as usize], sifted.dist2[k]);
                }
            }
        });
    }

    /// Appends to `out` every particle within `range` (d) of `p` in the window's layers, as
    /// the entry to change and its squared distance (d^2), in the order
    /// [`CellWindow::query`] finds them: the query of a shift that must count (or weigh) its
    /// particles before it moves any, holding the entries themselves rather than their
    /// places (no second look-up through the cell list, no copy of the sift's hits into
    /// [`Found`]s). `cells` is scratch.
    pub fn gather_within<'s>(
        &'s mut self,
        p: [f64; 3],
        range: f64,
        cells: &mut Vec<usize>,
        out: &mut Vec<(&'s mut Entry, f64)>,
    ) {
        let range2 = range * range;
        let path = Path::detect();
        cells.clear();
        for_each_cell(&self.grid, self.layers, p, range, |cell| cells.push(cell));
        // The cells come in increasing order: walk the list once, taking each visited cell's
        // entries out of it as disjoint borrows.
        let mut lists = self.cells.iter_mut();
        let mut next = self.first;
        let mut sifted = Sifted::default();
        for &cell in cells.iter() {
            let list = lists.nth(cell - next).expect("a cell of the window");
            next = cell + 1;
            for run in list.chunks_mut(sift::BLOCK) {
                let hits = sift::sift(path, run, p, range2, &mut sifted);
                let mut entries = run.iter_mut();
                let mut at = 0;
                for (&i, &r2) in sifted.index[..hits].iter().zip(&sifted.dist2) {
                    let i = usize::from(i);
                    out.push((entries.nth(i - at).expect("a hit of the run"), r2));
                    at = i + 1;
                }
            }
        }
    }

    /// Appends to `out` the entries at `places` (distinct, in increasing order of cell and
    /// index within it, as a sorted and deduplicated query leaves them), each with its
    /// squared distance.
    pub fn entries_at<'s>(&'s mut self, places: &[Found], out: &mut Vec<(&'s mut Entry, f64)>) {
        let mut lists = self.cells.iter_mut();
        let mut next_cell = self.first;
        let mut entries = [].iter_mut();
        let mut next_index = 0;
        for f in places {
            let (cell, index) = (f.cell as usize, f.index as usize);
            if cell >= next_cell {
                let list = lists.nth(cell - next_cell).expect("a cell of the window");
                next_cell = cell + 1;
                entries = list.iter_mut();
                next_index = 0;
            }
            let entry = entries
                .nth(index - next_index)
                .expect("distinct places in order");
            next_index = index + 1;
            out.push((entry, f.r2));
        }
    }

    /// Moves particle `id` to the cell its stored position belongs to, drift reset. If that
    /// cell lies outside the window the particle is taken out and its position returned, for
    /// the caller to insert once the window is gone.
    pub fn rebin(&mut self, id: u32) -> Option<[f64; 3]> {
        let p = self.position(id)?;
        self.remove(id);
        (!self.insert(id, p)).then_some(p)
    }

    /// Writes to `out[..count]` every particle within `range` (d) of `p` (squared distance
    /// `<= range^2`) in the window's layers and returns `count`, skipping cells entirely out of
    /// range (by more than the skin allows). `out` is scratch: it only grows, and entries past
    /// `count` are junk.
    #[inline]
    pub fn query(&self, p: [f64; 3], range: f64, out: &mut Vec<Found>) -> usize {
        self.query_after(p, range, out, 0)
    }

    /// [`CellWindow::query`] appending after the first `start` entries of `out`.
    #[inline]
    fn query_after(&self, p: [f64; 3], range: f64, out: &mut Vec<Found>, start: usize) -> usize {
        let (grid, cells, first, layers) = (&self.grid, &*self.cells, self.first, self.layers);
        query_into(grid, cells, first, layers, p, range, out, start)
    }

    /// [`CellWindow::query`] in a box periodic in y with `period` (d): every (particle, image
    /// of `p`) pair within `range`, so a particle near two images of `p` is found twice, each
    /// time with its squared distance to that image. Returns the count.
    pub fn query_images(
        &self,
        p: [f64; 3],
        range: f64,
        period: f64,
        out: &mut Vec<Found>,
    ) -> usize {
        let mut count = 0;
        for shift in image_shifts(p[1], range, period) {
            count = self.query_after([p[0], p[1] + shift, p[2]], range, out, count);
        }
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_claimed_layer_is_lent_to_one_window_at_a_time() {
        // 10 x 10 x 10 d in cells of 1 d: ten layers.
        let mut list = CellList::new([10.0; 3], 1.0, 4);
        list.insert(0, [0.5, 0.5, 2.5]);
        list.insert(1, [0.5, 0.5, 7.5]);
        let shared = list.shared();
        let mut low = shared.claim([0, 4]).expect("nothing claimed yet");
        assert!(shared.claim([4, 6]).is_none(), "layer 4 is held");
        // A refused claim takes nothing: layers 5 and 6 stay free.
        let mut high = shared.claim([5, 9]).expect("layers 5-9 are free");
        assert!(shared.claim([3, 3]).is_none() && shared.claim([9, 9]).is_none());
        assert!(shared.claim([0, 10]).is_none() && shared.claim([6, 5]).is_none());
        // Each window sees its own layers' particles.
        assert_eq!(low.window().position(0), Some([0.5, 0.5, 2.5]));
        assert_eq!(high.window().position(1), Some([0.5, 0.5, 7.5]));
        low.window().remove(0);
        drop(low);
        let mut again = shared
            .claim([2, 4])
            .expect("released when the claim dropped");
        assert_eq!(
            again.window().position(0),
            None,
            "what the last claim did is seen"
        );
        drop((again, high));
        assert!(shared.claim([0, 9]).is_some());
    }
}
