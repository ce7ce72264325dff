//! Flux-normalised vertical velocity profiles `v_z(x)` at requested heights.
//!
//! Normalising by flux (the profile integrates to 1 across the width) removes the models'
//! unrelated time scales. A steady field is averaged over each bin by Gauss quadrature (and
//! through the thickness in 3D); particle models bin this step's displacements whose midpoint
//! falls in a band of one bin's height about each requested height.

use super::{GAUSS3, Probe, Table};
use crate::model::{MoveFilter, Needs, Request, SteadyField, View};
use nalgebra::Point3;

/// Velocity profiles at `heights`.
#[derive(Debug, Clone)]
pub struct VelocityProfile {
    heights: Vec<f64>,
    width: f64,
    thickness: Option<f64>,
    bins: usize,
    /// Per height, per bin: summed downward and horizontal displacement (d).
    sums: Vec<Vec<[f64; 2]>>,
    /// `(height (d), index into heights)` in ascending height (NaN-free: heights are checked).
    sorted: Vec<(f64, usize)>,
}

impl VelocityProfile {
    /// Profiles at `heights` (d) across a silo `width` (d), `thickness` (d) in 3D, in bins of
    /// about `bin` (d) (rounded so that they tile the width).
    pub fn new(heights: Vec<f64>, width: f64, thickness: Option<f64>, bin: f64) -> Self {
        let bins = ((width / bin).round() as usize).max(1);
        let sums = vec![vec![[0.0; 2]; bins]; heights.len()];
        let mut sorted: Vec<(f64, usize)> = heights.iter().copied().zip(0..).collect();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self {
            sorted,
            heights,
            width,
            thickness,
            bins,
            sums,
        }
    }

    fn bin_width(&self) -> f64 {
        self.width / self.bins as f64
    }

    /// Bin averages of `(v_z, u_x)` of a steady field at height `z` (d).
    pub fn field_bins(&self, field: &dyn SteadyField, z: f64) -> Vec<[f64; 2]> {
        let h = self.bin_width();
        let y_points: Vec<(f64, f64)> = match self.thickness {
            None => vec![(0.0, 1.0)],
            Some(t) => {
                let slabs = (t.ceil() as usize).max(1);
                let slab = t / slabs as f64;
                (0..slabs)
                    .flat_map(|s| {
                        GAUSS3.iter().map(move |&(node, w)| {
                            ((s as f64 + 0.5 + 0.5 * node) * slab, 0.5 * w / slabs as f64)
                        })
                    })
                    .collect()
            }
        };
        (0..self.bins)
            .map(|i| {
                let mut acc = [0.0; 2];
                for &(node, w) in &GAUSS3 {
                    let x = (i as f64 + 0.5 + 0.5 * node) * h;
                    for &(y, wy) in &y_points {
                        let s = field.sample(Point3::new(x, y, z));
                        acc[0] += 0.5 * w * wy * s.down;
                        acc[1] += 0.5 * w * wy * s.horizontal[0];
                    }
                }
                acc
            })
            .collect()
    }
}

impl Probe for VelocityProfile {
    fn request(&self) -> Request {
        Request {
            needs: Needs::VELOCITY,
            heights: self.heights.clone(),
            tracer_seeds: Vec::new(),
            tracer_every: u64::MAX,
            top_of_interest: self.heights.iter().copied().fold(0.0, f64::max),
            // Only moves about the heights are binned.
            moves: MoveFilter::about_heights(&self.heights, 0.5 * self.bin_width()),
        }
    }

    fn observe(&mut self, view: &View<'_>) {
        let h = self.bin_width();
        let half = 0.5 * h;
        // The heights in ascending order: a move's bands are found by a binary search, not a
        // test of every height. Each height's sums still take its moves in move order, so
        // the sums are those of testing every height (bit for bit).
        let sorted = &self.sorted;
        for m in view.moves {
            let mid = nalgebra::center(&m.from, &m.to);
            // Heights below `mid.z - half`, less a margin for rounding, cannot hold it.
            let first = sorted.partition_point(|&(height, _)| {
                height < mid.z - half - 1e-9 * (1.0 + mid.z.abs() + half)
            });
            for &(height, k) in &sorted[first..] {
                if height > mid.z + half + 1e-9 * (1.0 + mid.z.abs() + half) {
                    break;
                }
                if (mid.z - height).abs() < half {
                    let i = ((mid.x / h) as usize).min(self.bins - 1);
                    self.sums[k][i][0] += m.from.z - m.to.z;
                    self.sums[k][i][1] += m.to.x - m.from.x;
                }
            }
        }
    }

    fn finish(&mut self, view: &View<'_>) -> Table {
        let h = self.bin_width();
        let mut table = Table::new(
            "profiles",
            &["height [d]", "x [d]", "v_z / Q [1/d]", "u_x / Q [1/d]"],
        );
        for (k, &height) in self.heights.iter().enumerate() {
            let bins = match view.field {
                Some(field) => self.field_bins(field, height),
                None => self.sums[k].clone(),
            };
            let flux: f64 = bins.iter().map(|b| b[0] * h).sum();
            let norm = if flux > 0.0 { 1.0 / flux } else { 0.0 };
            for (i, b) in bins.iter().enumerate() {
                table.push(&[height, (i as f64 + 0.5) * h, b[0] * norm, b[1] * norm]);
            }
        }
        table
    }
}
