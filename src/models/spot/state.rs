//! The spot model's state ([`SpotState`]): particles, spots and counters, and how it is built
//! (the configuration checked, the packing filled, the cell list prepared).

use super::cells::CellList;
use super::config::{
    Packing, Relaxation, SpotConfig, SpotWalk, Timing, WallRule, influence_range, wall_margin,
};
use super::relax;
use super::shift::{MoveEnv, Mover, Worker};
use super::sink::{EveryMove, ShiftSink};
use crate::error::InvalidField;
use crate::model::ParticleSet;
use crate::models::void::Regime;
use crate::models::void::lattice::Lattice;
use crate::rng::SimRng;
use crate::silo::{Orifice, Silo};
use nalgebra::Point3;

/// Particle radius (d).
pub(super) const R_P: f64 = 0.5;

/// A spot in flight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spot {
    /// Centre (d).
    pub position: [f64; 3],
    /// Its last horizontal walk step (d), for correlated walks.
    pub last_step: [f64; 2],
    /// Its last full move (d), for late timing.
    pub last_move: [f64; 3],
    /// Lattice site (lattice walk only).
    pub site: u32,
}

/// Counters of the particle shift of one spot move.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ShiftStats {
    /// Particles shifted.
    pub particles: usize,
    /// Sum of their shifts before confinement (d); `-alpha d_s` exactly in exact arithmetic.
    pub sum: [f64; 3],
}

/// The spot model's state, usable without the `Model` wrapper.
#[derive(Debug, Clone)]
pub struct SpotState {
    /// Configuration.
    pub config: SpotConfig,
    /// Where each particle started (d).
    pub origins: Vec<[f64; 3]>,
    /// Times each particle was put back on top (steady regime).
    pub returns: Vec<u32>,
    /// Spots in flight.
    pub spots: Vec<Spot>,
    /// Drained particles waiting to return on top (steady regime), first out first back.
    pub waiting: std::collections::VecDeque<u32>,
    /// The packing lattice (sites, up-edges, orifice sites), for lattice packings.
    pub lattice: Option<Lattice>,
    // The fields below are `pub(super)` for the step (`step.rs`) and the shift (`shift.rs`),
    // which are separate files of this one model, not for other models.
    /// The particles in the packing, cell by cell (positions in d).
    pub(super) cells: CellList,
    /// The silo the packing fills.
    pub(super) silo: Silo,
    /// The lattice walk's entry columns `(x, y)` (d) outside the opening: sites whose cells
    /// lie partly over it ([`Lattice::orifice_sites`]), where a particle also leaves, as the
    /// void model's does. Empty for other walks.
    pub(super) entry_columns: Vec<[f64; 2]>,
    /// Particle volumes one drained particle counts for on the common clock
    /// ([`crate::model::clock_volume_per_particle`]).
    pub clock_volume: f64,
    /// Height (d) above which spots retire.
    pub(super) retire_above: f64,
    /// Fill height (d): where returning particles are put.
    pub(super) fill_top: f64,
    /// Width and thickness (d; thickness 0 in 2D), for confinement in the hot loop. A slab
    /// periodic in y has no front and back walls: thickness 0 here, the period in `period_y`.
    pub(super) walls: [f64; 2],
    /// The period in y (d) of a periodic slab: particles and spots wrap into `0 <= y < T` and
    /// every query sees the images (see the module docs of `shift.rs`).
    pub(super) period_y: Option<f64>,
    /// Steps taken.
    pub steps: u64,
    /// Spots inserted.
    pub spots_inserted: u64,
    /// Particles that left through the orifice.
    pub drained: u64,
    /// Spot moves (waits are not moves).
    pub spot_moves: u64,
    /// Turns lattice-walk spots spent blocked, every up-neighbour holding a spot.
    pub waits: u64,
    /// Particle shifts applied (or, frozen, computed).
    pub particle_updates: u64,
    /// Relaxation passes run.
    pub relaxations: u64,
    /// Mobile particles the relaxation passes moved (or examined).
    pub relaxed_particles: u64,
    /// Particles a striped step's move carried out of its window's layers (inserted at the
    /// end of the step; none in any run measured: the windows' margins exceed a move's
    /// reach).
    pub spill_count: u64,
    /// The serial schedule's scratch space.
    pub(super) worker: Worker,
    /// The striped schedule's: one per batch running at once.
    pub(super) workers: Vec<Worker>,
    /// Spots at each lattice site (lattice walk; empty otherwise): a site with no particle
    /// is a spot's or empty space above the free surface, and only the latter lets a spot
    /// leave. Kept by the insertion and the step, which alone add and remove spots.
    pub(super) spots_at: Vec<u32>,
}

