//! The particle shift of a spot move, the hot loop of the spot model, on a [`Mover`] (the
//! move's read-only environment, the cells it may change, a worker's scratch), and a free
//! spot's step with its timing. The relaxation after a move is in [`super::relaxing`].
//!
//! In a slab periodic in y the shift sums over the spot's images (the module docs of
//! [`super`] say why): the query finds every (particle, image) pair in range, a particle
//! near two images takes both shares, and the normalisation counts every pair. Shifted
//! particles wrap back into `0 <= y < T` (and are re-binned when they do).

use super::cells::{CellWindow, Entry, Found};
use super::config::{Influence, Relaxation, SpotConfig, Timing, influence_range, wall_margin};
use super::relax::Relaxer;
use super::sink::ShiftSink;
use super::state::{R_P, ShiftStats, Spot};
use super::walk::Walk;
use crate::rng::SimRng;
use crate::silo::Silo;
use rand::RngExt;

/// What a spot move reads and never writes: the configuration and the silo's geometry.
#[derive(Clone, Copy)]
pub(super) struct MoveEnv<'a> {
    pub config: &'a SpotConfig,
    pub silo: &'a Silo,
    /// Width and thickness (d; thickness 0 in 2D and in a periodic slab).
    pub walls: [f64; 2],
    /// The period in y (d) of a periodic slab.
    pub period_y: Option<f64>,
    /// The lattice walk's entry columns outside the opening (see `SpotState`).
    pub entry_columns: &'a [[f64; 2]],
    /// Where a particle's centre may be across x and through y (d): `R_P` from the walls
    /// (y unbounded without front and back walls).
    bounds: [[f64; 2]; 2],
    /// Whether the silo has walls other than its bounding box's (inclined or curved), which
    /// particles and spots are also kept off.
    shaped: bool,
}

impl<'a> MoveEnv<'a> {
    /// The environment of a state's moves: `walls` its width and thickness (d; thickness 0
    /// without front and back walls).
    pub fn new(
        config: &'a SpotConfig,
        silo: &'a Silo,
        walls: [f64; 2],
        period_y: Option<f64>,
        entry_columns: &'a [[f64; 2]],
    ) -> Self {
        let [w, t] = walls;
        let y = if t > 0.0 {
            [R_P, t - R_P]
        } else {
            [f64::NEG_INFINITY, f64::INFINITY]
        };
        Self {
            config,
            silo,
            walls,
            period_y,
            entry_columns,
            bounds: [[R_P, w - R_P], y],
            shaped: !silo.is_box(),
        }
    }
}

/// A spot move's scratch space and what it leaves to be settled: one per batch running at
/// once (the serial schedule's one), reused between moves so that the hot path never
/// allocates once it has seen its largest neighbourhood. [`SpotState`] takes in its counters, drained and spilled particles
/// (`SpotState::absorb`).
#[derive(Debug, Clone, Default)]
pub(super) struct Worker {
    /// The relaxation pass and its local grid.
    pub(super) relaxer: Relaxer,
    /// Scratch of a relaxation in a periodic slab: the places of the particle-image pairs
    /// found around the move.
    pub(super) relax_found: Vec<Found>,
    /// Scratch of a relaxation: their positions (d).
    pub(super) relax_points: Vec<[f64; 3]>,
    /// Scratch of a relaxation: the moves (d) the pass gives them.
    pub(super) relax_moves: Vec<[f64; 3]>,
    /// Scratch of a shift: the particles within the spot's range.
    found: Vec<Found>,
    /// Scratch of a gathered shift: the cells it visits.
    pub(super) gather_cells: Vec<usize>,
    /// The memory of a gathered shift's or a relaxation's list of entries (`reuse`): the
    /// list borrows the cells, so it cannot be kept between moves, but its allocation can.
    pub(super) gathered: Vec<(usize, f64)>,
    /// Particles a shift moved out of their cells, to re-bin once the query is done.
    rebin: Vec<u32>,
    /// Particles a shift moved out through the orifice, to drain once the query is done.
    leaving: Vec<u32>,
    /// Particles drained through the orifice, in order.
    pub drained: Vec<u32>,
    /// Particles moved out of the window's layers (id, position in d), to insert once it is
    /// gone (a striped step's windows leave a margin no realistic move crosses).
    pub spilled: Vec<(u32, [f64; 3])>,
    /// Spot moves made (waits are not moves).
    pub spot_moves: u64,
    /// Particle shifts applied (or, frozen, computed).
    pub particle_updates: u64,
    /// Relaxation passes run.
    pub relaxations: u64,
    /// Mobile particles the relaxation passes moved (or examined).
    pub relaxed_particles: u64,
}

