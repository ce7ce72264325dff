//! Residence times: how much drains before a particle released at a given height and radius
//! leaves the silo, on the common clock (drained volume, particle volumes).
//!
//! A particle model releases every particle whose start lies within half a layer of a release
//! height; each one's residence is the drained volume at the end of the step in which it left
//! the packing (drained, or put back on top in a steady run), and NaN if it is still inside
//! at the end (the run is too short to tell: read it as "more than the run drained").
//!
//! A steady field (the CKM) releases tracers on a grid (`spacing` apart across the width,
//! and through the thickness unless the orifice is a slot, whose field does not depend on y)
//! and follows each down its streamline to the floor: its residence is the travel time
//! divided by the time a step lasts, times the volume a step drains. It is never censored:
//! the field is steady, so the run's length does not limit it.
//!
//! The radius is the horizontal distance from the orifice's centre: `|x - x_h|` for a slot,
//! the distance in the floor's plane for a rectangle or a disc.

use super::{Probe, Table};
use crate::model::{MoveFilter, Needs, Request, View};
use crate::models::ckm::{TRACER_TOLERANCE, tracer};
use crate::silo::{Orifice, Silo};
use nalgebra::Point3;

/// Where and how residence times are released.
#[derive(Debug, Clone, PartialEq)]
pub struct Release {
    /// Release heights (d).
    pub heights: Vec<f64>,
    /// Thickness (d) of the layer about each height whose particles are released.
    pub layer: f64,
    /// Spacing (d) of a field model's tracer grid.
    pub spacing: f64,
}

/// The residence probe of one model's run.
pub struct Residence {
    release: Release,
    silo: Silo,
    /// Particle models: (id, release index, start), and the drained volume at its exit.
    tracked: Vec<(usize, usize, Point3<f64>)>,
    left: Vec<f64>,
    steps: u64,
}

impl Residence {
    /// Residence times of particles released as `release` says in `silo`.
    pub fn new(silo: &Silo, release: Release) -> Self {
        Self {
            release,
            silo: silo.clone(),
            tracked: Vec::new(),
            left: Vec::new(),
            steps: 0,
        }
    }

    /// The radius (d) of `p` about the orifice's centre.
    pub fn radius(silo: &Silo, p: &Point3<f64>) -> f64 {
        let (cx, cy) = silo.orifice().center();
        match silo.orifice() {
            Orifice::Slot { .. } => (p.x - cx).abs(),
            _ => (p.x - cx).hypot(p.y - cy),
        }
    }

    /// A field model's release points at height `z` (d).
    fn grid(&self, z: f64) -> Vec<Point3<f64>> {
        let s = self.release.spacing;
        let across = |extent: f64| -> Vec<f64> {
            let n = ((extent / s).floor() as usize).max(1);
            let margin = 0.5 * (extent - (n - 1) as f64 * s);
            (0..n).map(|i| margin + i as f64 * s).collect()
        };
        let ys = match (self.silo.thickness(), self.silo.orifice()) {
            (None, _) => vec![0.0],
            (Some(t), Orifice::Slot { .. }) => vec![t / 2.0],
            (Some(t), _) => across(t),
        };
        // Points of the bounding box outside the walls (a hopper's, a round silo's) are none.
        across(self.silo.width())
            .into_iter()
            .flat_map(|x| ys.iter().map(move |&y| Point3::new(x, y, z)))
            .filter(|p| self.silo.contains(p.x, p.y, p.z))
            .collect()
    }
}

impl Probe for Residence {
    fn request(&self) -> Request {
        Request {
            // The CKM follows its streamlines through every level (MAP); particle models
            // are followed through their particle set.
            needs: Needs::TRACERS | Needs::MAP,
            heights: Vec::new(),
            tracer_seeds: Vec::new(),
            tracer_every: u64::MAX,
            moves: MoveFilter::default(),
            top_of_interest: self.release.heights.iter().copied().fold(0.0, f64::max)
                + 0.5 * self.release.layer,
        }
    }

    fn start(&mut self, view: &View<'_>) {
        let Some(set) = view.particles else {
            return;
        };
        let half = 0.5 * self.release.layer;
        for id in 0..set.count() {
            let Some(p) = set.position(id) else {
                continue;
            };
            for (k, &h) in self.release.heights.iter().enumerate() {
                if (h - half..h + half).contains(&p.z) {
                    self.tracked.push((id, k, p));
                }
            }
        }
        self.left = vec![f64::NAN; self.tracked.len()];
    }

    fn observe(&mut self, view: &View<'_>) {
        self.steps += 1;
        let Some(set) = view.particles else {
            return;
        };
        for (k, &(id, _, _)) in self.tracked.iter().enumerate() {
            if self.left[k].is_nan() && (set.position(id).is_none() || set.returns(id) > 0) {
                self.left[k] = view.drained;
            }
        }
    }

    fn finish(&mut self, view: &View<'_>) -> Table {
        let mut table = Table::new(
            "residence",
            &[
                "release [d]",
                "x [d]",
                "y [d]",
                "z [d]",
                "radius [d]",
                "drained at exit [V_p]",
            ],
        );
        if let Some(field) = view.field {
            // Drained volume per unit of field time: a step drains drained / steps.
            let per_time = if self.steps > 0 {
                view.drained / self.steps as f64 / view.step_duration
            } else {
                f64::NAN
            };
            for &h in &self.release.heights {
                for p in self.grid(h) {
                    let (time, _) = tracer::travel_time(field, p, TRACER_TOLERANCE);
                    let r = Self::radius(&self.silo, &p);
                    table.push(&[h, p.x, p.y, p.z, r, time * per_time]);
                }
            }
            return table;
        }
        for (k, &(_, release, p)) in self.tracked.iter().enumerate() {
            let r = Self::radius(&self.silo, &p);
            table.push(&[
                self.release.heights[release],
                p.x,
                p.y,
                p.z,
                r,
                self.left[k],
            ]);
        }
        table
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::silo::ShapeKeys;

    /// In a cylinder of radius 4 d the CKM's release grid (1 d apart over the 8 d square)
    /// keeps only the points inside the walls: the 52 lattice points (x, y) = (i + 0.5,
    /// j + 0.5) within 4 d of the axis (4, 4), where the bounding box holds 64.
    #[test]
    fn a_round_silos_release_grid_lies_inside_its_walls() {
        let keys = ShapeKeys {
            shape: Some("cylinder".into()),
            radius: Some(4.0),
            ..Default::default()
        };
        let disc = Orifice::Disc {
            center_x: 4.0,
            center_y: 4.0,
            radius: 1.0,
        };
        let silo = Silo::shaped(None, None, 20.0, disc, &keys).unwrap();
        let release = Release {
            heights: vec![10.0],
            layer: 1.0,
            spacing: 1.0,
        };
        let grid = Residence::new(&silo, release).grid(10.0);
        assert!(grid.iter().all(|p| (p.x - 4.0).hypot(p.y - 4.0) <= 4.0));
        assert_eq!(grid.len(), 52);
    }
}
