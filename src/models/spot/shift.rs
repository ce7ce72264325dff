//! The particle shift of a spot move and the relaxation after it: the hot loop of the spot
//! model.
//!
//! In a slab periodic in y the shift sums over the spot's images (the module docs of
//! [`super`] say why): the query finds every (particle, image) pair in range, a particle
//! near two images takes both shares, and the normalisation counts every pair. Shifted
//! particles wrap back into `0 <= y < T` (and are re-binned when they do). The relaxation
//! finds its neighbourhood through the images too, keeps each particle once (mobile if any
//! image of the centre has it in the mobile range) and pushes pairs apart along the nearest
//! image's line of centres, with no front and back walls.

use super::SpotState;
use super::cells::Found;
use super::config::{Influence, Relaxation, influence_range};
use super::relax;
use super::state::{R_P, ShiftStats};
use crate::models::void::Regime;
use crate::rng::SimRng;
use rand::RngExt;

/// What sees the particle moves of a spot step: each move is offered to
/// [`ShiftSink::record`], except those of a spot shift whose every move a sink has said it
/// does not want ([`ShiftSink::wants`], asked once per shift with a sound bound on the
/// heights of its moves' midpoints). [`EveryMove`] makes a sink of an `FnMut(id, from, to)`.
pub trait ShiftSink {
    /// Whether moves whose midpoints `(from.z + to.z) * 0.5` lie in `lo..=hi` (d) may be
    /// wanted; `false` lets the shift skip [`ShiftSink::record`] for all of them.
    #[inline(always)]
    fn wants(&self, _lo: f64, _hi: f64) -> bool {
        true
    }
    /// Particle `id` moved from `from` to `to` (d).
    fn record(&mut self, id: u32, from: [f64; 3], to: [f64; 3]);
}

/// A sink that wants every move and hands it to the closure `(id, from, to)`.
pub struct EveryMove<F>(pub F);

impl<F: FnMut(u32, [f64; 3], [f64; 3])> ShiftSink for EveryMove<F> {
    #[inline(always)]
    fn record(&mut self, id: u32, from: [f64; 3], to: [f64; 3]) {
        (self.0)(id, from, to)
    }
}

impl SpotState {
    /// The influence range (d).
    pub fn range(&self) -> f64 {
        influence_range(&self.config)
    }

    /// A spot's weight for a particle at squared distance `r2` (d^2) from its centre.
    fn weight(&self, r2: f64) -> f64 {
        match self.config.influence {
            Influence::Step => 1.0,
            Influence::Bump { cutoff } => {
                let s = 1.0 - r2 / (cutoff * cutoff);
                s * s
            }
        }
    }

    /// Shifts the particles around `centre` (d) by `-alpha w_i d_s / sum w` for a spot move
    /// `d_s` (d); `on_shift(id, from, to)` sees every shift. Frozen: computed, not applied.
    pub fn shift(
        &mut self,
        centre: [f64; 3],
        d_s: [f64; 3],
        on_shift: impl FnMut(u32, [f64; 3], [f64; 3]),
    ) -> ShiftStats {
        self.shift_into(centre, d_s, &mut EveryMove(on_shift))
    }

