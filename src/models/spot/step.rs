//! One step of the spot model: spots enter at the orifice, every spot moves once in a shuffled
//! order and shifts the particles around it, and in the steady regime drained particles return
//! on top.

use super::config::{SpotWalk, Timing, wall_margin};
use super::shift::{EveryMove, ShiftSink};
use super::state::{R_P, Spot, SpotState};
use crate::models::void::lattice::pick_entry;
use crate::rng::SimRng;
use rand::RngExt;

impl SpotState {
    /// Steady regime, free walks: drained particles return on top at random horizontal
    /// positions. (Lattice walks return them where a spot leaves the surface, as voids do.)
    fn return_drained(&mut self, rng: &mut SimRng) {
        if matches!(self.config.walk, SpotWalk::Lattice) {
            return;
        }
        let (w, t) = (self.silo.width(), self.silo.thickness().unwrap_or(0.0));
        while let Some(id) = self.waiting.pop_front() {
            let x = R_P + (w - 2.0 * R_P) * rng.random::<f64>();
            let y = match self.period_y {
                Some(t) => self.silo.wrap_y(t * rng.random::<f64>()),
                None if self.silo.is_3d() => R_P + (t - 2.0 * R_P) * rng.random::<f64>(),
                None => 0.0,
            };
            self.put_back(id, [x, y, self.fill_top]);
        }
    }

    /// Puts the drained particle `id` back into the packing at `p` (d), counting its return.
    fn put_back(&mut self, id: u32, p: [f64; 3]) {
        self.returns[id as usize] += 1;
        self.cells.insert(id, p);
    }

    /// Inserts `1/alpha` spots (at least one) at the orifice: free walks uniformly over it less
    /// the wall margin; the lattice walk at an occupied orifice site, whose particle it drains
    /// at once, as a void would.
    fn insert_spots(&mut self, rng: &mut SimRng, sink: &mut impl ShiftSink) {
        let count = (1.0 / self.config.alpha).round().max(1.0) as usize;
        let margin = wall_margin(&self.config);
        let (w, t) = (self.silo.width(), self.silo.thickness().unwrap_or(0.0));
        let (cx, cy) = self.silo.orifice().center();
        let half = self.silo.orifice().half_x();
        for _ in 0..count {
            if let SpotWalk::Lattice = self.config.walk {
                // Like a void: enter at an occupied orifice site; its particle drains.
                let sites = &self.sites().orifice_sites;
                let occupied: Vec<usize> = (0..sites.len())
                    .filter(|&i| self.occupant_of_site(sites[i]).is_some())
                    .collect();
                let weights = &self.sites().orifice_weights;
                let Some(entry) = pick_entry(&occupied, weights, rng) else {
                    continue;
                };
                let site = self.sites().orifice_sites[entry];
                self.spots_at[site as usize] += 1;
                let p = self.sites().positions[site as usize];
                let below = [p[0], p[1], p[2] - self.sites().kind.layer_spacing()];
                let d_s = [0.0, 0.0, p[2] - below[2]];
                self.shift_into(p, d_s, sink);
                self.spots.push(Spot {
                    position: p,
                    last_step: [0.0; 2],
                    last_move: d_s,
                    site,
                });
                self.spots_inserted += 1;
                continue;
            }
            // Uniform over the orifice less the wall buffer, by rejection.
            let (x_lo, x_hi) = ((cx - half).max(margin), (cx + half).min(w - margin));
            let planar_y = if self.silo.is_3d() { t / 2.0 } else { 0.0 };
            let position = loop {
                let x = x_lo + (x_hi - x_lo) * rng.random::<f64>();
                let y = match self.period_y {
                    _ if !self.silo.is_3d() || self.config.planar => planar_y,
                    Some(t) => self.silo.wrap_y(t * rng.random::<f64>()),
                    None => margin + (t - 2.0 * margin) * rng.random::<f64>(),
                };
                if self
                    .silo
                    .orifice_contains(x, if self.config.planar { cy } else { y })
                {
                    break [x, y, 0.0];
                }
            };
            let last_step = match self.config.walk {
                SpotWalk::Free(walk) => walk.first(rng),
                SpotWalk::Lattice => [0.0; 2],
            };
            self.spots.push(Spot {
                position,
                last_step,
                last_move: [0.0; 3],
                site: u32::MAX,
            });
            self.spots_inserted += 1;
        }
    }

    /// One step: insertion every `kappa` steps, then every spot moves once in a shuffled order.
    /// `on_shift(id, from, to)` sees every particle move.
    pub fn step(&mut self, rng: &mut SimRng, on_shift: impl FnMut(u32, [f64; 3], [f64; 3])) {
        self.step_into(rng, &mut EveryMove(on_shift))
    }