/// A spot move in the making: the environment, the cells it may change and its scratch.
pub(super) struct Mover<'e, 'w> {
    pub env: MoveEnv<'e>,
    pub cells: CellWindow<'w>,
    pub work: &'w mut Worker,
}

impl MoveEnv<'_> {
    /// The influence range (d).
    #[inline]
    fn range(&self) -> f64 {
        influence_range(self.config)
    }

    /// The plan of a shift by `d_s` (d) about `centre` (d) whose weights sum to `total`.
    fn plan(
        &self,
        centre: [f64; 3],
        d_s: [f64; 3],
        total: f64,
        sink: &mut impl ShiftSink,
    ) -> ShiftPlan {
        let scale = -self.config.alpha / total;
        // A shifted particle starts within the range of the centre's height and moves by at
        // most |scale d_s,z| (w <= 1) or up to the floor's R_P (confinement): its midpoint
        // lies within this of the centre's height (1 d to spare).
        let reach = self.range() + (scale * d_s[2]).abs() + 1.0;
        // A step's weight is 1: `scale * 1.0` is `scale`, so these are the bits each
        // particle's move would have.
        let d = [scale * d_s[0], scale * d_s[1], scale * d_s[2]];
        ShiftPlan {
            scale,
            d_s,
            step: matches!(self.config.influence, Influence::Step),
            step_move: (d, largest_component(d)),
            record: sink.wants(centre[2] - reach, centre[2] + reach),
            frozen: self.config.frozen,
        }
    }

    /// The sum of the weights of a shift's particles at squared distances `r2s` (d^2): the
    /// constant occupancy if one is set, else their count (a step) or their weights summed
    /// in order (any other shape).
    fn occupancy(&self, r2s: impl ExactSizeIterator<Item = f64>) -> f64 {
        match (self.config.constant_occupancy, self.config.influence) {
            (Some(n), _) => n,
            (None, Influence::Step) => r2s.len() as f64,
            (None, _) => r2s.map(|r2| self.weight(r2)).sum(),
        }
    }

    /// A spot's weight for a particle at squared distance `r2` (d^2) from its centre.
    #[inline(always)]
    fn weight(&self, r2: f64) -> f64 {
        self.config.influence.weight(r2)
    }

    /// Confines a shifted centre to the silo (its bounding box, the closed floor and, in a
    /// shaped silo, `R_P` off the side walls along their normals); returns it and whether it
    /// left through the orifice (its centre crossed the floor over the opening).
    #[inline(always)]
    fn confine(&self, mut p: [f64; 3]) -> ([f64; 3], bool) {
        let [x, y] = self.bounds;
        let within = |v: f64, [lo, hi]: [f64; 2]| {
            // Comparisons rather than f64::max and min (which also test for NaN, never a
            // position): the same for every finite position, and no check of the bounds on
            // every particle as clamp makes.
            let v = if v < lo { lo } else { v };
            if v > hi { hi } else { v }
        };
        p[0] = within(p[0], x);
        p[1] = within(p[1], y);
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
        if self.shaped {
            p = self.silo.keep_off_side_walls(p, R_P);
        }
        (p, false)
    }

    /// Moves `entry` to `to` (d), confined, by a move whose largest component is `step` (d,
    /// [`largest_component`]); a particle that leaves through the orifice or outgrows its
    /// cell is queued in `work` for [`Mover::settle_moved`]. Returns where it landed (d).
    #[inline(always)]
    pub(super) fn place(
        &self,
        work: &mut Worker,
        entry: &mut Entry,
        to: [f64; 3],
        step: f64,
    ) -> [f64; 3] {
        let (at, wrapped) = self.wrap(to);
        let (at, leaves) = self.confine(at);
        if leaves {
            work.leaving.push(entry.id);
        }
        if entry.advance(at, step) || wrapped {
            work.rebin.push(entry.id);
        }
        at
    }

    /// `to` (d) back into a periodic slab's period, and whether it had left it.
    #[inline(always)]
    fn wrap(&self, mut to: [f64; 3]) -> ([f64; 3], bool) {
        // Across the seam of a periodic slab: back into the period, and into the cell there.
        if let Some(t) = self.period_y
            && !(0.0..t).contains(&to[1])
        {
            to[1] = crate::silo::wrap(to[1], t);
            return (to, true);
        }
        (to, false)
    }

    /// The end (d) of the move made by a particle sent to `to` (d) that landed at `at` (d,
    /// where [`Self::place`] put it): `at`, but not wrapped into a periodic slab's period (a
    /// periodic slab is unbounded in y, so confinement never changes y there and the y asked
    /// for is the move's own). This, not the move asked for, is what probes are offered: a
    /// particle pushed into the floor beside the opening stays on it, and its velocity is
    /// what it did (issue 33).
    #[inline(always)]
    pub(super) fn made(&self, at: [f64; 3], to: [f64; 3]) -> [f64; 3] {
        if self.period_y.is_some() {
            [at[0], to[1], at[2]]
        } else {
            at
        }
    }

    /// Where a particle sent to `to` (d) would land, [`Self::place`] without moving it.
    #[inline(always)]
    fn landing(&self, to: [f64; 3]) -> [f64; 3] {
        self.confine(self.wrap(to).0).0
    }
}

