//! The interface every model implements, and what flows between models, probes and driver.
//!
//! A model is built from its scene table, told by [`Model::setup`] what the probes need
//! ([`Request`]), stepped by the driver, and observed through a read-only [`View`]. The common
//! clock is drained volume in particle volumes, so models with unrelated step meanings line up.

use crate::error::Result;
use crate::rng::SimRng;
use crate::silo::Silo;
use nalgebra::Point3;

/// What observations a run needs, as a set of flags.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Needs(u32);

impl Needs {
    /// Nothing: no observation work at all.
    pub const NONE: Needs = Needs(0);
    /// Mean velocity (profiles, grid).
    pub const VELOCITY: Needs = Needs(1);
    /// Velocity fluctuations (granular temperature): every particle's whole displacement of
    /// each step, each [`Move`] naming its particle, so a probe can sum a particle's moves of
    /// one step into its step displacement (a spot model moves a particle once per spot).
    pub const TEMPERATURE: Needs = Needs(1 << 1);
    /// Tracked tracer particles (current positions).
    pub const TRACERS: Needs = Needs(1 << 2);
    /// Whole tracer trajectories.
    pub const PATHS: Needs = Needs(1 << 3);
    /// Coloured layers for mixing.
    pub const LAYERS: Needs = Needs(1 << 4);
    /// Lateral displacement against distance dropped.
    pub const DIFFUSION: Needs = Needs(1 << 5);
    /// Packing structure.
    pub const PACKING: Needs = Needs(1 << 6);
    /// The mean velocity everywhere below the top of interest, not only at the profile
    /// heights (velocity maps, residence along streamlines): the CKM keeps every level.
    pub const MAP: Needs = Needs(1 << 7);
    /// Everything a model that moves particles can provide (the void and spot models).
    pub const PARTICLE_MODEL: Needs = Needs(
        Self::VELOCITY.0
            | Self::TEMPERATURE.0
            | Self::MAP.0
            | Self::TRACERS.0
            | Self::PATHS.0
            | Self::DIFFUSION.0
            | Self::LAYERS.0
            | Self::PACKING.0,
    );

    /// Whether every flag of `other` is set.
    pub fn contains(self, other: Needs) -> bool {
        self.0 & other.0 == other.0
    }
    /// Whether no flag is set.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
    /// Flag names, for manifests and messages.
    pub fn names(self) -> Vec<&'static str> {
        const NAMES: [&str; 8] = [
            "velocity",
            "temperature",
            "tracers",
            "paths",
            "layers",
            "diffusion",
            "packing",
            "map",
        ];
        (0..NAMES.len())
            .filter(|i| self.0 & (1 << i) != 0)
            .map(|i| NAMES[i])
            .collect()
    }
}

impl std::ops::BitOr for Needs {
    type Output = Needs;
    fn bitor(self, rhs: Needs) -> Needs {
        Needs(self.0 | rhs.0)
    }
}

impl std::ops::BitOrAssign for Needs {
    fn bitor_assign(&mut self, rhs: Needs) {
        self.0 |= rhs.0;
    }
}

impl std::ops::Not for Needs {
    type Output = Needs;
    fn not(self) -> Needs {
        Needs(!self.0)
    }
}

impl std::ops::BitAnd for Needs {
    type Output = Needs;
    fn bitand(self, rhs: Needs) -> Needs {
        Needs(self.0 & rhs.0)
    }
}

/// What the probes of a scene ask of every model: the union of their needs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Request {
    /// Observation flags.
    pub needs: Needs,
    /// Heights (d) at which velocity profiles are taken.
    pub heights: Vec<f64>,
    /// Seed points `(x, y, z)` (d) of tracers; `y` is ignored in 2D.
    pub tracer_seeds: Vec<Point3<f64>>,
    /// Highest point (d) any probe looks at: the model need not resolve anything above it.
    pub top_of_interest: f64,
    /// Tracer positions are looked at every this many steps (and at the end); 0 or 1: every
    /// step. A model whose tracers cost work (the CKM integrates them) may skip the others.
    pub tracer_every: u64,
    /// Which of a step's [`Move`]s the probes read (only meaningful with
    /// [`Needs::VELOCITY`]); a model may leave the others out of [`View::moves`].
    pub moves: MoveFilter,
}

