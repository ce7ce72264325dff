//! The striped schedule (`schedule = "stripes"`): a step's spots move in horizontal stripes,
//! batches of them on rayon's threads at once, with results that do not depend on the number
//! of threads.
//!
//! Why it is safe: everything a free spot's move reads or writes (the particles it shifts,
//! those its relaxation finds, where they are re-binned) lies within `reach` of its centre's
//! height, and that centre rises by exactly `dz` in a step. The stripes are `height` high in
//! `COLOURS` colours repeating upwards; a stripe's window is its cell layers from `reach`
//! below it to `dz + reach` above, and stripes of one colour are `COLOURS - 1` stripes apart,
//! far enough that their windows never share a cell layer ([`StripePlan`]). A round's stripes
//! make batches colour by colour (a colour's stripes whose windows meet at the clamped top or
//! bottom of the cell list share one), and the step's batches in that order are its serial
//! order: a batch starts once every earlier batch sharing a cell layer with it is done
//! ([`dependencies`]), in a window on its layers claimed for it
//! ([`SharedCells::claim`], refused if another running batch held one of them), with its
//! own scratch, random stream and sink. Batches that run at once share no cell, so every
//! particle moves as running the batches one after another in order would move it; what
//! they leave (moves, drained particles, counters) is taken back in batch order at the end of
//! the step, so no thread waits for a whole colour to finish. A particle moved out of its
//! batch's window, which no realistic move does (`SLACK`), is inserted at
//! the end of the step and counted (`SpotState::spill_count`, the manifests'
//! `window_spills`).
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
//! colours and one seed per batch) come from the model's stream in a fixed order; each batch
//! draws its spots' walk steps and relaxation choices from a generator seeded by its seed. The
//! result is thus a function of the seed alone, bit for bit, whatever the thread count; it is
//! not the serial schedule's.

use super::SpotState;
use super::cells::{CellList, SKIN, SharedCells};
use super::config::{Relaxation, SpotConfig, influence_range};
use super::relaxing::relax_mobile_range;
use super::shift::{MoveEnv, Mover, Worker};
use super::sink::{ShiftSink, SplitSink};
use super::state::Spot;
use super::walk::Walk;
use crate::rng::SimRng;
use rand::{Rng, RngExt, SeedableRng};
use std::sync::Mutex;
use std::sync::atomic::AtomicUsize;
use std::sync::atomic::Ordering::AcqRel;

/// Rounds a step's shuffled spots are cut into, each moved by stripes in turn: within a round
/// the stripes' order replaces the shuffle's between spots of different stripes, so more
/// rounds bring the order closer to the serial one (and give each batch fewer spots).
const ROUNDS: usize = 8;

/// Colours of stripes: one set of batches each per round. More colours make the stripes
/// thinner, but a colour's stripes stay `2 reach + dz` and a cell apart, so a column holds
/// about as many of them at once whatever the count (3 measured fastest of 2, 3, 4 and 6
/// with a barrier between colours: BENCHMARKS.md).
const COLOURS: usize = 3;

/// How far (d) beyond a query's range a particle may move in one spot move before it leaves
/// its window (it is then inserted at the end of the step, `SpotState::spill_count`): shifts
/// move particles by `alpha dz` at most in height, a relaxation pass by a fraction of an
/// overlap.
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

/// A batch of a striped step: the spots of one or more stripes of one colour of one round, to
/// move in order in the window on `layers` with their own random stream and sink.
struct Batch<P> {
    /// The cell layers (inclusive) their moves can touch.
    layers: [usize; 2],
    spots: Vec<Spot>,
    /// Seed of the stream their walk steps and relaxation choices come from.
    seed: u64,
    sink: P,
}

/// What a batch left, taken in once the step's batches are all done, in batch order.
struct Left<P> {
    /// The spots that stay, in order.
    spots: Vec<Spot>,
    sink: P,
    /// Particles drained through the orifice, in order.
    drained: Vec<u32>,
    /// Particles moved out of the window (id, position in d).
    spilled: Vec<(u32, [f64; 3])>,
}