/// `buffer`'s allocation as an empty vector of another element type: the standard library
/// collects a mapped `into_iter` in place when the two have the same size and alignment, so a
/// list that borrows the cells keeps its memory between moves (a new list each move was an
/// allocation and a free on every shift). Correct for any types; only the reuse needs the
/// layouts to match.
pub(super) fn reuse<A, B>(mut buffer: Vec<A>) -> Vec<B> {
    buffer.clear();
    buffer
        .into_iter()
        .map(|_| unreachable!("cleared"))
        .collect()
}

/// The largest component of a move `d` (d), in magnitude: what a particle's drift grows by.
#[inline(always)]
pub(super) fn largest_component(d: [f64; 3]) -> f64 {
    d[0].abs().max(d[1].abs()).max(d[2].abs())
}

/// One spot shift's constants: each particle moves by `scale w d_s`.
#[derive(Clone, Copy)]
struct ShiftPlan {
    /// `-alpha / sum w` (dimensionless).
    scale: f64,
    /// The spot's move (d).
    d_s: [f64; 3],
    /// Whether the influence is a step (every weight 1).
    step: bool,
    /// With a step influence, every particle's move `scale d_s` (d) and its largest
    /// component (d), computed once.
    step_move: ([f64; 3], f64),
    /// Whether the sink wants this shift's moves.
    record: bool,
    /// Whether moves are computed and not applied.
    frozen: bool,
}

impl ShiftPlan {
    /// Shifts `entry`, at squared distance `r2` (d^2) from the centre, adding its move to
    /// `sum` (d) if `SUM` and offering it to `sink`; applied unless the model is frozen.
    #[inline(always)]
    fn shift_one<const SUM: bool>(
        &self,
        env: &MoveEnv,
        work: &mut Worker,
        sink: &mut impl ShiftSink,
        entry: &mut Entry,
        r2: f64,
        sum: &mut [f64; 3],
    ) {
        let (d, step) = if self.step {
            self.step_move
        } else {
            let s = self.scale * env.weight(r2);
            let d = [s * self.d_s[0], s * self.d_s[1], s * self.d_s[2]];
            (d, largest_component(d))
        };
        if SUM {
            for (total, part) in sum.iter_mut().zip(d) {
                *total += part;
            }
        }
        let from = entry.position;
        let to = [from[0] + d[0], from[1] + d[1], from[2] + d[2]];
        // Recorded where the particle went, after confinement (frozen: where it would go).
        if self.frozen {
            if self.record {
                sink.record(entry.id, from, env.made(env.landing(to), to));
            }
            return;
        }
        let at = env.place(work, entry, to, step);
        if self.record {
            sink.record(entry.id, from, env.made(at, to));
        }
    }
}