    /// [`Self::shift`] into a sink.
    pub fn shift_into(
        &mut self,
        centre: [f64; 3],
        d_s: [f64; 3],
        sink: &mut impl ShiftSink,
    ) -> ShiftStats {
        let mut scratch = std::mem::take(&mut self.found);
        let count = match self.period_y {
            Some(t) => self
                .cells
                .query_images(centre, self.range(), t, &mut scratch),
            None => self.cells.query(centre, self.range(), &mut scratch),
        };
        let found = &scratch[..count];
        let mut stats = ShiftStats {
            particles: count,
            ..ShiftStats::default()
        };
        if count == 0 {
            self.found = scratch;
            return stats;
        }
        let step = matches!(self.config.influence, Influence::Step);
        // Weights are cheap: computed again in the loop rather than stored.
        let total = match self.config.constant_occupancy {
            Some(n) => n,
            None if step => count as f64,
            None => found.iter().map(|f| self.weight(f.r2)).sum(),
        };
        let scale = -self.config.alpha / total;
        let frozen = self.config.frozen;
        // A shifted particle starts within the range of the centre's height and moves by at
        // most |scale d_s,z| (w <= 1) or up to the floor's R_P (confinement): its midpoint
        // lies within this of the centre's height (1 d to spare).
        let reach = self.range() + (scale * d_s[2]).abs() + 1.0;
        let record = sink.wants(centre[2] - reach, centre[2] + reach);
        for f in found.iter() {
            let w = if step { 1.0 } else { self.weight(f.r2) };
            let entry = self.cells.entry(f);
            let from = entry.position;
            let d = [scale * w * d_s[0], scale * w * d_s[1], scale * w * d_s[2]];
            for (total, part) in stats.sum.iter_mut().zip(d) {
                *total += part;
            }
            let to = [from[0] + d[0], from[1] + d[1], from[2] + d[2]];
            if record {
                sink.record(entry.id, from, to);
            }
            if !frozen {
                self.place(f, entry.id, to, d);
            }
        }
        self.particle_updates += count as u64;
        self.found = scratch;
        self.settle_moved();
        stats
    }

    /// Moves the found entry of particle `id` by `d` to `to` (d), confined; a particle that
    /// leaves through the orifice or outgrows its cell is queued for [`Self::settle_moved`].
    #[inline(always)]
    fn place(&mut self, f: &Found, id: u32, mut to: [f64; 3], d: [f64; 3]) {
        // Across the seam of a periodic slab: back into the period, and into the cell there.
        let mut wrapped = false;
        if let Some(t) = self.period_y
            && !(0.0..t).contains(&to[1])
        {
            to[1] = crate::silo::wrap(to[1], t);
            wrapped = true;
        }
        let (to, leaves) = self.confine(to);
        if leaves {
            self.leaving.push(id);
        }
        let step = d[0].abs().max(d[1].abs()).max(d[2].abs());
        if self.cells.set_position(f, to, step) || wrapped {
            self.rebin.push(id);
        }
    }

    /// Re-bins and drains the particles [`Self::place`] queued: entries move only once a
    /// query's slots are no longer needed.
    fn settle_moved(&mut self) {
        for id in std::mem::take(&mut self.rebin) {
            self.cells.rebin(id);
        }
        let leaving = std::mem::take(&mut self.leaving);
        for &id in &leaving {
            // A particle shifted through two images of a spot is queued twice: drain it once.
            if self.cells.position(id).is_none() {
                continue;
            }
            self.cells.remove(id);
            self.drained += 1;
            if self.config.regime == Regime::Steady {
                self.waiting.push_back(id);
            }
        }
        self.leaving = leaving;
        self.leaving.clear();
    }

    /// Relaxes the packing around `centre` (d), Rycroft et al. 2006: the particles within
    /// `r_s + d` are mobile, those in the next 1 d shell fixed; one Jacobi pass pushes every
    /// overlapping pair apart by `push` times its overlap (half each between mobile particles)
    /// and particles off the walls. `on_shift(id, from, to)` sees every move.
    pub fn relax(&mut self, centre: [f64; 3], on_shift: impl FnMut(u32, [f64; 3], [f64; 3])) {
        self.relax_into(centre, &mut EveryMove(on_shift))
    }