/// Whether the orifice keeps an area (a length in 2D mode) at least `margin` (d) from the walls,
/// where spots can be inserted.
fn entry_has_room(silo: &Silo, margin: f64, planar: bool) -> bool {
    if !silo.is_box() {
        return shaped_entry_has_room(silo, margin, planar);
    }
    let (w, t) = (silo.width(), silo.thickness().unwrap_or(0.0));
    let (cx, cy) = silo.orifice().center();
    let x =
        (cx - silo.orifice().half_x()).max(margin)..(cx + silo.orifice().half_x()).min(w - margin);
    if x.is_empty() {
        return false;
    }
    if !silo.is_3d() || planar {
        // Spots keep to y = cy (the mid-plane of the orifice), where the orifice spans x.
        return true;
    }
    // No front and back walls in a periodic slab: the whole period is open to spots.
    let (ylo, yhi) = if silo.periodic_y() {
        (0.0, t)
    } else {
        (margin, t - margin)
    };
    match silo.orifice() {
        Orifice::Slot { .. } => ylo < yhi,
        Orifice::Rect { half_y, .. } => (cy - half_y).max(ylo) < (cy + half_y).min(yhi),
        Orifice::Disc { radius, .. } => {
            // Nearest point of the admissible box to the disc's centre.
            let nx = cx.clamp(margin, w - margin);
            let ny = cy.clamp(ylo, yhi);
            ylo < yhi && (nx - cx).powi(2) + (ny - cy).powi(2) < radius * radius
        }
    }
}

/// [`entry_has_room`] in a shaped silo: some point of a 65 x 65 grid over the orifice (its
/// mid-line in 2D or planar) lies over the opening, `margin` (d) from the bounding box's walls
/// and from the side walls at the floor, where spots enter ([`SpotState::insert_spots`]'s
/// rejection then always ends).
fn shaped_entry_has_room(silo: &Silo, margin: f64, planar: bool) -> bool {
    const N: usize = 64;
    let (w, t) = (silo.width(), silo.thickness().unwrap_or(0.0));
    let (cx, cy) = silo.orifice().center();
    let half_x = silo.orifice().half_x();
    let half_y = match silo.orifice() {
        Orifice::Slot { .. } => t / 2.0,
        Orifice::Rect { half_y, .. } => half_y,
        Orifice::Disc { radius, .. } => radius,
    };
    let flat = !silo.is_3d() || planar;
    let walled_y = silo.is_3d() && !silo.periodic_y();
    (0..=N).any(|i| {
        let x = cx - half_x + 2.0 * half_x * i as f64 / N as f64;
        // (the spot's y, the y its entry is tested at): a planar spot keeps to the
        // mid-plane and enters where the orifice's mid-line spans x.
        let ys: Vec<(f64, f64)> = if flat {
            vec![(t / 2.0, cy)]
        } else {
            (0..=N)
                .map(|j| cy - half_y + 2.0 * half_y * j as f64 / N as f64)
                .map(|y| (y, y))
                .collect()
        };
        ys.into_iter().any(|(y, entry_y)| {
            let in_box = (margin..=w - margin).contains(&x)
                && (flat || !walled_y || (margin..=t - margin).contains(&y));
            in_box
                && silo.orifice_contains(x, entry_y)
                && silo.clear_of_side_walls([x, y, 0.0], margin)
        })
    })
}