/// Which of a step's particle moves the probes read: all of them on some steps, elsewhere
/// only those whose midpoint lies in some height bands. A model may record just these (the
/// spot model does: recording and replaying every move cost a third of its time) or more:
/// probes apply their own tests to what they get, so a filter only has to keep every move a
/// probe would use.
#[derive(Debug, Clone, PartialEq)]
pub struct MoveFilter {
    /// Every move is read on steps `n` (the first step is 1; the driver observes after every
    /// step) with `(n - 1) % p == 0` for some `p` here: `[1]` is every step, `[]` never.
    pub every: Vec<u64>,
    /// On the other steps only the moves whose midpoint height `(from.z + to.z) * 0.5` (d)
    /// lies in one of these closed intervals `[lo, hi]` (d) are read.
    pub bands: Vec<[f64; 2]>,
    /// On steps `n` with `(n - 1) % p == 0` for some `p` here, each particle's moves are
    /// read summed ([`View::totals`], the velocity map's particle-steps). A model that sums
    /// them as it moves (the spot model) need not keep the moves themselves; any other must
    /// give every move of those steps (the void model and the DEM give every move of every
    /// step) and the probe sums them.
    pub totals: Vec<u64>,
}

impl Default for MoveFilter {
    /// Every move of every step: what a probe reading moves gets unless it says less.
    fn default() -> Self {
        Self::all()
    }
}

impl MoveFilter {
    /// Every move of every step.
    pub fn all() -> Self {
        Self {
            every: vec![1],
            bands: Vec::new(),
            totals: Vec::new(),
        }
    }

    /// No move at all (the start of a union).
    pub fn none() -> Self {
        Self {
            every: Vec::new(),
            bands: Vec::new(),
            totals: Vec::new(),
        }
    }

    /// Every move on the first step and every `every`-th after it (0 counts as 1).
    pub fn every(every: u64) -> Self {
        Self {
            every: vec![every.max(1)],
            bands: Vec::new(),
            totals: Vec::new(),
        }
    }

    /// The moves whose midpoint lies within `half` (d) of one of `heights` (d), on every
    /// step. The bands are widened by a relative 1e-9 so that a probe's own test
    /// `|mid - height| < half`, rounded differently, never asks for a move left out.
    pub fn about_heights(heights: &[f64], half: f64) -> Self {
        let bands = heights
            .iter()
            .map(|&h| {
                let slack = 1e-9 * (1.0 + h.abs() + half.abs());
                [h - half - slack, h + half + slack]
            })
            .collect();
        Self {
            every: Vec::new(),
            bands,
            totals: Vec::new(),
        }
    }

    /// The particle-steps (each particle's moves summed, [`View::totals`]) of the first step
    /// and every `every`-th after it (0 counts as 1).
    pub fn totals_every(every: u64) -> Self {
        Self {
            totals: vec![every.max(1)],
            ..Self::none()
        }
    }

    /// The filter with every band widened by `by` (d) at both ends: what a model whose moves
    /// count over a cell ([`View::move_cell`]) must keep.
    pub fn widened(&self, by: f64) -> Self {
        Self {
            every: self.every.clone(),
            bands: self.bands.iter().map(|b| [b[0] - by, b[1] + by]).collect(),
            totals: self.totals.clone(),
        }
    }

    /// What either filter reads.
    pub fn union(&mut self, other: &MoveFilter) {
        for (mine, theirs) in [
            (&mut self.every, &other.every),
            (&mut self.totals, &other.totals),
        ] {
            for &p in theirs {
                if !mine.contains(&p) {
                    mine.push(p);
                }
            }
        }
        self.bands.extend_from_slice(&other.bands);
    }