impl Mover<'_, '_> {
    /// The influence range (d).
    #[inline]
    fn range(&self) -> f64 {
        self.env.range()
    }

    /// Shifts the particles around `centre` (d) by `-alpha w_i d_s / sum w` for a spot move
    /// `d_s` (d) into `sink`. Frozen: computed, not applied.
    ///
    /// With a constant occupancy and no images the query and the shift are one pass over the
    /// cells ([`CellWindow::for_each_within`]); otherwise the query's finds are gathered first
    /// (the weights must be summed before any particle moves): as the entries themselves
    /// without images ([`CellWindow::gather_within`]), as their places with them (a particle
    /// near two images takes both shares, each by its distance before the shift). All visit
    /// the particles in the query's order, so the sums and the sink's moves are the same
    /// every way. (A read-only pass to count the particles, then the fused pass, ran
    /// the thesis headline case with exact occupancy 1.5x slower than gathering with a scalar
    /// count, 1.07x slower with an AVX2 one.)
    pub fn shift_into(
        &mut self,
        centre: [f64; 3],
        d_s: [f64; 3],
        sink: &mut impl ShiftSink,
    ) -> ShiftStats {
        self.shift::<true>(centre, d_s, sink)
    }

    /// [`Self::shift_into`], summing the shifts into the stats only if `SUM` (three chains of
    /// dependent additions a particle, which the hot path does not read).
    fn shift<const SUM: bool>(
        &mut self,
        centre: [f64; 3],
        d_s: [f64; 3],
        sink: &mut impl ShiftSink,
    ) -> ShiftStats {
        let total = match (self.env.config.constant_occupancy, self.env.period_y) {
            (Some(n), None) => n,
            (None, None) => return self.shift_gathered::<SUM>(centre, d_s, sink),
            _ => return self.shift_found::<SUM>(centre, d_s, sink),
        };
        let range = self.range();
        let plan = self.env.plan(centre, d_s, total, sink);
        let mut stats = ShiftStats::default();
        let Self { env, cells, work } = self;
        cells.for_each_within(centre, range, |entry, r2| {
            stats.particles += 1;
            plan.shift_one::<SUM>(env, work, sink, entry, r2, &mut stats.sum);
        });
        self.work.particle_updates += stats.particles as u64;
        self.settle_moved();
        stats
    }

    /// [`Self::shift`] with an exact occupancy and no images: the entries in range gathered
    /// ([`CellWindow::gather_within`]), counted or weighed, then shifted.
    fn shift_gathered<const SUM: bool>(
        &mut self,
        centre: [f64; 3],
        d_s: [f64; 3],
        sink: &mut impl ShiftSink,
    ) -> ShiftStats {
        let range = self.range();
        let Self { env, cells, work } = self;
        let mut scratch = std::mem::take(&mut work.gather_cells);
        let mut gathered = reuse(std::mem::take(&mut work.gathered));
        cells.gather_within(centre, range, &mut scratch, &mut gathered);
        work.gather_cells = scratch;
        let count = gathered.len();
        let mut stats = ShiftStats {
            particles: count,
            ..ShiftStats::default()
        };
        if count > 0 {
            let total = env.occupancy(gathered.iter().map(|&(_, r2)| r2));
            let plan = env.plan(centre, d_s, total, sink);
            for (entry, r2) in gathered.drain(..) {
                plan.shift_one::<SUM>(env, work, sink, entry, r2, &mut stats.sum);
            }
        }
        work.gathered = reuse(gathered);
        work.particle_updates += count as u64;
        self.settle_moved();
        stats
    }

