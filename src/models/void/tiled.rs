//! The void model's working order of sites: tile by tile, then layer by layer within a tile,
//! so that a void's up-neighbours and the sites it will reach in the next steps lie within a
//! few cache lines and a few pages of each other.
//!
//! Why: the lattice numbers sites layer by layer ([`super::lattice::Lattice`]), so a void
//! rising one layer a step jumps a whole layer ahead in every per-site array: in a 2D lattice
//! 1,000 sites wide, every hop touched a new page of each array, and the ~1,000 voids in flight
//! touched thousands of pages a step, far more than the TLB and L2 hold (the model then ran at
//! a fraction of its in-cache rate from ~10^5 sites on). Voids stay in the flowing band above
//! the orifice, and in this order that band is a few contiguous runs of memory whatever the
//! lattice's size. The up-neighbours are stored at a fixed stride in the same order (no offset
//! lookup), padded with one extra site that is never occupied.
//!
//! Only the order changes: each site keeps its up-neighbours in the lattice's order, so the
//! model's random draws, and its results, are those of the layer-major numbering bit for bit.

use super::lattice::Lattice;

/// Width of a tile in lattice spacings: 16 sites of a 2D lattice (one 64-byte line of `u32`
/// per tile row), 8 x 8 spacings in 3D (~64-74 sites per tile layer).
const TILE_2D: f64 = 16.0;
const TILE_3D: f64 = 8.0;

/// Sites renumbered tile by tile, and the up-neighbours in the new numbers.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    /// Working index of each lattice site.
    pub perm: Vec<u32>,
    /// Lattice site of each working index.
    pub inv: Vec<u32>,
    /// Up-neighbours of working site `t` at `ups[t * stride..(t + 1) * stride]`, in the
    /// lattice's order, padded with [`Layout::pad`].
    pub ups: Vec<u32>,
    /// Up-neighbours stored per site: the most any site has (at least 1).
    pub stride: usize,
    /// The padding index: one past the last site (the working arrays hold one extra slot
    /// there that is never occupied and never a void).
    pub pad: u32,
}

impl Layout {
    /// The working order of `lattice`'s sites (a counting sort by tile, stable, so within a
    /// tile sites stay layer by layer as the lattice numbers them).
    pub fn new(lattice: &Lattice) -> Self {
        let n = lattice.len();
        let three_d = lattice.kind.is_3d();
        let tile = if three_d { TILE_3D } else { TILE_2D } * lattice.spacing;
        let coord = |v: f64| (v / tile).floor().max(0.0) as usize;
        let (nx, ny) = lattice.positions.iter().fold((1, 1), |(nx, ny), p| {
            (
                nx.max(coord(p[0]) + 1),
                if three_d { ny.max(coord(p[1]) + 1) } else { 1 },
            )
        });
        let tile_of = |p: &[f64; 3]| {
            let ty = if three_d { coord(p[1]) } else { 0 };
            coord(p[0]) * ny + ty
        };
        let mut start = vec![0u32; nx * ny + 1];
        for p in &lattice.positions {
            start[tile_of(p) + 1] += 1;
        }
        for k in 1..start.len() {
            start[k] += start[k - 1];
        }
        let mut perm = vec![0u32; n];
        let mut inv = vec![0u32; n];
        for (s, p) in lattice.positions.iter().enumerate() {
            let slot = &mut start[tile_of(p)];
            perm[s] = *slot;
            inv[*slot as usize] = s as u32;
            *slot += 1;
        }
        let stride = (0..n as u32)
            .map(|s| lattice.up(s).len())
            .max()
            .unwrap_or(0)
            .max(1);
        let pad = n as u32;
        let mut ups = vec![pad; n * stride];
        for (t, &s) in inv.iter().enumerate() {
            for (slot, &q) in ups[t * stride..].iter_mut().zip(lattice.up(s)) {
                *slot = perm[q as usize];
            }
        }
        Self {
            perm,
            inv,
            ups,
            stride,
            pad,
        }
    }

    /// The up-neighbours of working site `t`, padding left out.
    pub fn ups_of(&self, t: u32) -> impl Iterator<Item = u32> + '_ {
        let base = t as usize * self.stride;
        self.ups[base..base + self.stride]
            .iter()
            .copied()
            .filter(move |&q| q != self.pad)
    }
}