    /// Whether a probe reads every move of step `n` (counted from 1) itself.
    #[inline]
    pub fn moves_on_step(&self, n: u64) -> bool {
        on_step(&self.every, n)
    }

    /// Whether a probe reads the particle-steps ([`View::totals`]) of step `n` (from 1).
    #[inline]
    pub fn totals_on_step(&self, n: u64) -> bool {
        on_step(&self.totals, n)
    }

    /// Whether some band holds height `z` (d).
    #[inline]
    pub fn in_bands(&self, z: f64) -> bool {
        self.bands.iter().any(|b| b[0] <= z && z <= b[1])
    }

    /// The bands that meet the heights `lo..=hi` (d): none, exactly one (so that a move
    /// within `lo..=hi` is tested against it alone), or several.
    #[inline]
    pub fn bands_meeting(&self, lo: f64, hi: f64) -> BandsMet {
        let mut met = self.bands.iter().filter(|b| b[0] <= hi && lo <= b[1]);
        match (met.next(), met.next()) {
            (None, _) => BandsMet::None,
            (Some(&band), None) => BandsMet::One(band),
            (Some(_), Some(_)) => BandsMet::Several,
        }
    }

    /// Whether the bands `met` (from [`Self::bands_meeting`]) hold height `z` (d).
    #[inline(always)]
    pub fn in_met(&self, met: BandsMet, z: f64) -> bool {
        match met {
            BandsMet::None => false,
            BandsMet::One(b) => b[0] <= z && z <= b[1],
            BandsMet::Several => self.in_bands(z),
        }
    }
}

/// Which of a [`MoveFilter`]'s bands meet a range of heights (a shift's reach): testing a
/// move against the one band its shift can reach, not against every band, is what keeps the
/// recording of a profile's bands cheap per particle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BandsMet {
    /// No band.
    None,
    /// Exactly this band `[lo, hi]` (d).
    One([f64; 2]),
    /// More than one band (or no bound asked for): test them all.
    Several,
}

/// Whether step `n` (counted from 1) is one of every `p`-th from the first, for some period
/// `p` of `periods` (0 counts as 1).
#[inline]
fn on_step(periods: &[u64], n: u64) -> bool {
    periods
        .iter()
        .any(|&p| n.saturating_sub(1).is_multiple_of(p.max(1)))
}

/// One particle's moves of one step summed: where its first move began and its summed
/// displacement across x and down (d).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTotal {
    /// Where the particle's first move of the step began (d).
    pub from: Point3<f64>,
    /// Sum of its moves' `to.x - from.x` (d).
    pub dx: f64,
    /// Sum of its moves' `from.z - to.z` (d): the drop, positive down.
    pub drop: f64,
}

/// Per particle id, its moves of one step summed, in move order (so that they are the sums a
/// probe would make of the step's moves, bit for bit): what the velocity map reads.
///
/// Kept as three arrays by id: each move reads its particle's step stamp (4 bytes an id, so
/// the stamps of a whole packing stay in cache) and adds to its two sums; only its first move
/// of the step writes where it began. (One 48-byte entry per id had a move wait on memory for
/// a sixth of the spot model's time on a sampled step.)
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepTotals {
    /// The step (counted from 1) being summed.
    step: u64,
    /// By particle id, the step its sums belong to (0: never written); compared as the low
    /// 32 bits of the step (a particle idle for 2^32 steps would be mistaken, never seen).
    stamp: Vec<u32>,
    /// By particle id, its sums `[dx, drop]` (d).
    sums: Vec<[f64; 2]>,
    /// By particle id, where its first move of the step began (d).
    from: Vec<Point3<f64>>,
}

impl StepTotals {
    /// Starts summing step `step` (from 1) of `count` particle ids.
    pub fn begin(&mut self, step: u64, count: usize) {
        self.step = step;
        if self.stamp.len() < count {
            self.grow(count);
        }
    }