    /// [`Self::shift`] by gathering the query's finds first (through every image of the
    /// centre in a periodic slab), then shifting them.
    fn shift_found<const SUM: bool>(
        &mut self,
        centre: [f64; 3],
        d_s: [f64; 3],
        sink: &mut impl ShiftSink,
    ) -> ShiftStats {
        let mut scratch = std::mem::take(&mut self.work.found);
        let count = match self.env.period_y {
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
            self.work.found = scratch;
            return stats;
        }
        let total = self.env.occupancy(found.iter().map(|f| f.r2));
        let plan = self.env.plan(centre, d_s, total, sink);
        for f in found {
            let entry = self.cells.entry_mut(f);
            plan.shift_one::<SUM>(&self.env, self.work, sink, entry, f.r2, &mut stats.sum);
        }
        self.work.particle_updates += count as u64;
        self.work.found = scratch;
        self.settle_moved();
        stats
    }

    /// Re-bins and drains the particles [`Self::place`] queued: entries move only once a
    /// query's slots are no longer needed.
    pub(super) fn settle_moved(&mut self) {
        let rebin = std::mem::take(&mut self.work.rebin);
        for &id in &rebin {
            if let Some(p) = self.cells.rebin(id) {
                self.work.spilled.push((id, p));
            }
        }
        self.work.rebin = rebin;
        self.work.rebin.clear();
        let leaving = std::mem::take(&mut self.work.leaving);
        for &id in &leaving {
            // A particle shifted through two images of a spot is queued twice: drain it once.
            if self.cells.position(id).is_none() {
                continue;
            }
            self.cells.remove(id);
            self.work.drained.push(id);
        }
        self.work.leaving = leaving;
        self.work.leaving.clear();
    }

    /// Shifts the particles for a spot move `d_s` (d) about `centre` (d), then relaxes the
    /// packing there if this move is one the configuration relaxes after.
    pub fn move_particles(
        &mut self,
        centre: [f64; 3],
        d_s: [f64; 3],
        rng: &mut SimRng,
        sink: &mut impl ShiftSink,
    ) {
        self.shift::<false>(centre, d_s, sink);
        if d_s == [0.0; 3] {
            // Nothing moved (a late shift's first step): nothing to relax.
            return;
        }
        let relax = match self.env.config.relax.when {
            Relaxation::Off => false,
            Relaxation::Every => true,
            Relaxation::OneIn(k) => rng.random_range(0..k) == 0,
        };
        if relax {
            self.relax_into(centre, sink);
        }
    }

    /// Moves a freely walking `spot` one step of `walk` and shifts (and relaxes) the particles
    /// about it; returns `false` when the step took it above `retire_above` (d) and it
    /// retired instead (paying a late shift still owed).
    pub fn advance(
        &mut self,
        spot: &mut Spot,
        walk: &Walk,
        retire_above: f64,
        rng: &mut SimRng,
        sink: &mut impl ShiftSink,
    ) -> bool {
        let config = self.env.config;
        let silo = self.env.silo;
        let margin = wall_margin(config);
        let (w, t) = (silo.width(), silo.thickness().unwrap_or(0.0));
        let factor = config
            .height_scale
            .as_ref()
            .map_or(1.0, |s| s.factor(spot.position[2]));
        let h = walk.next_scaled(spot.last_step, factor, rng);
        spot.last_step = h;
        let mut target = [
            spot.position[0] + h[0],
            spot.position[1] + h[1],
            spot.position[2] + walk.dz,
        ];
        target[0] = target[0].clamp(margin, w - margin);
        // A periodic slab has no front and back walls: the step stays whole (the centre is
        // wrapped once the move is made).
        if silo.is_3d() && !config.planar && self.env.period_y.is_none() {
            target[1] = target[1].clamp(margin, t - margin);
        }
        if self.env.shaped {
            target = silo.truncate_step(spot.position, target, margin);
        }
        self.work.spot_moves += 1;
        if target[2] > retire_above {
            // A late shift still owed for the spot's last move is paid as it retires.
            if config.timing == Timing::Late {
                self.move_particles(spot.position, spot.last_move, rng, sink);
            }
            return false;
        }
        let d_s = [
            target[0] - spot.position[0],
            target[1] - spot.position[1],
            target[2] - spot.position[2],
        ];
        self.move_with_timing(spot, d_s, rng, sink);
        spot.position = [target[0], silo.wrap_y(target[1]), target[2]];
        true
    }

