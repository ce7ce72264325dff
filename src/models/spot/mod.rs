//! Bazant's spot model: spots of excess free volume rise from the orifice on random walks and
//! move every particle they pass a little, `d_p(i) = -alpha w_i d_s / sum_j w_j`.
//!
//! Done right where the 2003 thesis slipped (see the walk calibrations in [`walk`]): the sum
//! of weights is counted exactly with a cell list (the thesis's constant occupancy
//! `phi (r_s / r_p)^3` is an option only); the particle shift is applied either one step late
//! (thesis) or centred on the midpoint of the spot's move (Rycroft et al.), by name.
//!
//! Each step, in this order (and this order of random draws): every `kappa` steps `1/alpha`
//! spots enter (positions drawn uniformly over the orifice less the wall buffer; the lattice
//! walk picks an occupied orifice site); then every spot moves once in a freshly shuffled
//! order, drawing its walk step, and displaces the particles around it. With `alpha = 1`,
//! `r_s = r_p`, step influence, a lattice walk and particles on that lattice this is exactly
//! the void model (the `vm-limit` check).

pub mod cells;
pub mod relax;
pub mod settings;
pub mod walk;

use crate::error::{Error, InvalidField, Result};
use crate::model::{
    Model, Move, Needs, ParticleSet, Request, StepInfo, StopReason, Tracer, View, WorkCounters,
};
use crate::models::void::Regime;
use crate::models::void::lattice::{Lattice, LatticeKind};
use crate::rng::SimRng;
use crate::silo::{Orifice, Silo};
use cells::{CellList, Found};
use nalgebra::Point3;
use rand::RngExt;
use relax::Relaxer;
use walk::Walk;

/// How a spot's weight falls off with distance `r` from its centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Influence {
    /// `w = 1` for `r <= r_s` (thesis). Edges are compared with a relative tolerance of 1e-9
    /// so that particles exactly at `r_s` (the void-model limit) count robustly as inside.
    Step,
    /// `w = (1 - (r / cutoff)^2)^2` for `r < cutoff` (d): smooth, compact.
    Bump {
        /// Range beyond which `w = 0` (d).
        cutoff: f64,
    },
}

/// When the particle shift of a spot move is applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Timing {
    /// Particles around the spot's position are shifted by its previous step's move (thesis).
    Late,
    /// Particles around the midpoint of this step's move are shifted by it (Rycroft et al.).
    Midpoint,
}

/// How spots meet side walls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WallRule {
    /// The spot centre stays `buffer` (d) from the walls; a move past it is truncated (Rycroft).
    Truncate {
        /// Wall buffer `d_w` (d).
        buffer: f64,
    },
    /// Spots are incompressible: the centre stays a full radius from the walls (thesis).
    Incompressible,
}

/// The spot's walk: a calibrated continuous walk, or hops on the packing lattice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpotWalk {
    /// A random walk with constant rise.
    Free(Walk),
    /// Hops to an up-neighbour site of the packing lattice that holds a particle (the void
    /// model's exclusion rule); none holds one: the spot leaves.
    Lattice,
}

/// The packing the particles start in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Packing {
    /// Particles on the sites of a lattice (the lattice walk needs one).
    Lattice(LatticeKind),
    /// A random packing: a loose fill compacted by gravity-like relaxation ([`relax::random_fill`]).
    Random,
}

impl Packing {
    /// The name used in scenes.
    pub fn name(&self) -> &'static str {
        match self {
            Packing::Lattice(kind) => kind.name(),
            Packing::Random => "random",
        }
    }
}

/// Which spot moves are followed by a relaxation of the packing around them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Relaxation {
    /// None (the thesis).
    Off,
    /// Every move (Rycroft et al. 2006).
    Every,
    /// Each move with probability `1 / one_in`, drawn independently (Rycroft's "1 in k").
    OneIn(u32),
}

/// How the packing is relaxed after spot moves (Rycroft et al. 2006).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelaxConfig {
    /// Which moves.
    pub when: Relaxation,
    /// Fraction of an overlap removed per pass (dimensionless; Rycroft: 0.8).
    pub push: f64,
}

impl RelaxConfig {
    /// No relaxation.
    pub const OFF: RelaxConfig = RelaxConfig {
        when: Relaxation::Off,
        push: 0.8,
    };
}