/// The scene path of the configuration's `name` field, e.g. `model[2].packing`, for errors.
fn config_field(config: &SpotConfig, name: &str) -> String {
    format!("{}.{name}", config.field_path)
}

/// Refuses settings that cannot go together: the lattice walk without a lattice packing, with
/// relaxation or with late timing, and relaxation of a frozen packing.
fn check_combinations(config: &SpotConfig) -> Result<(), InvalidField> {
    let field = |f: &str| config_field(config, f);
    if config.packing == Packing::Random && config.walk == SpotWalk::Lattice {
        return Err(InvalidField::new(
            field("packing"),
            "the lattice walk hops between lattice sites: it needs a lattice packing",
        ));
    }
    if config.relax.when != Relaxation::Off && config.frozen {
        return Err(InvalidField::new(
            field("relaxation"),
            "a frozen packing does not move, so there is nothing to relax",
        ));
    }
    if config.relax.when != Relaxation::Off && config.walk == SpotWalk::Lattice {
        return Err(InvalidField::new(
            field("relaxation"),
            "the lattice walk needs its particles on lattice sites, which relaxation moves them off",
        ));
    }
    if config.timing == Timing::Late && config.walk == SpotWalk::Lattice {
        return Err(InvalidField::new(
            field("timing"),
            "the lattice walk needs midpoint timing",
        ));
    }
    Ok(())
}

/// Refuses spots that have no room: kept [`wall_margin`] from the walls they must fit across
/// the silo and, walking freely, enter through some part of the orifice.
fn check_room(config: &SpotConfig, silo: &Silo) -> Result<(), InvalidField> {
    let (w, t) = (silo.width(), silo.thickness().unwrap_or(0.0));
    let margin = wall_margin(config);
    // The margin is the spot radius for incompressible spots, else the wall buffer.
    let margin_field = config_field(
        config,
        if matches!(config.walls, WallRule::Incompressible) {
            "radius"
        } else {
            "wall_buffer"
        },
    );
    let walled_y = silo.is_3d() && !config.planar && !silo.periodic_y();
    // Particles must pass the narrowest cross-section (the floor's: no shape narrows
    // upwards), where the returning ones' rejection and the walls' projection need room.
    let floor = match silo.section(0.0) {
        crate::silo::Section::Band { lo, hi, .. } => hi - lo,
        crate::silo::Section::Disc { radius, .. } => 2.0 * radius,
    };
    if floor <= 2.0 * R_P {
        return Err(InvalidField::new(
            "silo",
            format!(
                "the {}'s narrowest cross-section ({floor:.3} d across at the floor) lets no particle of the spot model through",
                silo.shape_name(),
            ),
        ));
    }
    if 2.0 * margin >= w || (walled_y && 2.0 * margin >= t) {
        return Err(InvalidField::new(
            margin_field,
            format!(
                "spots must stay {margin} d from the walls, which leaves no room in a silo {w} d wide{}",
                if silo.is_3d() {
                    format!(" and {t} d thick")
                } else {
                    String::new()
                }
            ),
        ));
    }
    if !matches!(config.walk, SpotWalk::Lattice) && !entry_has_room(silo, margin, config.planar) {
        return Err(InvalidField::new(
            margin_field,
            format!(
                "spots cannot enter: no part of the orifice lies {margin} d or more from the walls"
            ),
        ));
    }
    Ok(())
}

