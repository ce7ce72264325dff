//! The Caram-Hong void model: voids enter at the orifice and hop up a lattice, and each hop
//! drops one particle into the void's old site.
//!
//! Rules, all stated here because results depend on them:
//! - Insertion: every `kappa` steps one void enters at a bottom-row orifice site chosen
//!   uniformly among the occupied ones; the particle there drains.
//! - Motion: each step every void has one turn, in a random order drawn afresh each step
//!   (Fisher-Yates). At its turn a void looks at its up-neighbours as they are then, so a
//!   particle taken by an earlier void this step is not available to a later one (the rule for
//!   voids competing for one particle). It takes one of the occupied up-neighbours with equal
//!   probability (no draw when only one is occupied).
//! - Blocking: with no up-neighbour occupied and every up-neighbour holding a void (one still
//!   to move this step, or one that has just moved in), the void is inside the packing behind
//!   other voids: it stays where it is this step and tries again next step (no draw). An empty
//!   site is thus either a void or empty space above the free surface, and the model tells
//!   them apart with a per-site void marker.
//! - Free surface: with no up-neighbour occupied and at least one that is empty space, or no
//!   up-neighbour at all (the lattice's top layer), the void has reached the free surface and
//!   leaves.
//! - Regimes: `draining` lets the packing empty (the run stops with `Drained` once nothing can
//!   enter or move); `steady` puts each drained particle back at the site where a void leaves
//!   the free surface, so the silo stays full and voids leave from the top layer only.
//! - A slab periodic in y: the 3D lattice wraps (see [`lattice`]), so a void at any y has the
//!   same choices; nothing else changes (moves report their sites' positions, inside the period).
//! - Order of random draws each step: insertion site, then the shuffle, then one draw per void
//!   with two or more choices (a blocked void or one leaving draws nothing). The spot model's
//!   void-model limit reproduces exactly this order.
//!
//! Until issue 17 a void with no occupied up-neighbour always left, also inside the packing
//! when its up-neighbours held voids that had not moved yet (a wall site with one
//! up-neighbour loses its void that way in about half the orders); runs differ from those of
//! earlier versions only from the first step where that happened.

pub mod lattice;
mod model;
pub mod settings;
mod tiled;

pub use model::VoidModel;

use crate::model::ParticleSet;
use crate::rng::SimRng;
use lattice::{Lattice, LatticeKind};
use nalgebra::Point3;
use std::collections::VecDeque;

/// Marks an empty site.
pub const EMPTY: u32 = u32::MAX;

/// Draining or steady.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Regime {
    /// The packing empties.
    Draining,
    /// Drained particles return at the free surface.
    Steady,
}

/// A void model's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct VoidConfig {
    /// Name in the scene.
    pub name: String,
    /// Field path for errors, e.g. `model[1]`.
    pub field_path: String,
    /// The lattice.
    pub lattice: LatticeKind,
    /// Draining or steady.
    pub regime: Regime,
    /// A void enters every `kappa` steps (at least 1).
    pub kappa: u64,
    /// The lattice's nearest-neighbour distance (d): sites as cells of this size, so the
    /// model's b is `spacing` times the unit lattice's (1: one site a particle).
    pub spacing: f64,
}

/// A working site's content that is not a particle: a void (set by [`VoidState::open`] and
/// the hops), or [`EMPTY`] space above the free surface.
const VOID: u32 = u32::MAX - 1;

/// Voids whose memory [`VoidState::move_voids`] gathers ahead of their turns.
const GATHER: usize = 16;

