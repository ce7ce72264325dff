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
//!
//! One file per measurement, re-exported here: `grid.rs` (the pair search), `badness.rs` (B
//! and close pairs), `g_r.rs` (the radial distribution), `solid_fraction.rs` (the interior's
//! bulk value and the map) and `kept.rs` (neighbours kept); this file holds the box and the
//! probe that takes the snapshots.

mod badness;
mod g_r;
mod grid;
mod kept;
mod solid_fraction;
#[cfg(test)]
mod test_lattices;

pub use badness::{badness, pairs_closer_than};
pub use g_r::radial_distribution;
pub use grid::NeighbourGrid;
pub use kept::{FIRST_NEIGHBOUR_CUTOFF, fraction_kept, neighbour_pairs};
pub use solid_fraction::{SolidFractionMap, interior_density, packing_fraction_map};

use crate::model::{Needs, Request, View};
use crate::probe::{Probe, Table};
use std::f64::consts::PI;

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
    use crate::probe::packing::test_lattices::{FCC_SPACING, fcc};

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
        let view = |drained: f64| View::of_particles(&set, &[], drained);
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
}