    /// [`Self::relax`] into a sink (which filters each move itself: no bound on the heights
    /// is asked for).
    pub fn relax_into(&mut self, centre: [f64; 3], sink: &mut impl ShiftSink) {
        // Mobile: everything the move shifted (r_s, or the bump's cutoff) plus one diameter.
        let shifted = match self.config.influence {
            Influence::Step => self.config.radius,
            Influence::Bump { cutoff } => cutoff,
        };
        let mobile_range = shifted + 1.0;
        let mut found = std::mem::take(&mut self.relax_found);
        let count = match self.period_y {
            Some(t) => self
                .cells
                .query_images(centre, mobile_range + 1.0, t, &mut found),
            None => self.cells.query(centre, mobile_range + 1.0, &mut found),
        };
        found.truncate(count);
        if self.period_y.is_some() {
            // Each particle once, at its distance to the nearest image of the centre.
            found.sort_unstable_by(|a, b| {
                (a.cell, a.index, a.r2)
                    .partial_cmp(&(b.cell, b.index, b.r2))
                    .expect("finite distances")
            });
            found.dedup_by(|later, first| (later.cell, later.index) == (first.cell, first.index));
        }
        // Mobile particles first: the pass moves the first `mobile` points.
        let mut mobile = 0;
        for k in 0..found.len() {
            if found[k].r2 <= mobile_range * mobile_range {
                found.swap(k, mobile);
                mobile += 1;
            }
        }
        let mut points = std::mem::take(&mut self.relax_points);
        points.clear();
        points.extend(found.iter().map(|f| self.cells.entry(f).position));
        let [w, t] = self.walls;
        let push = self.config.relax.push;
        let silo = &self.silo;
        let mut moves = std::mem::take(&mut self.relax_moves);
        let wall = |p| relax::wall_push(p, w, t, push, |x, y| silo.orifice_contains(x, y));
        match self.period_y {
            Some(period) => self
                .relaxer
                .pass_periodic_y(&points, mobile, push, period, wall, &mut moves),
            None => self.relaxer.pass(&points, mobile, push, wall, &mut moves),
        }
        for (k, &d) in moves.iter().enumerate() {
            if d == [0.0; 3] {
                continue;
            }
            let from = points[k];
            let to = [from[0] + d[0], from[1] + d[1], from[2] + d[2]];
            let id = self.cells.entry(&found[k]).id;
            sink.record(id, from, to);
            self.place(&found[k], id, to, d);
        }
        self.relaxations += 1;
        self.relaxed_particles += mobile as u64;
        self.relax_found = found;
        self.relax_points = points;
        self.relax_moves = moves;
        self.settle_moved();
    }

    /// Shifts the particles for a spot move `d_s` (d) about `centre` (d), then relaxes the
    /// packing there if this move is one the configuration relaxes after.
    pub(super) fn move_particles(
        &mut self,
        centre: [f64; 3],
        d_s: [f64; 3],
        rng: &mut SimRng,
        sink: &mut impl ShiftSink,
    ) {
        self.shift_into(centre, d_s, sink);
        if d_s == [0.0; 3] {
            // Nothing moved (a late shift's first step): nothing to relax.
            return;
        }
        let relax = match self.config.relax.when {
            Relaxation::Off => false,
            Relaxation::Every => true,
            Relaxation::OneIn(k) => rng.random_range(0..k) == 0,
        };
        if relax {
            self.relax_into(centre, sink);
        }
    }

    /// Confines a shifted centre to the box; returns it and whether it left through the
    /// orifice (its centre crossed the floor over the opening).
    #[inline(always)]
    fn confine(&self, mut p: [f64; 3]) -> ([f64; 3], bool) {
        let [w, t] = self.walls;
        p[0] = p[0].clamp(R_P, w - R_P);
        if t > 0.0 {
            p[1] = p[1].clamp(R_P, t - R_P);
        }
        if p[2] < R_P {
            // A lattice walk's particle moves by whole hops, so it stands exactly on its
            // entry column.
            let open = self.silo.orifice_contains(p[0], p[1])
                || self
                    .entry_columns
                    .iter()
                    .any(|c| c[0] == p[0] && c[1] == p[1]);
            if p[2] < 0.0 && open {
                return (p, true);
            }
            if !open {
                p[2] = R_P;
            }
        }
        (p, false)
    }
}