/// The state of a void model on a built lattice, usable without the `Model` wrapper (the
/// lattice checks and the spot model's limit test drive it directly).
///
/// Sites and particles are named as the lattice numbers them (particle `i` starts on site
/// `i`); inside, the state keeps its sites in the tile-by-tile order of [`tiled::Layout`],
/// where the sites a void visits lie close together in memory, and translates sites (not
/// particles) at the accessors.
#[derive(Debug, Clone)]
pub struct VoidState {
    /// The lattice.
    pub lattice: Lattice,
    /// Regime.
    pub regime: Regime,
    /// Steps taken.
    pub steps: u64,
    /// Particles drained so far.
    pub drained: u64,
    /// Void moves so far (hops plus exits at the surface; waits are not moves).
    pub void_moves: u64,
    /// Turns a void spent blocked, every up-neighbour holding a void (see the module docs).
    pub waits: u64,
    /// The working order and the up-neighbours in it.
    layout: tiled::Layout,
    /// At each working site (plus the padding slot, always [`EMPTY`]): the id of its particle
    /// (the lattice site it started on, so that a drop is reported without a look-up: a
    /// random read per hop beyond the caches), [`VOID`] or [`EMPTY`]. A void and empty space
    /// are both empty of particles, and only the latter lets a void leave, hence the two
    /// markers.
    occ: Vec<u32>,
    /// Working site of each particle by id, or [`EMPTY`] while drained; kept up to date only
    /// while `tracking` (else empty).
    site_of: Vec<u32>,
    /// Whether the hops keep `site_of` (see [`VoidState::set_tracking`]).
    tracking: bool,
    /// Without tracking: `site_of` rebuilt from the occupancy at the first read after a
    /// change (every change clears it).
    inverse: std::sync::OnceLock<Vec<u32>>,
    /// Times each particle (by id) was put back on the surface (steady regime).
    returns: Vec<u32>,
    /// Working sites holding moving voids.
    voids: Vec<u32>,
    /// Drained particles (ids) waiting to return (steady regime), first out first
    /// back.
    waiting: VecDeque<u32>,
    /// The lattice's orifice sites, in its order, as working sites.
    orifice: Vec<u32>,
    /// After a warm start, each particle's lattice site when the clock started ([`EMPTY`]
    /// if it was out of the packing then); before one, particle `i` started on site `i`.
    origin_sites: Option<Vec<u32>>,
    /// The occupied orifice sites of an insertion, as indices into `orifice`.
    scratch: Vec<usize>,
}

impl VoidState {
    /// A full lattice: particle `i` on site `i`.
    pub fn full(lattice: Lattice, regime: Regime) -> Self {
        let layout = tiled::Layout::new(&lattice);
        let n = lattice.len() as u32;
        let mut occ = layout.inv.clone();
        occ.push(EMPTY);
        let orifice = lattice
            .orifice_sites
            .iter()
            .map(|&s| layout.perm[s as usize])
            .collect();
        Self {
            occ,
            site_of: layout.perm.clone(),
            tracking: true,
            inverse: std::sync::OnceLock::new(),
            returns: vec![0; n as usize],
            voids: Vec::new(),
            waiting: VecDeque::new(),
            orifice,
            origin_sites: None,
            layout,
            lattice,
            regime,
            steps: 0,
            drained: 0,
            void_moves: 0,
            waits: 0,
            scratch: Vec::with_capacity(8),
        }
    }

    /// Whether every hop keeps each particle's site (the default), or only the occupancy
    /// (`false`): a run whose probes read no particle positions (mean velocity, maps and
    /// fluctuations come from the recorded moves, which name particles from the occupancy)
    /// saves a scattered store a hop and the array's share of the cache. Without it the
    /// position accessors stay correct, each first read after a step rebuilding the sites
    /// from the occupancy (O(sites)), so a caller reading positions every step keeps it on.
    /// The draws and the moves are the same either way.
    pub fn set_tracking(&mut self, on: bool) {
        if on && !self.tracking {
            self.site_of = self.rebuilt_sites();
        } else if !on {
            self.site_of = Vec::new();
        }
        self.tracking = on;
        self.inverse = std::sync::OnceLock::new();
    }

    /// Each particle's working site (by id) from the occupancy.
    fn rebuilt_sites(&self) -> Vec<u32> {
        let mut sites = vec![EMPTY; self.returns.len()];
        for (t, &p) in self.occ.iter().enumerate() {
            if p < VOID {
                sites[p as usize] = t as u32;
            }
        }
        sites
    }

    /// Each particle's working site by id, kept or rebuilt.
    fn sites(&self) -> &[u32] {
        if self.tracking {
            &self.site_of
        } else {
            self.inverse.get_or_init(|| self.rebuilt_sites())
        }
    }

    /// The particle on `site`, or [`EMPTY`] (a void or empty space).
    pub fn occupant(&self, site: u32) -> u32 {
        match self.occ[self.layout.perm[site as usize] as usize] {
            p if p < VOID => p,
            _ => EMPTY,
        }
    }