    /// Shifts the particles for `spot`'s move `d_s` (d) by its timing: about the move's
    /// midpoint by this move, or about its position by its last move (late); records the
    /// move as its last.
    pub fn move_with_timing(
        &mut self,
        spot: &mut Spot,
        d_s: [f64; 3],
        rng: &mut SimRng,
        sink: &mut impl ShiftSink,
    ) {
        match self.env.config.timing {
            Timing::Midpoint => {
                let mid = [
                    spot.position[0] + 0.5 * d_s[0],
                    self.env.silo.wrap_y(spot.position[1] + 0.5 * d_s[1]),
                    spot.position[2] + 0.5 * d_s[2],
                ];
                self.move_particles(mid, d_s, rng, sink);
            }
            Timing::Late => {
                let late = spot.last_move;
                self.move_particles(spot.position, late, rng, sink);
            }
        }
        spot.last_move = d_s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::spot::{Packing, RelaxConfig, SpotState};
    use crate::models::void::lattice::LatticeKind;
    use crate::silo::Orifice;

    #[test]
    fn a_reused_list_keeps_its_allocation() {
        let mut entries = [Entry {
            position: [0.0; 3],
            id: 0,
            drift: 0.0,
        }; 3];
        let mut list: Vec<(&mut Entry, f64)> = reuse(Vec::<(usize, f64)>::with_capacity(64));
        let at = list.as_ptr() as usize;
        list.extend(entries.iter_mut().map(|e| (e, 1.0)));
        let kept: Vec<(usize, f64)> = reuse(list);
        assert_eq!((kept.as_ptr() as usize, kept.capacity()), (at, 64));
    }

    /// A sink that checks each move it is offered against the bounds it was last asked about.
    #[derive(Default)]
    struct Bounded {
        asked: Option<(f64, f64)>,
        offered: usize,
    }

    impl ShiftSink for Bounded {
        fn wants(&mut self, lo: f64, hi: f64) -> bool {
            self.asked = Some((lo, hi));
            true
        }
        fn record(&mut self, _id: u32, from: [f64; 3], to: [f64; 3]) {
            let (lo, hi) = self.asked.expect("asked before any move is offered");
            let mid = (from[2] + to[2]) * 0.5;
            assert!(lo <= mid && mid <= hi, "{mid} outside {lo}..={hi}");
            self.offered += 1;
        }
    }

    #[test]
    fn every_move_offered_lies_within_the_bounds_last_asked_for() {
        let relax = RelaxConfig {
            when: Relaxation::Every,
            push: 0.8,
        };
        let config =
            SpotConfig::rycroft_2010("bounds", Packing::Lattice(LatticeKind::Fcc001), relax);
        let slot = Orifice::Slot {
            center_x: 10.0,
            half_width: 3.0,
        };
        let silo = Silo::new(20.0, Some(8.0), 20.0, slot).unwrap();
        let rng = &mut crate::rng::stream(5, 0, 0);
        let mut state = SpotState::new(config, &silo, None, rng).unwrap();
        let mut sink = Bounded::default();
        for k in 0..200 {
            let centre = [5.0 + 0.05 * k as f64, 4.0, 3.0 + 0.07 * k as f64];
            let mut mover = state.mover();
            mover.move_particles(centre, [0.3, -0.2, 0.1], rng, &mut sink);
            // A relaxation's moves are offered under no bound (its mobile particles may end a
            // hair beyond the shift's bound).
            assert_eq!(sink.asked, Some((f64::NEG_INFINITY, f64::INFINITY)));
            state.absorb_own();
        }
        assert!(sink.offered > 200 * 50, "{} moves offered", sink.offered);
    }
}