/// A spot model's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct SpotConfig {
    /// Name in the scene.
    pub name: String,
    /// Field path for errors, e.g. `model[2]`.
    pub field_path: String,
    /// The initial packing.
    pub packing: Packing,
    /// Spot radius `r_s` (d).
    pub radius: f64,
    /// Excess volume per spot in particle volumes; `1/alpha` spots enter per drained particle.
    pub alpha: f64,
    /// Spots enter every `kappa` steps.
    pub kappa: u64,
    /// The walk.
    pub walk: SpotWalk,
    /// Influence function.
    pub influence: Influence,
    /// `Some(n)`: the thesis's constant number of particles in a spot instead of the exact count.
    pub constant_occupancy: Option<f64>,
    /// Shift timing.
    pub timing: Timing,
    /// Walls.
    pub walls: WallRule,
    /// Draining or steady.
    pub regime: Regime,
    /// Particles stay put; their would-be displacements feed the velocity probes (thesis 5.5).
    pub frozen: bool,
    /// 2D mode in a 3D slab: spots keep to the mid-plane and never move in y.
    pub planar: bool,
    /// Relaxation of the packing after spot moves.
    pub relax: RelaxConfig,
    /// In a velocity-only run, spots retire above the highest height looked at plus their
    /// range (nothing lower depends on them); `false` keeps them to the top of the packing.
    pub retire_early: bool,
}

/// Particle radius (d).
const R_P: f64 = 0.5;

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
    cells: CellList,
    silo: Silo,
    /// Height (d) above which spots retire.
    retire_above: f64,
    /// Fill height (d): where returning particles are put.
    fill_top: f64,
    /// Width and thickness (d; thickness 0 in 2D), for confinement in the hot loop.
    walls: [f64; 2],
    /// Steps taken.
    pub steps: u64,
    /// Spots inserted.
    pub spots_inserted: u64,
    /// Particles that left through the orifice.
    pub drained: u64,
    /// Spot moves.
    pub spot_moves: u64,
    /// Particle shifts applied (or, frozen, computed).
    pub particle_updates: u64,
    /// Relaxation passes run.
    pub relaxations: u64,
    /// Mobile particles the relaxation passes moved (or examined).
    pub relaxed_particles: u64,
    relaxer: Relaxer,
    relax_found: Vec<Found>,
    relax_points: Vec<[f64; 3]>,
    relax_moves: Vec<[f64; 3]>,
    found: Vec<Found>,
    rebin: Vec<u32>,
    leaving: Vec<u32>,
}

fn wall_margin(config: &SpotConfig) -> f64 {
    match config.walls {
        WallRule::Truncate { buffer } => buffer,
        WallRule::Incompressible => config.radius,
    }
}