/// Stripes of one colour grouped into batches: stripes whose windows would share a layer (only
/// at the clamped top and bottom of the cell list) go into one batch.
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

/// The batches each batch must wait for: for every layer it touches, the batch before it
/// that touched that layer last. Any two batches that share a layer are thus ordered (through
/// the batches on that layer between them), and a batch waits directly only for batches
/// sharing a layer with it.
fn dependencies(batches: &[[usize; 2]], layers: usize) -> Vec<Vec<usize>> {
    let mut last: Vec<Option<usize>> = vec![None; layers];
    batches
        .iter()
        .enumerate()
        .map(|(i, &[lo, hi])| {
            let mut before: Vec<usize> = Vec::new();
            for touched in &mut last[lo..=hi] {
                if let Some(j) = touched.replace(i)
                    && !before.contains(&j)
                {
                    before.push(j);
                }
            }
            before
        })
        .collect()
}

/// A striped step's batches as they run: each is taken from `batches` once the batches it
/// waits for are done, moved in a window claimed for it, and what it left is put in `left`.
struct Run<'c, 'e, P> {
    batches: Vec<Mutex<Option<Batch<P>>>>,
    left: Vec<Mutex<Option<Left<P>>>>,
    /// The batches waiting for each batch.
    waiting: Vec<Vec<usize>>,
    /// How many batches each batch still waits for.
    pending: Vec<AtomicUsize>,
    /// Scratch for the batches running, one taken out for each.
    workers: Mutex<Vec<Worker>>,
    cells: SharedCells<'c>,
    env: MoveEnv<'e>,
    walk: &'e Walk,
    /// Spots rising above this (d) retire.
    retire_above: f64,
}

impl<P: ShiftSink + Send> Run<'_, '_, P> {
    /// Moves batch `i`'s spots, then starts each batch for which it was the last one awaited.
    fn batch<'s>(&'s self, i: usize, scope: &rayon::ScopeFifo<'s>) {
        let Batch {
            layers,
            mut spots,
            seed,
            mut sink,
        } = lock(&self.batches[i]).take().expect("each batch runs once");
        let mut work = lock(&self.workers).pop().unwrap_or_default();
        {
            let mut claim = self
                .cells
                .claim(layers)
                .expect("a batch starts only once every batch sharing a layer with it is done");
            let mut mover = Mover {
                env: self.env,
                cells: claim.window(),
                work: &mut work,
            };
            let mut rng = SimRng::seed_from_u64(seed);
            spots.retain_mut(|spot| {
                mover.advance(spot, self.walk, self.retire_above, &mut rng, &mut sink)
            });
        }
        *lock(&self.left[i]) = Some(Left {
            spots,
            sink,
            drained: std::mem::take(&mut work.drained),
            spilled: std::mem::take(&mut work.spilled),
        });
        lock(&self.workers).push(work);
        for &j in &self.waiting[i] {
            // The count only decides who starts `j` (AcqRel is more than it needs): the cells
            // are ordered by the layers' claims, `left` and the workers by their mutexes.
            if self.pending[j].fetch_sub(1, AcqRel) == 1 {
                scope.spawn_fifo(move |scope| self.batch(j, scope));
            }
        }
    }
}