    /// Room for `count` ids, the new ones never written.
    fn grow(&mut self, count: usize) {
        self.stamp.resize(count, 0);
        self.sums.resize(count, [0.0; 2]);
        self.from.resize(count, Point3::origin());
    }

    /// The step being summed.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Adds the move of particle `id` from `from` to `to` (d).
    #[inline]
    pub fn add(&mut self, id: u32, from: &Point3<f64>, to: &Point3<f64>) {
        let id = id as usize;
        if id >= self.stamp.len() {
            self.grow(id + 1);
        }
        let stamp = self.step as u32;
        let sums = &mut self.sums[id];
        if self.stamp[id] != stamp {
            self.stamp[id] = stamp;
            self.from[id] = *from;
            *sums = [0.0; 2];
        }
        sums[0] += to.x - from.x;
        sums[1] += from.z - to.z;
    }

    /// Particle `id`'s sums, if it moved in the step being summed.
    #[inline]
    pub fn get(&self, id: usize) -> Option<StepTotal> {
        let stamp = *self.stamp.get(id)?;
        (stamp == self.step as u32).then(|| StepTotal {
            from: self.from[id],
            dx: self.sums[id][0],
            drop: self.sums[id][1],
        })
    }
}

/// Work done so far, the numbers benchmarks and reports read.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WorkCounters {
    /// Model steps taken.
    pub steps: u64,
    /// Finite-difference grid-point updates.
    pub grid_point_updates: u64,
    /// Tracer integration steps (accepted plus rejected).
    pub tracer_steps: u64,
    /// Void moves (void model).
    pub void_moves: u64,
    /// Spot moves (spot model).
    pub spot_moves: u64,
    /// Particle position updates.
    pub particle_updates: u64,
    /// Packing relaxation passes (spot model).
    pub relaxations: u64,
    /// Particles a striped step's move carried out of its batch's window, re-binned at the
    /// end of the step (spot model, `schedule = "stripes"`): 0 in every run measured, the
    /// windows' margins exceeding a move's reach, so a manifest shows whether a run kept to
    /// them.
    pub window_spills: u64,
}

impl WorkCounters {
    /// `(name, value)` pairs of the counters, for manifests and tables.
    pub fn entries(&self) -> [(&'static str, u64); 8] {
        [
            ("steps", self.steps),
            ("grid_point_updates", self.grid_point_updates),
            ("tracer_steps", self.tracer_steps),
            ("void_moves", self.void_moves),
            ("spot_moves", self.spot_moves),
            ("particle_updates", self.particle_updates),
            ("relaxations", self.relaxations),
            ("window_spills", self.window_spills),
        ]
    }
}

/// Why a model stopped before the run's target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The packing has emptied (draining regime).
    Drained,
    /// Nothing can move any more.
    Jammed,
    /// The run's drained-volume target is reached.
    Target,
    /// The data a replayed model steps through (a DEM dump) has ended before the target.
    EndOfData,
    /// The scene's step cap (`run.max_steps`) was reached before the target.
    MaxSteps,
}

/// The outcome of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Total drained volume so far, in particle volumes.
    pub drained: f64,
    /// Set when the model cannot or need not go on.
    pub stop: Option<StopReason>,
}

/// A tracked particle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tracer {
    /// Index of the seed point it started nearest to.
    pub seed: usize,
    /// Current position (d).
    pub position: Point3<f64>,
    /// Whether it has left through the orifice (its position is then where it left).
    pub drained: bool,
}

/// One particle displacement of this step, for velocity binning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Move {
    /// The particle's id in the model's [`ParticleSet`].
    pub id: u32,
    /// Position before the move (d).
    pub from: Point3<f64>,
    /// Position after the move (d).
    pub to: Point3<f64>,
}