/// The initial packing: the lattice and its sites, or no lattice and a random fill drawn from
/// `rng`; positions in d.
fn fill(
    config: &SpotConfig,
    silo: &Silo,
    rng: &mut SimRng,
) -> Result<(Option<Lattice>, Vec<[f64; 3]>), InvalidField> {
    let (w, t) = (silo.width(), silo.thickness().unwrap_or(0.0));
    match config.packing {
        Packing::Lattice(kind) => {
            let lattice = Lattice::build(kind, silo, &config.field_path)?;
            let positions = lattice.positions.clone();
            Ok((Some(lattice), positions))
        }
        Packing::Random if silo.periodic_y() => Err(InvalidField::new(
            config_field(config, "packing"),
            "the random packing is compacted between front and back walls, which a periodic slab does not have; use a lattice packing (fcc001 fits any whole thickness)",
        )),
        Packing::Random => {
            let thin = w < 1.0 || silo.height() < 1.0 || (silo.is_3d() && t < 1.0);
            if thin {
                return Err(InvalidField::new(
                    config_field(config, "packing"),
                    "a random packing needs a silo at least 1 d wide, thick and high",
                ));
            }
            let fill = relax::random_fill(silo, rng);
            // Random sequential addition gives up on a particle after 1,000 misses; a silo too
            // thin for the loose fill's density would be silently short.
            if fill.positions.is_empty() || (fill.positions.len() as f64) < 0.9 * fill.target as f64
            {
                return Err(InvalidField::new(
                    config_field(config, "packing"),
                    format!(
                        "the silo is too thin for a random packing: {} of {} particles fitted",
                        fill.positions.len(),
                        fill.target
                    ),
                ));
            }
            Ok((None, fill.positions))
        }
    }
}

impl SpotState {
    /// Fills `silo` with the packing (a random one draws from `rng`) and prepares the cell
    /// list. Spots retire above `top_of_interest + range` when that is below the packing
    /// (nothing lower depends on them).
    pub fn new(
        config: SpotConfig,
        silo: &Silo,
        top_of_interest: Option<f64>,
        rng: &mut SimRng,
    ) -> Result<Self, InvalidField> {
        check_combinations(&config)?;
        check_room(&config, silo)?;
        // The packing last: a random fill takes seconds, and a bad scene should not wait for it.
        let (lattice, positions) = fill(&config, silo, rng)?;
        let (w, t) = (silo.width(), silo.thickness().unwrap_or(0.0));
        let range = influence_range(&config);
        let extent = [w, t.max(1.0), silo.height() + 1.0];
        let mut cells = CellList::new(extent, range, positions.len());
        for (id, p) in positions.iter().enumerate() {
            cells.insert(id as u32, *p);
        }
        let fill_top = positions.iter().map(|p| p[2]).fold(0.0, f64::max);
        let retire_above =
            top_of_interest.map_or(fill_top + range, |top| (top + range).min(fill_top + range));
        let n = positions.len();
        let spots_at = match (&lattice, config.walk) {
            (Some(sites), SpotWalk::Lattice) => vec![0; sites.len()],
            _ => Vec::new(),
        };
        let entry_columns = match (&lattice, config.walk) {
            (Some(sites), SpotWalk::Lattice) => sites
                .orifice_sites
                .iter()
                .map(|&s| sites.positions[s as usize])
                .filter(|p| !silo.orifice_contains(p[0], p[1]))
                .map(|p| [p[0], p[1]])
                .collect(),
            _ => Vec::new(),
        };
        Ok(Self {
            entry_columns,
            origins: positions,
            returns: vec![0; n],
            spots: Vec::new(),
            waiting: std::collections::VecDeque::new(),
            lattice,
            cells,
            silo: silo.clone(),
            retire_above,
            fill_top,
            clock_volume: crate::model::clock_volume_per_particle(silo, n, fill_top + 0.5),
            walls: [
                silo.width(),
                if silo.periodic_y() {
                    0.0
                } else {
                    silo.thickness().unwrap_or(0.0)
                },
            ],
            period_y: silo.period_y(),
            steps: 0,
            spots_inserted: 0,
            drained: 0,
            spot_moves: 0,
            waits: 0,
            particle_updates: 0,
            relaxations: 0,
            relaxed_particles: 0,
            spill_count: 0,
            worker: Worker::default(),
            workers: Vec::new(),
            spots_at,
            config,
        })
    }

    /// The packing's lattice. Panics for a random packing: only the lattice walk calls it,
    /// and [`SpotState::new`] refuses the lattice walk without a lattice packing.
    pub fn sites(&self) -> &Lattice {
        self.lattice
            .as_ref()
            .expect("the lattice walk has a lattice packing (checked in SpotState::new)")
    }