    /// The site of particle `id`, or [`EMPTY`] while it is drained.
    pub fn site_of(&self, id: u32) -> u32 {
        match self.sites()[id as usize] {
            EMPTY => EMPTY,
            t => self.layout.inv[t as usize],
        }
    }

    /// Starts the clock's origins now (the warm start): every particle's origin is where it
    /// is, and none has returned yet.
    pub fn start_clock(&mut self) {
        self.origin_sites = Some(self.particle_sites());
        self.returns.fill(0);
    }

    /// The site of every particle by id ([`EMPTY`] while drained): a snapshot for checks.
    pub fn particle_sites(&self) -> Vec<u32> {
        (0..self.returns.len() as u32)
            .map(|id| self.site_of(id))
            .collect()
    }

    /// Sites holding moving voids, in the order they move next (before the shuffle).
    pub fn voids(&self) -> impl ExactSizeIterator<Item = u32> + '_ {
        self.voids.iter().map(|&t| self.layout.inv[t as usize])
    }

    /// Number of voids in flight.
    pub fn void_count(&self) -> usize {
        self.voids.len()
    }

    /// Voids in flight.
    pub fn voids_in_flight(&self) -> usize {
        self.voids.len()
    }

    /// Drained particles waiting to return (steady regime).
    pub fn waiting_count(&self) -> usize {
        self.waiting.len()
    }

    /// Lets one void in at a random occupied orifice site, in proportion to its cell's
    /// share of the opening ([`lattice::pick_entry`]). Returns false if none is occupied.
    pub fn insert(&mut self, rng: &mut SimRng) -> bool {
        self.scratch.clear();
        self.scratch
            .extend((0..self.orifice.len()).filter(|&i| self.occ[self.orifice[i] as usize] < VOID));
        match lattice::pick_entry(&self.scratch, &self.lattice.orifice_weights, rng) {
            Some(i) => self.open_working(self.orifice[i]),
            None => false,
        }
    }

    /// Opens a void at `site`: its particle drains as at the orifice (steady: it waits to
    /// return). Insertion uses it; checks and tests use it to build a state by hand (a void
    /// anywhere). Returns false, doing nothing, if `site` holds no particle.
    pub fn open(&mut self, site: u32) -> bool {
        self.open_working(self.layout.perm[site as usize])
    }

    fn open_working(&mut self, t: u32) -> bool {
        let particle = self.occ[t as usize];
        if particle >= VOID {
            return false;
        }
        self.occ[t as usize] = VOID;
        if self.tracking {
            self.site_of[particle as usize] = EMPTY;
        } else {
            self.inverse = std::sync::OnceLock::new();
        }
        if self.regime == Regime::Steady {
            self.waiting.push_back(particle);
        }
        self.drained += 1;
        self.voids.push(t);
        true
    }

    /// Whether `site` holds a void.
    pub fn is_void(&self, site: u32) -> bool {
        self.occ[self.layout.perm[site as usize] as usize] == VOID
    }

    /// Moves every void once in a random order; `on_move(particle, from_site, to_site)` is told
    /// of every particle that drops.
    #[inline]
    pub fn move_voids(&mut self, rng: &mut SimRng, on_move: impl FnMut(u32, u32, u32)) {
        if self.tracking {
            self.move_voids_with::<true>(rng, on_move);
        } else {
            self.inverse = std::sync::OnceLock::new();
            self.move_voids_with::<false>(rng, on_move);
        }
    }

    /// [`VoidState::move_voids`], keeping `site_of` when `TRACK`.
    #[inline]
    fn move_voids_with<const TRACK: bool>(
        &mut self,
        rng: &mut SimRng,
        mut on_move: impl FnMut(u32, u32, u32),
    ) {
        let n = self.voids.len();
        for i in (1..n).rev() {
            let j = crate::rng::below(rng, i + 1);
            self.voids.swap(i, j);
        }
        let Self {
            layout,
            occ,
            site_of,
            returns,
            voids,
            waiting,
            void_moves,
            waits,
            ..
        } = self;
        let stride = layout.stride;
        let mut k = 0;
        let mut gathered = 0;
        let mut touched = 0u32;
        while k < voids.len() {
            if k >= gathered {
                // Beyond the caches a void's turn is a chain of dependent misses (its
                // up-neighbours, their occupancy, the moving particle's entry), and one void's
                // turn can change what the next sees, so turns run one by one. The memory the
                // next GATHER voids will need is loaded here first, as independent loads the
                // processor overlaps; their turns then find it in cache. Only the order of
                // memory traffic changes: a void that an exit moves into the gathered range
                // is just not gathered. (A three-stage pipeline a batch apart measured no
                // faster.)
                gathered = (k + GATHER).min(voids.len());
                for &t in &voids[k..gathered] {
                    touched ^= layout.ups[t as usize * stride] ^ occ[t as usize];
                }
                for &t in &voids[k..gathered] {
                    for &q in &layout.ups[t as usize * stride..(t as usize + 1) * stride] {
                        let p = occ[q as usize];
                        touched ^= p;
                        if TRACK {
                            // The particle's entry, which a hop rewrites (the markers and the
                            // padding's EMPTY lie past the end: nothing to load).
                            touched ^= site_of.get(p as usize).copied().unwrap_or(0);
                        }
                    }
                }
            }
            let site = voids[k];
            let base = site as usize * stride;
            let ups = &layout.ups[base..base + stride];
            // Branch-free gathering of the occupied up-neighbours, in the lattice's order (the
            // padding slot is never occupied).
            let mut choice = [0u32; 8];
            let mut count = 0;
            for &q in ups {
                choice[count] = q;
                count += usize::from(occ[q as usize] < VOID);
            }
            if count == 0 {
                // Nothing to take. Up-neighbours that are all voids (moved this step or not
                // yet) mean the void is inside the packing, queued behind them: it waits.
                // Only rare here, so the marker lookups stay off the hop path.
                let mut real = layout.ups_of(site).peekable();
                if real.peek().is_some() && real.all(|q| occ[q as usize] == VOID) {
                    *waits += 1;
                    k += 1;
                    continue;
                }
                // Top of the lattice, or empty space above: the free surface. The void
                // leaves; in steady flow a drained particle fills its site.
                *void_moves += 1;
                occ[site as usize] = EMPTY;
                if let Some(p) = waiting.pop_front() {
                    occ[site as usize] = p;
                    if TRACK {
                        site_of[p as usize] = site;
                    }
                    returns[p as usize] += 1;
                }
                voids.swap_remove(k);
                continue;
            }
            let above = if count == 1 {
                choice[0]
            } else {
                choice[crate::rng::below(rng, count)]
            };
            let particle = occ[above as usize];
            occ[site as usize] = particle;
            if TRACK {
                site_of[particle as usize] = site;
            }
            occ[above as usize] = VOID;
            *void_moves += 1;
            voids[k] = above;
            on_move(
                particle,
                layout.inv[above as usize],
                layout.inv[site as usize],
            );
            k += 1;
        }
        std::hint::black_box(touched);
    }

    /// One model step: insertion (every `kappa` steps), then every void moves.
    pub fn step(
        &mut self,
        rng: &mut SimRng,
        kappa: u64,
        on_move: impl FnMut(u32, u32, u32),
    ) -> bool {
        let inserted = self.steps.is_multiple_of(kappa) && self.insert(rng);
        self.move_voids(rng, on_move);
        self.steps += 1;
        inserted || !self.voids.is_empty()
    }

    /// Particles in the packing (not drained or waiting).
    pub fn particles_in_packing(&self) -> usize {
        self.occ.iter().filter(|&&p| p < VOID).count()
    }

    /// Position of a site (d).
    pub fn position(&self, site: u32) -> Point3<f64> {
        let p = self.lattice.positions[site as usize];
        Point3::new(p[0], p[1], p[2])
    }
}

/// Particle `i` starts on site `i`, so origins cost nothing to keep until a warm start.
impl ParticleSet for VoidState {
    fn count(&self) -> usize {
        self.returns.len()
    }
    fn position(&self, id: usize) -> Option<Point3<f64>> {
        let site = self.site_of(id as u32);
        (site != EMPTY).then(|| self.position(site))
    }
    fn origin(&self, id: usize) -> Point3<f64> {
        match self.origin_sites.as_ref().map(|sites| sites[id]) {
            Some(site) if site != EMPTY => self.position(site),
            _ => self.position(id as u32),
        }
    }
    fn returns(&self, id: usize) -> u32 {
        self.returns[id]
    }
}