/// The velocity of a steady field at a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldSample {
    /// Downward speed `v >= 0` (d per unit time).
    pub down: f64,
    /// Horizontal velocity `(u_x, u_y) = b grad_h v` (d per unit time).
    pub horizontal: [f64; 2],
}

/// A steady velocity field defined everywhere in the silo (the CKM's prediction).
pub trait SteadyField: Send + Sync {
    /// The velocity at `p` (d); `p.y` is ignored in 2D.
    fn sample(&self, p: Point3<f64>) -> FieldSample;
}

/// The particles of a particle model, by id: where each is now and where it started, from
/// which probes derive layer colours (by starting height) and lateral displacement against
/// distance dropped (now minus start) without the model recording anything extra.
pub trait ParticleSet {
    /// Number of particle ids.
    fn count(&self) -> usize;
    /// Current position (d), `None` while the particle is out of the packing (drained).
    fn position(&self, id: usize) -> Option<Point3<f64>>;
    /// Position at the start of the run (d).
    fn origin(&self, id: usize) -> Point3<f64>;
    /// Times the particle has been put back on the free surface (steady regime); its
    /// displacement from `origin` is meaningful only while this is 0.
    fn returns(&self, id: usize) -> u32;
}

/// What probes may see of a model: read only.
#[derive(Clone, Copy)]
pub struct View<'a> {
    /// Drained volume so far (particle volumes).
    pub drained: f64,
    /// The model's steady field, if it has one.
    pub field: Option<&'a dyn SteadyField>,
    /// Tracked tracers (empty unless tracers were requested).
    pub tracers: &'a [Tracer],
    /// This step's particle displacements (empty unless velocity was requested).
    pub moves: &'a [Move],
    /// This step's particle-steps, from a model that sums moves itself
    /// ([`MoveFilter::totals`]); `None` elsewhere (a probe then sums [`View::moves`]).
    pub totals: Option<&'a StepTotals>,
    /// The particles, for particle models.
    pub particles: Option<&'a dyn ParticleSet>,
    /// Time one step lasts in the steady field's time unit (the CKM: the time its drain per
    /// step takes), so that a field's velocity times this is a displacement per step; 1 for
    /// models without a field, whose moves already are displacements per step.
    pub step_duration: f64,
    /// Width across x and height (d) of the cell a move stands for, over which binned
    /// observables spread it: a lattice model's particles stand for cells, not points, so a
    /// move counts evenly over one period of the lattice's columns and one layer spacing
    /// ([`crate::models::void::lattice::Lattice::cell`]); without it, bins and height bands
    /// hold unequal numbers of columns and layers, and profiles carry a comb and a height
    /// jitter that change with the lattice's spacing. Zero for point particles.
    pub move_cell: [f64; 2],
}

impl<'a> View<'a> {
    /// A view of `particles` alone, with this step's `moves` and `drained` volume: no field,
    /// no tracers (for probes driven by hand, in tests and checks).
    pub fn of_particles(particles: &'a dyn ParticleSet, moves: &'a [Move], drained: f64) -> Self {
        View {
            drained,
            field: None,
            tracers: &[],
            moves,
            totals: None,
            particles: Some(particles),
            step_duration: 1.0,
            move_cell: [0.0; 2],
        }
    }
}

/// The index of the point nearest `seed` among `count` points given by `position` (the
/// first on ties): how particle models pick the particle a tracer seed follows.
pub fn nearest(
    count: usize,
    position: impl Fn(usize) -> Point3<f64>,
    seed: &Point3<f64>,
) -> Option<usize> {
    (0..count).min_by(|&a, &b| {
        (position(a) - seed)
            .norm_squared()
            .total_cmp(&(position(b) - seed).norm_squared())
    })
}

