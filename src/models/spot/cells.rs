//! A cell list over the silo for the neighbour queries of spot moves.
//!
//! Cells are at least the influence range wide, so a query visits the 3 x 3 x 3 block around
//! the query point. Membership is kept exact incrementally: a moved particle changes cell only
//! when it crosses a cell face, which for spot-model displacements (~1e-3 d) is rare, so the
//! list never needs a full rebuild.

/// Marks a particle that is in no cell (drained).
pub const NOWHERE: u32 = u32::MAX;

/// Particles binned by position.
#[derive(Debug, Clone)]
pub struct CellList {
    inv_size: f64,
    dims: [usize; 3],
    cells: Vec<Vec<u32>>,
    cell_of: Vec<u32>,
}

impl CellList {
    /// Cells of at least `range` (d) over a box `extent` (d), for `particles` ids.
    pub fn new(extent: [f64; 3], range: f64, particles: usize) -> Self {
        let size = range.max(1e-6);
        let dims = extent.map(|e| ((e / size).floor() as usize).max(1));
        // Stretch cells so they tile the box exactly (each still at least `range`).
        let size = (0..3)
            .map(|a| extent[a] / dims[a] as f64)
            .fold(f64::INFINITY, f64::min)
            .max(size);
        Self {
            inv_size: 1.0 / size,
            dims,
            cells: vec![Vec::new(); dims.iter().product()],
            cell_of: vec![NOWHERE; particles],
        }
    }

    #[inline]
    fn coords(&self, p: [f64; 3]) -> [usize; 3] {
        let mut c = [0usize; 3];
        for a in 0..3 {
            c[a] = ((p[a] * self.inv_size).max(0.0) as usize).min(self.dims[a] - 1);
        }
        c
    }

    #[inline]
    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// Puts particle `id` at `p` (d).
    pub fn insert(&mut self, id: u32, p: [f64; 3]) {
        let cell = self.index(self.coords(p));
        self.cells[cell].push(id);
        self.cell_of[id as usize] = cell as u32;
    }

    /// Takes particle `id` out.
    pub fn remove(&mut self, id: u32) {
        let cell = self.cell_of[id as usize];
        if cell == NOWHERE {
            return;
        }
        let list = &mut self.cells[cell as usize];
        if let Some(k) = list.iter().position(|&q| q == id) {
            list.swap_remove(k);
        }
        self.cell_of[id as usize] = NOWHERE;
    }

    /// Re-bins particle `id` now at `p` (d) if it left its cell.
    #[inline]
    pub fn update(&mut self, id: u32, p: [f64; 3]) {
        let cell = self.index(self.coords(p)) as u32;
        if cell != self.cell_of[id as usize] {
            self.remove(id);
            self.cells[cell as usize].push(id);
            self.cell_of[id as usize] = cell;
        }
    }

    /// Whether particle `id` is binned.
    pub fn contains(&self, id: u32) -> bool {
        self.cell_of[id as usize] != NOWHERE
    }

    /// Calls `f(id)` for every particle in the cells that can hold points within `range` (d,
    /// at most the cell size) of `p`; the caller tests the distance.
    #[inline]
    pub fn for_each_near(&self, p: [f64; 3], range: f64, mut f: impl FnMut(u32)) {
        let lo = self.coords([p[0] - range, p[1] - range, p[2] - range]);
        let hi = self.coords([p[0] + range, p[1] + range, p[2] + range]);
        for cz in lo[2]..=hi[2] {
            for cy in lo[1]..=hi[1] {
                let row = (cz * self.dims[1] + cy) * self.dims[0];
                for cx in lo[0]..=hi[0] {
                    for &id in &self.cells[row + cx] {
                        f(id);
                    }
                }
            }
        }
    }
}
