//! The striped schedule (`schedule = "stripes"`): a step's spots move in horizontal stripes,
//! those of one colour at once, one thread each, with results that do not depend on the
//! number of threads.
//!
//! Why it is safe: everything a free spot's move reads or writes (the particles it shifts,
//! those its relaxation finds, where they are re-binned) lies within `reach` of its centre's
//! height, and that centre rises by exactly `dz` in a step. The stripes are `height` high in
//! `COLOURS` colours repeating upwards; a stripe's window is its cell layers from `reach`
//! below it to `dz + reach` above, and stripes of one colour are `COLOURS - 1` stripes apart,
//! far enough that their windows never share a cell layer ([`StripePlan`]). Each task owns
//! its window's cells ([`CellList::windows`]), its own scratch, random stream and sink, so the
//! tasks of a colour are independent, and what they leave (moves, drained particles,
//! counters) is taken back in stripe order.
//!
//! Why it is the serial model in law: the step's shuffled spots are cut into `ROUNDS`
//! consecutive rounds, moved one round after another; within a round, spots of one stripe
//! move one after another in the shuffled order, and only spots within `2 reach` of each other
//! in height, in different stripes of one round, have their order fixed by the colours rather
//! than the shuffle. Both the colours' order and the stripes' offset are drawn afresh for each
//! round, so that no height and no pair of spots is favoured: a pair that interacts moves in
//! either order with probability 1/2, as in the serial order. What the stripes do change is
//! how the moves of many spots near one particle interleave (a stripe's run one after
//! another); more rounds make that finer. Measured (BENCHMARKS.md): the mean flow agrees with
//! the serial schedule's within its intervals; b_p came out 7-9 % low with one round and
//! within 2 % with the 8 kept.
//!
//! The random streams: the step's draws (insertion, shuffle, and per round the offset, the
//! colours and one seed per task) come from the model's stream in a fixed order; each task
//! draws its spots' walk steps and relaxation choices from a generator seeded by its seed. The
//! result is thus a function of the seed alone, bit for bit, whatever the thread count; it is
//! not the serial schedule's.

use super::SpotState;
use super::cells::{CellList, SKIN};
use super::config::{Relaxation, SpotConfig, influence_range};
use super::relaxing::relax_mobile_range;
use super::shift::{MoveEnv, Mover, Worker};
use super::sink::SplitSink;
use super::state::Spot;
use super::walk::Walk;
use crate::rng::SimRng;
use rand::{Rng, RngExt, SeedableRng};
use rayon::prelude::*;

/// Rounds a step's shuffled spots are cut into, each moved by stripes in turn: within a round
/// the stripes' order replaces the shuffle's between spots of different stripes, so more
/// rounds bring the order closer to the serial one (and give each phase fewer spots).
const ROUNDS: usize = 8;

/// Colours of stripes: one phase each per round. More colours make the stripes thinner, but a
/// colour's stripes stay `2 reach + dz` and a cell apart, so a column holds about as many of
/// them a phase whatever the count (3 measured fastest of 2, 3, 4 and 6: BENCHMARKS.md).
const COLOURS: usize = 3;

/// How far (d) beyond a query's range a particle may move in one spot move before it leaves
/// its window (it is then inserted after the phase, `SpotState::spill_count`): shifts move
/// particles by `alpha dz` at most in height, a relaxation pass by a fraction of an overlap.
const SLACK: f64 = 0.25;

/// How a striped step cuts the silo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct StripePlan {
    /// Stripe height (d).
    pub height: f64,
    /// Largest distance (d) in height from a spot's centre to what its move touches.
    pub reach: f64,
    /// The spots' rise per step (d).
    pub dz: f64,
}

impl StripePlan {
    /// The plan for `config`'s spots rising `dz` (d) a step over cells `cell_size` (d) high:
    /// stripes of one colour are `(COLOURS - 1) height` apart, at least `2 reach + dz` and
    /// one cell more, so that the floors of their windows' edges always differ by a layer.
    pub fn new(config: &SpotConfig, dz: f64, cell_size: f64) -> Self {
        let relax_range = match config.relax.when {
            Relaxation::Off => 0.0,
            _ => relax_mobile_range(config) + 1.0,
        };
        let reach = influence_range(config).max(relax_range) + SKIN + SLACK;
        let gap = 2.0 * reach + dz + cell_size;
        Self {
            height: gap / (COLOURS - 1) as f64 * (1.0 + 1e-9),
            reach,
            dz,
        }
    }

    /// The stripe a spot at height `z` (d) is in, with the stripes offset by `offset` (d,
    /// `0 <= offset < height`): stripe `k` holds `offset + (k - 1) height <= z < offset + k
    /// height`.
    pub fn stripe(&self, z: f64, offset: f64) -> usize {
        (((z - offset) / self.height).floor() + 1.0).max(0.0) as usize
    }

    /// The cell layers (inclusive) that the moves of stripe `k`'s spots can touch.
    pub fn layers(&self, k: usize, offset: f64, cells: &CellList) -> [usize; 2] {
        let bottom = offset + (k as f64 - 1.0) * self.height;
        [
            cells.layer_of(bottom - self.reach),
            cells.layer_of(bottom + self.height + self.dz + self.reach),
        ]
    }
}

/// One thread's share of a phase: the spots of one or more stripes, in order, and the window
/// they move in.
struct Task<'e, 'w, P> {
    mover: Mover<'e, 'w>,
    spots: Vec<Spot>,
    rng: SimRng,
    sink: P,
}