    /// [`Self::step`] into a sink (which may skip moves it does not want).
    pub fn step_into(&mut self, rng: &mut SimRng, sink: &mut impl ShiftSink) {
        if self.steps.is_multiple_of(self.config.kappa) {
            self.insert_spots(rng, sink);
        }
        let n = self.spots.len();
        for i in (1..n).rev() {
            let j = rng.random_range(0..=i);
            self.spots.swap(i, j);
        }
        let margin = wall_margin(&self.config);
        let (w, t) = (self.silo.width(), self.silo.thickness().unwrap_or(0.0));
        let mut k = 0;
        while k < self.spots.len() {
            let mut spot = self.spots[k];
            let target = match self.config.walk {
                SpotWalk::Lattice => {
                    let mut choice = [(0u32, 0u32); 8];
                    let mut count = 0;
                    for &q in self.sites().up(spot.site) {
                        if let Some(p) = self.occupant_of_site(q) {
                            choice[count] = (q, p);
                            count += 1;
                        }
                    }
                    if count == 0 {
                        // The void model's rules: up-neighbours that are all spots mean the
                        // spot is inside the packing, queued behind them, and waits (no
                        // draw, no move); else it is at the free surface and leaves.
                        let ups = self.sites().up(spot.site);
                        if !ups.is_empty() && ups.iter().all(|&q| self.spots_at[q as usize] > 0) {
                            self.waits += 1;
                            k += 1;
                            continue;
                        }
                        None
                    } else {
                        let (q, _) = if count == 1 {
                            choice[0]
                        } else {
                            choice[rng.random_range(0..count)]
                        };
                        self.spots_at[spot.site as usize] -= 1;
                        self.spots_at[q as usize] += 1;
                        spot.site = q;
                        Some(self.sites().positions[q as usize])
                    }
                }
                SpotWalk::Free(walk) => {
                    let h = walk.next(spot.last_step, rng);
                    spot.last_step = h;
                    let mut p = [
                        spot.position[0] + h[0],
                        spot.position[1] + h[1],
                        spot.position[2] + walk.dz,
                    ];
                    p[0] = p[0].clamp(margin, w - margin);
                    // A periodic slab has no front and back walls: the step stays whole (the
                    // centre is wrapped once the move is made).
                    if self.silo.is_3d() && !self.config.planar && self.period_y.is_none() {
                        p[1] = p[1].clamp(margin, t - margin);
                    }
                    (p[2] <= self.retire_above).then_some(p)
                }
            };
            self.spot_moves += 1;
            let Some(target) = target else {
                // A late shift still owed for the spot's last move is paid as it retires.
                if self.config.timing == Timing::Late
                    && !matches!(self.config.walk, SpotWalk::Lattice)
                {
                    self.move_particles(spot.position, spot.last_move, rng, sink);
                }
                match self.config.walk {
                    SpotWalk::Lattice => {
                        self.spots_at[spot.site as usize] -= 1;
                        if let Some(id) = self.waiting.pop_front() {
                            self.put_back(id, self.sites().positions[spot.site as usize]);
                        }
                    }
                    // Free walks return their drained particles at the end of the step
                    // (`return_drained`), on top at random; a retiring spot takes none.
                    SpotWalk::Free(_) => {}
                }
                self.spots.swap_remove(k);
                continue;
            };
            let mut d_s = [
                target[0] - spot.position[0],
                target[1] - spot.position[1],
                target[2] - spot.position[2],
            ];
            if let (Some(t), SpotWalk::Lattice) = (self.period_y, self.config.walk) {
                // A hop across the seam is to the nearest image of the site. (A free walk's
                // target is its unwrapped position plus the step: its move is the step.)
                d_s[1] -= t * (d_s[1] / t).round();
            }
            match self.config.timing {
                Timing::Midpoint => {
                    let mid = [
                        spot.position[0] + 0.5 * d_s[0],
                        self.silo.wrap_y(spot.position[1] + 0.5 * d_s[1]),
                        spot.position[2] + 0.5 * d_s[2],
                    ];
                    self.move_particles(mid, d_s, rng, sink);
                }
                Timing::Late => {
                    let late = spot.last_move;
                    self.move_particles(spot.position, late, rng, sink);
                }
            }
            spot.position = [target[0], self.silo.wrap_y(target[1]), target[2]];
            spot.last_move = d_s;
            self.spots[k] = spot;
            k += 1;
        }
        self.return_drained(rng);
        self.steps += 1;
    }
}
