//! Flux-normalised vertical velocity profiles `v_z(x)` at requested heights.
//!
//! Normalising by flux (the profile integrates to 1 across the width) removes the models'
//! unrelated time scales. A steady field is averaged over each bin by Gauss quadrature (and
//! through the thickness in 3D); particle models bin this step's displacements whose midpoint
//! falls in a band of one bin's height about each requested height.
//!
//! A lattice model's move is spread evenly over its cell about its midpoint, one period of
//! the lattice's columns wide and one layer spacing high ([`View::move_cell`]): its
//! particles stand for cells. Binned as points, a 2 d bin holds one or two columns of a
//! triangular lattice of spacing 1.5 d, and the comb this leaves in the profile moves with
//! the spacing: between the void model at 1.5 d and at 1.475 d the relative L2 distance was
//! 0.30 at 2 d bins, at 1.35 d 0.16, so a fit of the spacing saw the comb, not the flow.
//! Likewise a band one bin high holds one or two layers, so the heights it samples jump
//! with the spacing, which matters near the orifice, where the flow widens fast.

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
            // Only moves about the heights are binned (a model whose moves count over a
            // cell widens the bands by half of it).
            moves: MoveFilter::about_heights(&self.heights, 0.5 * self.bin_width()),
        }
    }

    fn observe(&mut self, view: &View<'_>) {
        let h = self.bin_width();
        let half = 0.5 * h;
        let [cell_x, cell_z] = view.move_cell;
        // How far from a height a move's midpoint may lie and still count: half a band, and
        // half a cell more for a lattice model's move.
        let reach = half + 0.5 * cell_z;
        // The heights in ascending order: a move's bands are found by a binary search, not a
        // test of every height. Each height's sums still take its moves in move order, so
        // the sums are those of testing every height (bit for bit).
        let sorted = &self.sorted;
        for m in view.moves {
            let mid = nalgebra::center(&m.from, &m.to);
            // Heights below `mid.z - reach`, less a margin for rounding, cannot hold it.
            let margin = 1e-9 * (1.0 + mid.z.abs() + reach);
            let first = sorted.partition_point(|&(height, _)| height < mid.z - reach - margin);
            for &(height, k) in &sorted[first..] {
                if height > mid.z + reach + margin {
                    break;
                }
                // A point counts if it lies in the band; a cell by its share of the band.
                let share = if cell_z > 0.0 {
                    let lo = (mid.z - 0.5 * cell_z).max(height - half);
                    let hi = (mid.z + 0.5 * cell_z).min(height + half);
                    (hi - lo).max(0.0) / cell_z
                } else if (mid.z - height).abs() < half {
                    1.0
                } else {
                    0.0
                };
                if share == 0.0 {
                    continue;
                }
                let add = [share * (m.from.z - m.to.z), share * (m.to.x - m.from.x)];
                if cell_x > 0.0 {
                    deposit_spread(&mut self.sums[k], h, self.width, mid.x, cell_x, add);
                } else {
                    let i = ((mid.x / h) as usize).min(self.bins - 1);
                    self.sums[k][i][0] += add[0];
                    self.sums[k][i][1] += add[1];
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

/// Each step's profile sums kept apart (a one-run reference, a DEM replay, whose noise the
/// comparison estimates by a block bootstrap over its steps): per step, height and bin the
/// summed downward displacement (d), unnormalised, so that any set of steps sums and
/// normalises to the profile of those steps.
#[derive(Debug, Clone)]
pub struct StepProfiles {
    inner: VelocityProfile,
    step: usize,
    /// (step, height index, bin, summed downward displacement [d]) of the non-empty bins.
    rows: Vec<(usize, usize, usize, f64)>,
}

impl StepProfiles {
    /// As [`VelocityProfile::new`]: `heights` (d), `width` (d), `thickness` (d, 3D), `bin` (d).
    pub fn new(heights: Vec<f64>, width: f64, thickness: Option<f64>, bin: f64) -> Self {
        Self {
            inner: VelocityProfile::new(heights, width, thickness, bin),
            step: 0,
            rows: Vec::new(),
        }
    }
}

impl Probe for StepProfiles {
    fn request(&self) -> Request {
        self.inner.request()
    }

    fn observe(&mut self, view: &View<'_>) {
        for sums in &mut self.inner.sums {
            sums.fill([0.0; 2]);
        }
        self.inner.observe(view);
        for (k, sums) in self.inner.sums.iter().enumerate() {
            for (i, b) in sums.iter().enumerate() {
                if b[0] != 0.0 {
                    self.rows.push((self.step, k, i, b[0]));
                }
            }
        }
        self.step += 1;
    }

    fn finish(&mut self, _view: &View<'_>) -> Table {
        let h = self.inner.bin_width();
        let mut table = Table::new(
            "profile_steps",
            &["step", "height [d]", "x [d]", "summed v_z [d]"],
        );
        for &(step, k, i, v) in &self.rows {
            table.push(&[step as f64, self.inner.heights[k], (i as f64 + 0.5) * h, v]);
        }
        table
    }
}

/// Adds `add` to `bins` (of width `h`, d, across `[0, width]`) spread evenly over the
/// interval of length `spread` (d) centred on `x` (d), that interval kept inside the silo so
/// that nothing is lost at the walls.
fn deposit_spread(bins: &mut [[f64; 2]], h: f64, width: f64, x: f64, spread: f64, add: [f64; 2]) {
    let lo = (x - 0.5 * spread).clamp(0.0, (width - spread).max(0.0));
    let hi = (lo + spread).min(width);
    let last = bins.len() - 1;
    let (first, end) = (((lo / h) as usize).min(last), ((hi / h) as usize).min(last));
    for (i, bin) in bins.iter_mut().enumerate().take(end + 1).skip(first) {
        let left = (i as f64 * h).max(lo);
        let right = if i == last {
            hi
        } else {
            ((i + 1) as f64 * h).min(hi)
        };
        let share = (right - left).max(0.0) / (hi - lo);
        bin[0] += share * add[0];
        bin[1] += share * add[1];
    }
}

#[cfg(test)]
mod tests {
    use super::deposit_spread;

    #[test]
    fn a_spread_move_shares_itself_by_overlap_and_loses_nothing_at_the_walls() {
        let mut bins = vec![[0.0; 2]; 5];
        // [1.75, 2.75] over bins of 2 d: a quarter in bin 0, three quarters in bin 1.
        deposit_spread(&mut bins, 2.0, 10.0, 2.25, 1.0, [4.0, -8.0]);
        assert!((bins[0][0] - 1.0).abs() < 1e-15 && (bins[1][0] - 3.0).abs() < 1e-15);
        assert!((bins[0][1] + 2.0).abs() < 1e-15 && (bins[1][1] + 6.0).abs() < 1e-15);
        // Against a wall the interval is moved inside: all of it in the last bin.
        deposit_spread(&mut bins, 2.0, 10.0, 9.9, 1.0, [1.0, 0.0]);
        assert!((bins[4][0] - 1.0).abs() < 1e-15);
        let total: f64 = bins.iter().map(|b| b[0]).sum();
        assert!((total - 5.0).abs() < 1e-14);
    }

    #[test]
    fn spread_over_the_column_period_a_comb_of_columns_fills_bins_evenly() {
        // Columns every 0.75 d (a triangular lattice of spacing 1.5 d) in bins of 2 d:
        // as points, bins hold 2 or 3 columns; spread over 0.75 d each bin holds 2 2/3.
        let (h, width, period) = (2.0, 12.0, 0.75);
        let mut points = [[0.0; 2]; 6];
        let mut spread = [[0.0; 2]; 6];
        for c in 0..16 {
            let x = 0.375 + c as f64 * period;
            points[((x / h) as usize).min(5)][0] += 1.0;
            deposit_spread(&mut spread, h, width, x, period, [1.0, 0.0]);
        }
        assert!(points.iter().any(|b| b[0] == 2.0) && points.iter().any(|b| b[0] == 3.0));
        for b in &spread {
            assert!((b[0] - 8.0 / 3.0).abs() < 1e-12, "{b:?}");
        }
    }
}