/// The value behind a mutex even if a thread panicked holding it (the panic is re-raised
/// when the scope ends).
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl SpotState {
    /// One step of the striped schedule for free walks of `walk`: insertion and the shuffle
    /// as in the serial step, then the shuffled spots in `ROUNDS` rounds of consecutive
    /// chunks, each round's stripes colour by colour (the module docs say why this is safe
    /// and the serial model in law). The batches run on rayon's threads as soon as every
    /// earlier batch sharing a cell layer with them is done, which moves every particle as
    /// running them one after another in order would.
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
        let mut batches = Vec::new();
        for round in shuffled.chunks(chunk) {
            self.plan_round(round, &plan, rng, sink, &mut batches);
        }
        let layers: Vec<[usize; 2]> = batches.iter().map(|b: &Batch<_>| b.layers).collect();
        let before = dependencies(&layers, self.cells.layers());
        let mut waiting = vec![Vec::new(); batches.len()];
        for (i, waits_for) in before.iter().enumerate() {
            for &j in waits_for {
                waiting[j].push(i);
            }
        }
        let run = Run {
            pending: before.iter().map(|b| AtomicUsize::new(b.len())).collect(),
            left: batches.iter().map(|_| Mutex::new(None)).collect(),
            batches: batches.into_iter().map(|b| Mutex::new(Some(b))).collect(),
            waiting,
            workers: Mutex::new(std::mem::take(&mut self.workers)),
            cells: self.cells.shared(),
            env: MoveEnv::new(
                &self.config,
                &self.silo,
                self.walls,
                self.period_y,
                &self.entry_columns,
            ),
            walk,
            retire_above: self.retire_above,
        };
        rayon::scope_fifo(|scope| {
            let run = &run;
            for (i, waits_for) in before.iter().enumerate() {
                if waits_for.is_empty() {
                    scope.spawn_fifo(move |scope| run.batch(i, scope));
                }
            }
        });
        // A panicking batch has re-raised its panic at the scope's end: no mutex is poisoned
        // here.
        let Run { left, workers, .. } = run;
        for left in left {
            let mut left = left
                .into_inner()
                .expect("no batch panicked")
                .expect("every batch ran");
            sink.absorb(left.sink);
            self.spots.extend(left.spots);
            self.take_in(&mut left.drained, &mut left.spilled);
        }
        let mut workers = workers.into_inner().expect("no batch panicked");
        for work in &mut workers {
            self.absorb(work);
        }
        self.workers = workers;
        self.end_step(rng);
    }

    /// Cuts one round's spots (in order, within their stripes) into batches, colour by
    /// colour, with a stripe offset and a colour order drawn for it, and appends them to
    /// `batches`; each batch draws its stream's seed from `rng` in that order.
    fn plan_round<P>(
        &self,
        round: &[Spot],
        plan: &StripePlan,
        rng: &mut SimRng,
        sink: &impl SplitSink<Part = P>,
        batches: &mut Vec<Batch<P>>,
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
        for colour in colours {
            let occupied = (colour..stripes.len())
                .step_by(COLOURS)
                .filter(|&k| !stripes[k].is_empty());
            for (layers, members) in group_stripes(plan, occupied, offset, &self.cells) {
                batches.push(Batch {
                    layers,
                    spots: members
                        .iter()
                        .flat_map(|&k| std::mem::take(&mut stripes[k]))
                        .collect(),
                    seed: rng.next_u64(),
                    sink: sink.part(),
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_sharing_a_layer_are_ordered_and_only_those_wait_on_each_other() {
        let mut rng = SimRng::seed_from_u64(4);
        for _ in 0..200 {
            let layers = rng.random_range(1..30);
            let batches: Vec<[usize; 2]> = (0..rng.random_range(0..40))
                .map(|_| {
                    let lo = rng.random_range(0..layers);
                    [lo, rng.random_range(lo..layers)]
                })
                .collect();
            let before = dependencies(&batches, layers);
            let meet = |a: [usize; 2], b: [usize; 2]| a[0] <= b[1] && b[0] <= a[1];
            // Which earlier batches each batch waits for, directly or through others.
            let mut after: Vec<Vec<bool>> = vec![vec![false; batches.len()]; batches.len()];
            for (i, direct) in before.iter().enumerate() {
                for &j in direct {
                    assert!(j < i && meet(batches[i], batches[j]), "{i} waits on {j}");
                    after[i][j] = true;
                    let through = after[j].clone();
                    for (k, &t) in through.iter().enumerate() {
                        after[i][k] |= t;
                    }
                }
                for j in 0..i {
                    if meet(batches[i], batches[j]) {
                        assert!(after[i][j], "{i} and {j} share a layer but are not ordered");
                    }
                }
            }
        }
    }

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
