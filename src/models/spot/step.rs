//! One step of the spot model: spots enter at the orifice, every spot moves once in a shuffled
//! order and shifts the particles around it, and in the steady regime drained particles return
//! on top.

use super::config::{Schedule, SpotWalk, wall_margin};
use super::sink::{EveryMove, ShiftSink, SplitSink};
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
            let top = loop {
                let x = R_P + (w - 2.0 * R_P) * rng.random::<f64>();
                let y = match self.period_y {
                    Some(t) => self.silo.wrap_y(t * rng.random::<f64>()),
                    None if self.silo.is_3d() => R_P + (t - 2.0 * R_P) * rng.random::<f64>(),
                    None => 0.0,
                };
                let p = [x, y, self.fill_top];
                // Uniform over the top's cross-section: a round silo's by rejection from its
                // bounding square (every shape's top is at least 1 d across, so this ends).
                if self.silo.is_box() || self.silo.clear_of_side_walls(p, R_P) {
                    break p;
                }
            };
            self.put_back(id, top);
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
                    && (self.silo.is_box() || self.silo.clear_of_side_walls([x, y, 0.0], margin))
                {
                    break [x, y, 0.0];
                }
            };
            let last_step = match self.config.walk {
                SpotWalk::Free(walk) => walk.first_scaled(
                    self.config
                        .height_scale
                        .as_ref()
                        .map_or(1.0, |s| s.factor(0.0)),
                    rng,
                ),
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

    /// The start of every step: insertion every `kappa` steps, then the spots shuffled.
    pub(super) fn begin_step(&mut self, rng: &mut SimRng, sink: &mut impl ShiftSink) {
        if self.steps.is_multiple_of(self.config.kappa) {
            self.insert_spots(rng, sink);
        }
        let n = self.spots.len();
        for i in (1..n).rev() {
            let j = rng.random_range(0..=i);
            self.spots.swap(i, j);
        }
    }

    /// The end of every step: drained particles return (free walks), the step is counted.
    pub(super) fn end_step(&mut self, rng: &mut SimRng) {
        self.return_drained(rng);
        self.steps += 1;
    }

    /// One step: insertion every `kappa` steps, then every spot moves once in a shuffled order
    /// (or by stripes, `schedule = "stripes"`). `on_shift(id, from, to)` sees every particle
    /// move.
    pub fn step(&mut self, rng: &mut SimRng, on_shift: impl FnMut(u32, [f64; 3], [f64; 3])) {
        self.step_into(rng, &mut EveryMove(on_shift))
    }

    /// [`Self::step`] into a sink (which may skip moves it does not want).
    pub fn step_into(&mut self, rng: &mut SimRng, sink: &mut impl SplitSink) {
        if let (Schedule::Stripes, SpotWalk::Free(walk)) = (self.config.schedule, self.config.walk)
        {
            return self.step_striped(&walk, rng, sink);
        }
        self.begin_step(rng, sink);
        let mut k = 0;
        while k < self.spots.len() {
            let mut spot = self.spots[k];
            let stays = match self.config.walk {
                SpotWalk::Free(walk) => {
                    let retire_above = self.retire_above;
                    let stays = self
                        .mover()
                        .advance(&mut spot, &walk, retire_above, rng, sink);
                    self.absorb_own();
                    stays
                }
                SpotWalk::Lattice => match self.hop(&mut spot, rng, sink) {
                    Some(stays) => stays,
                    None => {
                        k += 1;
                        continue;
                    }
                },
            };
            if stays {
                self.spots[k] = spot;
                k += 1;
            } else {
                self.spots.swap_remove(k);
            }
        }
        self.end_step(rng);
    }

    /// A lattice walk's spot hops to an up-neighbour site holding a particle, chosen at
    /// random, and moves the particles about the hop's midpoint; returns `Some(true)` if it
    /// hopped, `Some(false)` if it left the packing (its site's particle-to-be returns
    /// there), `None` if it waits (blocked, every up-neighbour holding a spot).
    fn hop(
        &mut self,
        spot: &mut Spot,
        rng: &mut SimRng,
        sink: &mut impl ShiftSink,
    ) -> Option<bool> {
        let mut choice = [(0u32, 0u32); 8];
        let mut count = 0;
        for &q in self.sites().up(spot.site) {
            if let Some(p) = self.occupant_of_site(q) {
                choice[count] = (q, p);
                count += 1;
            }
        }
        if count == 0 {
            // The void model's rules: up-neighbours that are all spots mean the spot is
            // inside the packing, queued behind them, and waits (no draw, no move); else it
            // is at the free surface and leaves.
            let ups = self.sites().up(spot.site);
            if !ups.is_empty() && ups.iter().all(|&q| self.spots_at[q as usize] > 0) {
                self.waits += 1;
                return None;
            }
            self.spot_moves += 1;
            self.spots_at[spot.site as usize] -= 1;
            if let Some(id) = self.waiting.pop_front() {
                self.put_back(id, self.sites().positions[spot.site as usize]);
            }
            return Some(false);
        }
        self.spot_moves += 1;
        let (q, _) = if count == 1 {
            choice[0]
        } else {
            choice[rng.random_range(0..count)]
        };
        self.spots_at[spot.site as usize] -= 1;
        self.spots_at[q as usize] += 1;
        spot.site = q;
        let target = self.sites().positions[q as usize];
        let mut d_s = [
            target[0] - spot.position[0],
            target[1] - spot.position[1],
            target[2] - spot.position[2],
        ];
        if let Some(t) = self.period_y {
            // A hop across the seam is to the nearest image of the site.
            d_s[1] -= t * (d_s[1] / t).round();
        }
        self.mover().move_with_timing(spot, d_s, rng, sink);
        self.absorb_own();
        spot.position = [target[0], self.silo.wrap_y(target[1]), target[2]];
        Some(true)
    }
}