/// Whether the orifice keeps an area (a length in 2D mode) at least `margin` (d) from the walls,
/// where spots can be inserted.
fn entry_has_room(silo: &Silo, margin: f64, planar: bool) -> bool {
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
    let (ylo, yhi) = (margin, t - margin);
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
        let field = |f: &str| format!("{}.{f}", config.field_path);
        let (w, t) = (silo.width(), silo.thickness().unwrap_or(0.0));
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
        let margin = wall_margin(&config);
        // The margin is the spot radius for incompressible spots, else the wall buffer.
        let margin_field = field(if matches!(config.walls, WallRule::Incompressible) {
            "radius"
        } else {
            "wall_buffer"
        });
        if 2.0 * margin >= w || (silo.is_3d() && !config.planar && 2.0 * margin >= t) {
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
        if !matches!(config.walk, SpotWalk::Lattice) && !entry_has_room(silo, margin, config.planar)
        {
            return Err(InvalidField::new(
                margin_field,
                format!(
                    "spots cannot enter: no part of the orifice lies {margin} d or more from the walls"
                ),
            ));
        }
        // The packing last: a random fill takes seconds, and a bad scene should not wait for it.
        let (lattice, positions) = match config.packing {
            Packing::Lattice(kind) => {
                let lattice = Lattice::build(kind, silo, &config.field_path)?;
                let positions = lattice.positions.clone();
                (Some(lattice), positions)
            }
            Packing::Random => {
                let thin = w < 1.0 || silo.height() < 1.0 || (silo.is_3d() && t < 1.0);
                if thin {
                    return Err(InvalidField::new(
                        field("packing"),
                        "a random packing needs a silo at least 1 d wide, thick and high",
                    ));
                }
                let fill = relax::random_fill(silo, rng);
                // Random sequential addition gives up on a particle after 1,000 misses; a
                // silo too thin for the loose fill's density would be silently short.
                if fill.positions.is_empty()
                    || (fill.positions.len() as f64) < 0.9 * fill.target as f64
                {
                    return Err(InvalidField::new(
                        field("packing"),
                        format!(
                            "the silo is too thin for a random packing: {} of {} particles fitted",
                            fill.positions.len(),
                            fill.target
                        ),
                    ));
                }
                (None, fill.positions)
            }
        };
        let range = match config.influence {
            Influence::Step => config.radius * (1.0 + 1e-9),
            Influence::Bump { cutoff } => cutoff,
        };
        let extent = [w, t.max(1.0), silo.height() + 1.0];
        let mut cells = CellList::new(extent, range, positions.len());
        for (id, p) in positions.iter().enumerate() {
            cells.insert(id as u32, *p);
        }
        let fill_top = positions.iter().map(|p| p[2]).fold(0.0, f64::max);
        let retire_above =
            top_of_interest.map_or(fill_top + range, |top| (top + range).min(fill_top + range));
        let n = positions.len();
        Ok(Self {
            origins: positions,
            returns: vec![0; n],
            spots: Vec::new(),
            waiting: std::collections::VecDeque::new(),
            lattice,
            cells,
            silo: silo.clone(),
            retire_above,
            fill_top,
            walls: [silo.width(), silo.thickness().unwrap_or(0.0)],
            steps: 0,
            spots_inserted: 0,
            drained: 0,
            spot_moves: 0,
            particle_updates: 0,
            relaxations: 0,
            relaxed_particles: 0,
            relaxer: Relaxer::default(),
            relax_found: Vec::new(),
            relax_points: Vec::new(),
            relax_moves: Vec::new(),
            found: Vec::with_capacity(512),
            rebin: Vec::new(),
            leaving: Vec::new(),
            config,
        })
    }

    /// The influence range (d).
    pub fn range(&self) -> f64 {
        match self.config.influence {
            Influence::Step => self.config.radius * (1.0 + 1e-9),
            Influence::Bump { cutoff } => cutoff,
        }
    }

    fn weight(&self, r2: f64) -> f64 {
        match self.config.influence {
            Influence::Step => 1.0,
            Influence::Bump { cutoff } => {
                let s = 1.0 - r2 / (cutoff * cutoff);
                s * s
            }
        }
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
        self.cells
            .first_within(self.sites().positions[site as usize], 0.25)
    }

    /// Where particle `id` is (d), if it is in the packing.
    pub fn position(&self, id: u32) -> Option<[f64; 3]> {
        self.cells.position(id)
    }

    /// Whether particle `id` is in the packing.
    pub fn present(&self, id: u32) -> bool {
        self.cells.position(id).is_some()
    }

    /// Shifts the particles around `centre` (d) by `-alpha w_i d_s / sum w` for a spot move
    /// `d_s` (d); `on_shift(id, from, to)` sees every shift. Frozen: computed, not applied.
    pub fn shift(
        &mut self,
        centre: [f64; 3],
        d_s: [f64; 3],
        mut on_shift: impl FnMut(u32, [f64; 3], [f64; 3]),
    ) -> ShiftStats {
        let mut scratch = std::mem::take(&mut self.found);
        let count = self.cells.query(centre, self.range(), &mut scratch);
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
        for f in found.iter() {
            let w = if step { 1.0 } else { self.weight(f.r2) };
            let entry = self.cells.entry(f);
            let from = entry.position;
            let d = [scale * w * d_s[0], scale * w * d_s[1], scale * w * d_s[2]];
            for (total, part) in stats.sum.iter_mut().zip(d) {
                *total += part;
            }
            let to = [from[0] + d[0], from[1] + d[1], from[2] + d[2]];
            on_shift(entry.id, from, to);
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
    fn place(&mut self, f: &Found, id: u32, to: [f64; 3], d: [f64; 3]) {
        let (to, leaves) = self.confine(to);
        if leaves {
            self.leaving.push(id);
        }
        let step = d[0].abs().max(d[1].abs()).max(d[2].abs());
        if self.cells.set_position(f, to, step) {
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
    pub fn relax(&mut self, centre: [f64; 3], mut on_shift: impl FnMut(u32, [f64; 3], [f64; 3])) {
        // Mobile: everything the move shifted (r_s, or the bump's cutoff) plus one diameter.
        let shifted = match self.config.influence {
            Influence::Step => self.config.radius,
            Influence::Bump { cutoff } => cutoff,
        };
        let mobile_range = shifted + 1.0;
        let mut found = std::mem::take(&mut self.relax_found);
        let count = self.cells.query(centre, mobile_range + 1.0, &mut found);
        found.truncate(count);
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
        self.relaxer.pass(
            &points,
            mobile,
            push,
            |p| relax::wall_push(p, w, t, push, |x, y| silo.orifice_contains(x, y)),
            &mut moves,
        );
        for (k, &d) in moves.iter().enumerate() {
            if d == [0.0; 3] {
                continue;
            }
            let from = points[k];
            let to = [from[0] + d[0], from[1] + d[1], from[2] + d[2]];
            let id = self.cells.entry(&found[k]).id;
            on_shift(id, from, to);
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
    fn move_particles(
        &mut self,
        centre: [f64; 3],
        d_s: [f64; 3],
        rng: &mut SimRng,
        on_shift: &mut impl FnMut(u32, [f64; 3], [f64; 3]),
    ) {
        self.shift(centre, d_s, &mut *on_shift);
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
            self.relax(centre, &mut *on_shift);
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
            let open = self.silo.orifice_contains(p[0], p[1]);
            if p[2] < 0.0 && open {
                return (p, true);
            }
            if !open {
                p[2] = R_P;
            }
        }
        (p, false)
    }

    /// Steady regime, free walks: drained particles return on top at random horizontal
    /// positions. (Lattice walks return them where a spot leaves the surface, as voids do.)
    fn return_drained(&mut self, rng: &mut SimRng) {
        if matches!(self.config.walk, SpotWalk::Lattice) {
            return;
        }
        let (w, t) = (self.silo.width(), self.silo.thickness().unwrap_or(0.0));
        while let Some(id) = self.waiting.pop_front() {
            let x = R_P + (w - 2.0 * R_P) * rng.random::<f64>();
            let y = if self.silo.is_3d() {
                R_P + (t - 2.0 * R_P) * rng.random::<f64>()
            } else {
                0.0
            };
            self.put_back(id, [x, y, self.fill_top]);
        }
    }

    fn put_back(&mut self, id: u32, p: [f64; 3]) {
        self.returns[id as usize] += 1;
        self.cells.insert(id, p);
    }

    fn insert_spots(
        &mut self,
        rng: &mut SimRng,
        on_shift: &mut impl FnMut(u32, [f64; 3], [f64; 3]),
    ) {
        let count = (1.0 / self.config.alpha).round().max(1.0) as usize;
        let margin = wall_margin(&self.config);
        let (w, t) = (self.silo.width(), self.silo.thickness().unwrap_or(0.0));
        let (cx, cy) = self.silo.orifice().center();
        let half = self.silo.orifice().half_x();
        for _ in 0..count {
            if let SpotWalk::Lattice = self.config.walk {
                // Like a void: enter at an occupied orifice site; its particle drains.
                let sites = self.sites().orifice_sites.clone();
                let occupied: Vec<u32> = sites
                    .into_iter()
                    .filter(|&s| self.occupant_of_site(s).is_some())
                    .collect();
                if occupied.is_empty() {
                    continue;
                }
                let site = occupied[rng.random_range(0..occupied.len())];
                let p = self.sites().positions[site as usize];
                let below = [p[0], p[1], p[2] - self.sites().kind.layer_spacing()];
                let d_s = [0.0, 0.0, p[2] - below[2]];
                self.shift(p, d_s, &mut *on_shift);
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
                let y = if self.silo.is_3d() && !self.config.planar {
                    margin + (t - 2.0 * margin) * rng.random::<f64>()
                } else {
                    planar_y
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
    pub fn step(&mut self, rng: &mut SimRng, mut on_shift: impl FnMut(u32, [f64; 3], [f64; 3])) {
        if self.steps.is_multiple_of(self.config.kappa) {
            self.insert_spots(rng, &mut on_shift);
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
            self.spot_moves += 1;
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
                        None
                    } else {
                        let (q, _) = if count == 1 {
                            choice[0]
                        } else {
                            choice[rng.random_range(0..count)]
                        };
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
                    if self.silo.is_3d() && !self.config.planar {
                        p[1] = p[1].clamp(margin, t - margin);
                    }
                    (p[2] <= self.retire_above).then_some(p)
                }
            };
            let Some(target) = target else {
                // A late shift still owed for the spot's last move is paid as it retires.
                if self.config.timing == Timing::Late
                    && !matches!(self.config.walk, SpotWalk::Lattice)
                {
                    self.move_particles(spot.position, spot.last_move, rng, &mut on_shift);
                }
                if let (SpotWalk::Lattice, Some(id)) = (self.config.walk, self.waiting.pop_front())
                {
                    self.put_back(id, self.sites().positions[spot.site as usize]);
                }
                self.spots.swap_remove(k);
                continue;
            };
            let d_s = [
                target[0] - spot.position[0],
                target[1] - spot.position[1],
                target[2] - spot.position[2],
            ];
            match self.config.timing {
                Timing::Midpoint => {
                    let mid = [
                        spot.position[0] + 0.5 * d_s[0],
                        spot.position[1] + 0.5 * d_s[1],
                        spot.position[2] + 0.5 * d_s[2],
                    ];
                    self.move_particles(mid, d_s, rng, &mut on_shift);
                }
                Timing::Late => {
                    let late = spot.last_move;
                    self.move_particles(spot.position, late, rng, &mut on_shift);
                }
            }
            spot.position = target;
            spot.last_move = d_s;
            self.spots[k] = spot;
            k += 1;
        }
        self.return_drained(rng);
        self.steps += 1;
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

/// The spot model behind the [`Model`] trait.
pub struct SpotModel {
    config: SpotConfig,
    state: Option<SpotState>,
    needs: Needs,
    tracer_ids: Vec<u32>,
    tracers: Vec<Tracer>,
    moves: Vec<Move>,
    /// Step at which a particle last drained, and the count then (jam detection).
    last_drain_step: u64,
    drained_at_last_check: u64,
    /// Steps a spot takes to rise through the packing.
    transit_steps: u64,
}

impl SpotModel {
    /// A model with `config`; the packing is built in `setup`.
    pub fn new(config: SpotConfig) -> Self {
        Self {
            config,
            state: None,
            needs: Needs::NONE,
            tracer_ids: Vec::new(),
            tracers: Vec::new(),
            moves: Vec::new(),
            last_drain_step: 0,
            drained_at_last_check: 0,
            transit_steps: 1,
        }
    }

    /// The state, once set up.
    pub fn state(&self) -> Option<&SpotState> {
        self.state.as_ref()
    }
}

impl Model for SpotModel {
    fn name(&self) -> &str {
        &self.config.name
    }

    fn kind(&self) -> &'static str {
        "spot"
    }

    fn provides(&self) -> Needs {
        Needs::PARTICLE_MODEL
    }

    fn setup(&mut self, silo: &Silo, request: &Request, rng: &mut SimRng) -> Result<()> {
        // A velocity-only scene lets spots retire above the highest height it looks at.
        let velocity_only = self.config.retire_early
            && !request.needs.is_empty()
            && request.needs == Needs::VELOCITY;
        let top =
            (velocity_only && request.top_of_interest > 0.0).then_some(request.top_of_interest);
        let state = SpotState::new(self.config.clone(), silo, top, rng).map_err(Error::Invalid)?;
        self.tracer_ids = request
            .tracer_seeds
            .iter()
            .map(|seed| {
                crate::model::nearest(
                    state.origins.len(),
                    |id| Point3::from(state.origins[id]),
                    seed,
                )
                .expect("a packing has particles") as u32
            })
            .collect();
        self.tracers = self
            .tracer_ids
            .iter()
            .enumerate()
            .map(|(seed, &id)| Tracer {
                seed,
                position: Point3::from(state.origins[id as usize]),
                drained: false,
            })
            .collect();
        self.needs = request.needs;
        self.transit_steps = match self.config.walk {
            SpotWalk::Free(w) => (silo.height() / w.dz).ceil() as u64,
            SpotWalk::Lattice => state.sites().layer_start.len() as u64,
        }
        .max(1);
        self.state = Some(state);
        Ok(())
    }

    fn step(&mut self, rng: &mut SimRng) -> Result<StepInfo> {
        let state = self.state.as_mut().ok_or_else(|| Error::Model {
            model: self.config.name.clone(),
            message: "step called before setup".into(),
        })?;
        self.moves.clear();
        if self.needs.contains(Needs::VELOCITY) {
            let moves = &mut self.moves;
            state.step(rng, |_, from, to| {
                moves.push(Move {
                    from: Point3::from(from),
                    to: Point3::from(to),
                })
            });
        } else {
            state.step(rng, |_, _, _| {});
        }
        for (tracer, &id) in self.tracers.iter_mut().zip(&self.tracer_ids) {
            match state.position(id) {
                Some(p) if state.returns[id as usize] == 0 => tracer.position = Point3::from(p),
                _ => tracer.drained = true,
            }
        }
        let drained = if self.config.frozen {
            self.config.alpha * state.spots_inserted as f64
        } else {
            state.drained as f64
        };
        let stalled = state.spots.is_empty()
            && state.steps > self.config.kappa
            && matches!(self.config.walk, SpotWalk::Lattice)
            && state
                .sites()
                .orifice_sites
                .iter()
                .all(|&s| state.occupant_of_site(s).is_none());
        // Nothing drained for ten transits of a spot through the silo: the packing has jammed
        // (without relaxation it can compact until no particle is left over the orifice).
        if state.drained > self.drained_at_last_check {
            self.drained_at_last_check = state.drained;
            self.last_drain_step = state.steps;
        }
        let jammed = !self.config.frozen
            && state.steps - self.last_drain_step > 10 * self.transit_steps * self.config.kappa;
        let stop = if stalled {
            Some(StopReason::Drained)
        } else if jammed {
            Some(StopReason::Jammed)
        } else {
            None
        };
        Ok(StepInfo { drained, stop })
    }

    fn view(&self) -> View<'_> {
        let drained = self.state.as_ref().map_or(0.0, |s| {
            if self.config.frozen {
                self.config.alpha * s.spots_inserted as f64
            } else {
                s.drained as f64
            }
        });
        View {
            drained,
            field: None,
            tracers: &self.tracers,
            moves: &self.moves,
            particles: self.state.as_ref().map(|s| s as &dyn ParticleSet),
        }
    }

    fn work(&self) -> WorkCounters {
        let s = self.state.as_ref();
        WorkCounters {
            steps: s.map_or(0, |s| s.steps),
            spot_moves: s.map_or(0, |s| s.spot_moves),
            particle_updates: s.map_or(0, |s| s.particle_updates),
            relaxations: s.map_or(0, |s| s.relaxations),
            ..WorkCounters::default()
        }
    }

    fn describe(&self) -> String {
        let c = &self.config;
        let walk = match c.walk {
            SpotWalk::Free(w) => format!(
                "{:?} walk (sigma {:.4} d, rho {:.4} d, dz {} d, long-run b {:.4} d)",
                w.kind,
                w.sigma,
                w.rho,
                w.dz,
                w.b_long_run()
            ),
            SpotWalk::Lattice => "lattice walk".into(),
        };
        format!(
            "{} particles on {}, r_s = {} d, alpha = {}, kappa = {}, {walk}, {:?} influence, {}, {:?} timing, {:?}, {:?}, {}{}{}",
            self.state.as_ref().map_or(0, |s| s.origins.len()),
            c.packing.name(),
            c.radius,
            c.alpha,
            c.kappa,
            c.influence,
            c.constant_occupancy
                .map_or("exact occupancy".into(), |n| format!(
                    "constant occupancy {n}"
                )),
            c.timing,
            c.walls,
            c.regime,
            match c.relax.when {
                Relaxation::Off => "no relaxation".to_string(),
                Relaxation::Every => format!("relaxed after every move (push {})", c.relax.push),
                Relaxation::OneIn(k) => format!(
                    "relaxed after 1 in {k} moves at random (push {})",
                    c.relax.push
                ),
            },
            if c.frozen { ", frozen" } else { "" },
            if c.planar { ", 2D mode" } else { "" },
        )
    }
}