/// A model of drainage. Object safe: the driver holds `Box<dyn Model>` built from a scene.
pub trait Model: Send {
    /// The model's name in the scene.
    fn name(&self) -> &str;
    /// The kind, as written in scenes (`ckm`, `void`, `spot`).
    fn kind(&self) -> &'static str;
    /// The observations this model can produce.
    fn provides(&self) -> Needs;
    /// Builds the model's state on `silo` for the observations in `request`.
    fn setup(&mut self, silo: &Silo, request: &Request, rng: &mut SimRng) -> Result<()>;
    /// Advances one step.
    fn step(&mut self, rng: &mut SimRng) -> Result<StepInfo>;
    /// What probes may observe now.
    fn view(&self) -> View<'_>;
    /// Work done so far.
    fn work(&self) -> WorkCounters;
    /// Brings everything probes read at the end up to date (after the last step).
    fn finish(&mut self) {}
    /// Steps the model takes from rest to steady flow: the transit of its carriers (voids,
    /// spots) through the silo, for the warm start (`[run] warm_up`). 0 for a model that is
    /// steady from its first step (the CKM, replayed data).
    fn transit_steps(&self) -> u64 {
        0
    }
    /// Starts the clock now, after a warm start: the drained volume, the step count (as the
    /// move filters see it), the particles' origins and returns, and the tracers' particles
    /// (the nearest to their seeds now) all count from here. Nothing for a model without a
    /// warm start.
    fn start_clock(&mut self) {}
    /// How the model was set up (method, grid, lattice), for manifests; empty by default.
    fn describe(&self) -> String {
        String::new()
    }
}

/// Particle volumes that one drained particle of a packing counts for on the common clock.
///
/// The clock is drained volume at the bulk density of the close packing the CKM assumes (FCC,
/// `sqrt 2` particles per d^3; in a silo without thickness the triangular packing's
/// `2 / sqrt 3` discs per d^2), so that the same drained volume means the same mean drop of
/// the free surface in every model whatever its packing holds: a packing of `count` particles
/// filling the silo's cross-section up to `top` (d: its highest centre plus a radius) drops by
/// `top / count` per drained particle, which the CKM's clock calls `bulk density x
/// cross-section x top / count` particle volumes. For an ideal packing (no walls) it is 1 per
/// particle, or a slab's column per site for a 2D lattice in a 3D slab.
pub fn clock_volume_per_particle(silo: &Silo, count: usize, top: f64) -> f64 {
    let (bulk_density, cross_section) = match silo.thickness() {
        Some(t) => (2f64.sqrt(), silo.width() * t),
        None => (2.0 / 3f64.sqrt(), silo.width()),
    };
    // A box's as it always was, bit for bit (the product in this order); other walls' from
    // the volume their cross-sections enclose.
    if silo.is_box() {
        bulk_density * cross_section * top / count.max(1) as f64
    } else {
        bulk_density * silo.volume_below(top) / count.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_band_a_reach_meets_decides_as_every_band_would() {
        // Bands about 5, 10 and 10.6 d (half 0.5): a reach meeting none, one, or the two
        // overlapping ones; within the reach the met bands hold a height exactly when some
        // band does.
        let filter = MoveFilter::about_heights(&[5.0, 10.0, 10.6], 0.5);
        assert_eq!(filter.bands_meeting(6.0, 9.0), BandsMet::None);
        assert!(
            matches!(filter.bands_meeting(3.0, 6.0), BandsMet::One(b) if b[0] < 4.5 && b[1] > 5.5)
        );
        assert_eq!(filter.bands_meeting(9.0, 10.2), BandsMet::Several);
        for (lo, hi) in [
            (6.0, 9.0),
            (3.0, 6.0),
            (9.0, 10.2),
            (10.9, 12.0),
            (0.0, 20.0),
        ] {
            let met = filter.bands_meeting(lo, hi);
            for k in 0..=200 {
                let z = lo + (hi - lo) * k as f64 / 200.0;
                assert_eq!(
                    filter.in_met(met, z),
                    filter.in_bands(z),
                    "{z} in {lo}..{hi}"
                );
            }
        }
    }
}