    /// Particle at lattice `site`, if one sits within `r_p / 2` of it.
    pub fn occupant_of_site(&self, site: u32) -> Option<u32> {
        let p = self.sites().positions[site as usize];
        match self.period_y {
            Some(t) => self.cells.first_within_images(p, 0.25, t),
            None => self.cells.first_within(p, 0.25),
        }
    }

    /// The period in y (d) of a periodic slab, `None` between walls.
    pub fn period_y(&self) -> Option<f64> {
        self.period_y
    }

    /// Where particle `id` is (d), if it is in the packing.
    pub fn position(&self, id: u32) -> Option<[f64; 3]> {
        self.cells.position(id)
    }

    /// Starts the clock's origins now (the warm start): every particle in the packing has
    /// its origin where it is, and none has returned yet.
    pub fn start_clock(&mut self) {
        for id in 0..self.origins.len() {
            if let Some(p) = self.cells.position(id as u32) {
                self.origins[id] = p;
            }
        }
        self.returns.fill(0);
    }

    /// Whether particle `id` is in the packing.
    pub fn present(&self, id: u32) -> bool {
        self.cells.position(id).is_some()
    }
}

impl ParticleSet for SpotState {
    fn count(&self) -> usize {
        self.origins.len()
    }
    fn position(&self, id: usize) -> Option<Point3<f64>> {
        self.cells.position(id as u32).map(Point3::from)
    }
    fn origin(&self, id: usize) -> Point3<f64> {
        Point3::from(self.origins[id])
    }
    fn returns(&self, id: usize) -> u32 {
        self.returns[id]
    }
}

impl SpotState {
    /// The influence range (d).
    pub fn range(&self) -> f64 {
        influence_range(&self.config)
    }

    /// A mover over every cell, with the serial schedule's worker.
    pub(super) fn mover(&mut self) -> Mover<'_, '_> {
        Mover {
            env: MoveEnv::new(
                &self.config,
                &self.silo,
                self.walls,
                self.period_y,
                &self.entry_columns,
            ),
            cells: self.cells.window(),
            work: &mut self.worker,
        }
    }

    /// Takes in what a worker's moves left: its counters and its particles
    /// ([`SpotState::take_in`]).
    pub(super) fn absorb(&mut self, work: &mut Worker) {
        self.take_in(&mut work.drained, &mut work.spilled);
        self.spot_moves += std::mem::take(&mut work.spot_moves);
        self.particle_updates += std::mem::take(&mut work.particle_updates);
        self.relaxations += std::mem::take(&mut work.relaxations);
        self.relaxed_particles += std::mem::take(&mut work.relaxed_particles);
    }

    /// Takes in the particles some moves drained (queued to return in the steady regime, in
    /// the order they drained) and those they spilled out of their window (inserted now),
    /// leaving both lists empty.
    pub(super) fn take_in(&mut self, drained: &mut Vec<u32>, spilled: &mut Vec<(u32, [f64; 3])>) {
        for (id, p) in spilled.drain(..) {
            self.spill_count += 1;
            self.cells.insert(id, p);
        }
        self.drained += drained.len() as u64;
        if self.config.regime == Regime::Steady {
            self.waiting.extend(drained.iter().copied());
        }
        drained.clear();
    }

    /// [`SpotState::absorb`] of the serial schedule's own worker.
    pub(super) fn absorb_own(&mut self) {
        let mut work = std::mem::take(&mut self.worker);
        self.absorb(&mut work);
        self.worker = work;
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
        let stats = self.mover().shift_into(centre, d_s, sink);
        self.absorb_own();
        stats
    }

    /// Relaxes the packing around `centre` (d), Rycroft et al. 2006: the particles within
    /// `r_s + d` are mobile, those in the next 1 d shell fixed; one Jacobi pass pushes every
    /// overlapping pair apart by `push` times its overlap (half each between mobile particles)
    /// and particles off the walls. `on_shift(id, from, to)` sees every move.
    pub fn relax(&mut self, centre: [f64; 3], on_shift: impl FnMut(u32, [f64; 3], [f64; 3])) {
        self.mover().relax_into(centre, &mut EveryMove(on_shift));
        self.absorb_own();
    }
}