/// Stripes of one colour grouped into tasks: stripes whose windows would share a layer (only
/// at the clamped top and bottom of the cell list) go into one task.
fn group_stripes(
    plan: &StripePlan,
    stripes: impl Iterator<Item = usize>,
    offset: f64,
    cells: &CellList,
) -> Vec<([usize; 2], Vec<usize>)> {
    let mut groups: Vec<([usize; 2], Vec<usize>)> = Vec::new();
    for k in stripes {
        let run = plan.layers(k, offset, cells);
        match groups.last_mut() {
            Some((last, members)) if run[0] <= last[1] => {
                last[1] = last[1].max(run[1]);
                members.push(k);
            }
            _ => groups.push((run, vec![k])),
        }
    }
    groups
}

impl SpotState {
    /// One step of the striped schedule for free walks of `walk`: insertion and the shuffle
    /// as in the serial step, then the shuffled spots in `ROUNDS` rounds of consecutive
    /// chunks, each round's stripes colour by colour (the module docs say why this is safe
    /// and the serial model in law).
    pub(super) fn step_striped(
        &mut self,
        walk: &Walk,
        rng: &mut SimRng,
        sink: &mut impl SplitSink,
    ) {
        self.begin_step(rng, sink);
        let plan = StripePlan::new(&self.config, walk.dz, self.cells.cell_size());
        let shuffled = std::mem::take(&mut self.spots);
        let chunk = shuffled.len().div_ceil(ROUNDS).max(1);
        for round in shuffled.chunks(chunk) {
            self.striped_round(round, &plan, walk, rng, sink);
        }
        self.end_step(rng);
    }

    /// Moves the spots of one round (in order, within their stripes), stripes of one colour
    /// at once on rayon's threads, with a stripe offset and a colour order drawn for it; the
    /// spots that stay are appended to `self.spots`.
    fn striped_round(
        &mut self,
        round: &[Spot],
        plan: &StripePlan,
        walk: &Walk,
        rng: &mut SimRng,
        sink: &mut impl SplitSink,
    ) {
        let offset = plan.height * rng.random::<f64>();
        let mut colours: [usize; COLOURS] = std::array::from_fn(|c| c);
        for i in (1..COLOURS).rev() {
            colours.swap(i, rng.random_range(0..=i));
        }
        let top = round.iter().map(|s| s.position[2]).fold(0.0, f64::max);
        let mut stripes: Vec<Vec<Spot>> = vec![Vec::new(); plan.stripe(top, offset) + 1];
        for spot in round {
            stripes[plan.stripe(spot.position[2], offset)].push(*spot);
        }
        let retire_above = self.retire_above;
        for colour in colours {
            let occupied = (colour..stripes.len())
                .step_by(COLOURS)
                .filter(|&k| !stripes[k].is_empty());
            let groups = group_stripes(plan, occupied, offset, &self.cells);
            if groups.is_empty() {
                continue;
            }
            if self.workers.len() < groups.len() {
                self.workers.resize_with(groups.len(), Worker::default);
            }
            let runs: Vec<[usize; 2]> = groups.iter().map(|(run, _)| *run).collect();
            let env = MoveEnv::new(
                &self.config,
                &self.silo,
                self.walls,
                self.period_y,
                &self.entry_columns,
            );
            let windows = self
                .cells
                .windows(&runs)
                .expect("grouped stripes' layer runs are increasing and disjoint");
            let mut tasks: Vec<_> = windows
                .into_iter()
                .zip(self.workers.iter_mut())
                .zip(&groups)
                .map(|((cells, work), (_, members))| Task {
                    mover: Mover { env, cells, work },
                    spots: members
                        .iter()
                        .flat_map(|&k| std::mem::take(&mut stripes[k]))
                        .collect(),
                    rng: SimRng::seed_from_u64(rng.next_u64()),
                    sink: sink.part(),
                })
                .collect();
            tasks.par_iter_mut().for_each(|task| {
                let Task {
                    mover,
                    spots,
                    rng,
                    sink,
                } = task;
                spots.retain_mut(|spot| mover.advance(spot, walk, retire_above, rng, sink));
            });
            for task in tasks {
                sink.absorb(task.sink);
                self.spots.extend(task.spots);
            }
            let mut workers = std::mem::take(&mut self.workers);
            for work in &mut workers[..groups.len()] {
                self.absorb(work);
            }
            self.workers = workers;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_of_one_colour_never_share_a_layer() {
        // Rycroft's relaxed spot (r_s 2.6 d, relaxation range 4.6 d) over cells 2.63 d high,
        // and a small unrelaxed one over cells 1 d high, at many offsets.
        let extent = [50.0, 8.0, 51.0];
        for (radius, relax, cell) in [(2.6, true, 2.6), (1.0, false, 1.0)] {
            let mut config = crate::check::vm_limit::limit_config(
                crate::models::void::lattice::LatticeKind::Fcc001,
                crate::models::void::Regime::Steady,
            );
            config.radius = radius;
            if relax {
                config.relax.when = Relaxation::Every;
            }
            let cells = CellList::new(extent, cell, 1);
            let plan = StripePlan::new(&config, 0.1, cells.cell_size());
            for i in 0..1000 {
                let offset = plan.height * i as f64 / 1000.0;
                for k in 0..60 {
                    let low = plan.layers(k, offset, &cells);
                    let high = plan.layers(k + COLOURS, offset, &cells);
                    let clamped = high[0] == cells.layers() - 1;
                    assert!(clamped || low[1] < high[0], "{radius} {offset} {k}");
                }
            }
        }
    }
}
