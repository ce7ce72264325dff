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
//! - Order of random draws each step: insertion site, then the shuffle, then one draw per void
//!   with two or more choices (a blocked void or one leaving draws nothing). The spot model's
//!   void-model limit reproduces exactly this order.
//!
//! Until issue 17 a void with no occupied up-neighbour always left, also inside the packing
//! when its up-neighbours held voids that had not moved yet (a wall site with one
//! up-neighbour loses its void that way in about half the orders); runs differ from those of
//! earlier versions only from the first step where that happened.

pub mod lattice;
pub mod settings;

use crate::error::{Error, Result};
use crate::model::{
    Model, Move, Needs, ParticleSet, Request, StepInfo, StopReason, Tracer, View, WorkCounters,
};
use crate::rng::SimRng;
use crate::silo::Silo;
use lattice::{Lattice, LatticeKind};
use nalgebra::Point3;
use rand::RngExt;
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

/// The state of a void model on a built lattice, usable without the `Model` wrapper (the
/// lattice checks and the spot model's limit test drive it directly).
#[derive(Debug, Clone)]
pub struct VoidState {
    /// The lattice.
    pub lattice: Lattice,
    /// Particle id at each site, or [`EMPTY`].
    pub occupant: Vec<u32>,
    /// Site of each particle id, or [`EMPTY`] while drained.
    pub site_of: Vec<u32>,
    /// Sites holding moving voids.
    pub voids: Vec<u32>,
    /// Drained particles waiting to return (steady regime), first out first back.
    pub waiting: VecDeque<u32>,
    /// Regime.
    pub regime: Regime,
    /// Steps taken.
    pub steps: u64,
    /// Particles drained so far.
    pub drained: u64,
    /// Void moves so far (hops plus exits at the surface; waits are not moves).
    pub void_moves: u64,
    /// Times each particle was put back on the surface (steady regime).
    pub returns: Vec<u32>,
    /// Turns a void spent blocked, every up-neighbour holding a void (see the module docs).
    pub waits: u64,
    /// Whether each site holds a void: an empty site is a void or empty space above the free
    /// surface, and only the latter lets a void leave. Kept by [`Self::open`],
    /// [`Self::move_voids`] and nothing else, so `voids` must not be edited by hand.
    is_void: Vec<bool>,
    scratch: Vec<u32>,
}

impl VoidState {
    /// A full lattice: particle `i` on site `i`.
    pub fn full(lattice: Lattice, regime: Regime) -> Self {
        let n = lattice.len() as u32;
        Self {
            occupant: (0..n).collect(),
            site_of: (0..n).collect(),
            voids: Vec::new(),
            waiting: VecDeque::new(),
            lattice,
            regime,
            steps: 0,
            drained: 0,
            void_moves: 0,
            returns: vec![0; n as usize],
            waits: 0,
            is_void: vec![false; n as usize],
            scratch: Vec::with_capacity(8),
        }
    }

    /// Lets one void in at a random occupied orifice site. Returns false if none is occupied.
    pub fn insert(&mut self, rng: &mut SimRng) -> bool {
        self.scratch.clear();
        self.scratch.extend(
            self.lattice
                .orifice_sites
                .iter()
                .copied()
                .filter(|&s| self.occupant[s as usize] != EMPTY),
        );
        if self.scratch.is_empty() {
            return false;
        }
        let site = self.scratch[rng.random_range(0..self.scratch.len())];
        self.open(site)
    }

    /// Opens a void at `site`: its particle drains as at the orifice (steady: it waits to
    /// return). Insertion uses it; checks and tests use it to build a state by hand (a void
    /// anywhere). Returns false, doing nothing, if `site` holds no particle.
    pub fn open(&mut self, site: u32) -> bool {
        let particle = self.occupant[site as usize];
        if particle == EMPTY {
            return false;
        }
        self.occupant[site as usize] = EMPTY;
        self.site_of[particle as usize] = EMPTY;
        if self.regime == Regime::Steady {
            self.waiting.push_back(particle);
        }
        self.drained += 1;
        self.voids.push(site);
        self.is_void[site as usize] = true;
        true
    }

    /// Whether `site` holds a void.
    pub fn is_void(&self, site: u32) -> bool {
        self.is_void[site as usize]
    }

    /// Moves every void once in a random order; `on_move(particle, from_site, to_site)` is told
    /// of every particle that drops.
    #[inline]
    pub fn move_voids(&mut self, rng: &mut SimRng, mut on_move: impl FnMut(u32, u32, u32)) {
        let n = self.voids.len();
        for i in (1..n).rev() {
            let j = rng.random_range(0..=i);
            self.voids.swap(i, j);
        }
        let mut k = 0;
        while k < self.voids.len() {
            let site = self.voids[k];
            let ups = self.lattice.up.neighbors_slice(site);
            let mut choice = [0u32; 8];
            let mut count = 0;
            for &q in ups {
                if self.occupant[q as usize] != EMPTY {
                    choice[count] = q;
                    count += 1;
                }
            }
            if count == 0 {
                // Nothing to take. Up-neighbours that are all voids (moved this step or not
                // yet) mean the void is inside the packing, queued behind them: it waits.
                // Only rare here, so the marker lookups stay off the hop path.
                if !ups.is_empty() && ups.iter().all(|&q| self.is_void[q as usize]) {
                    self.waits += 1;
                    k += 1;
                    continue;
                }
                // Top of the lattice, or empty space above: the free surface. The void
                // leaves; in steady flow a drained particle fills its site.
                self.void_moves += 1;
                self.is_void[site as usize] = false;
                if let Some(p) = self.waiting.pop_front() {
                    self.occupant[site as usize] = p;
                    self.site_of[p as usize] = site;
                    self.returns[p as usize] += 1;
                }
                self.voids.swap_remove(k);
                continue;
            }
            let above = if count == 1 {
                choice[0]
            } else {
                choice[rng.random_range(0..count)]
            };
            let particle = self.occupant[above as usize];
            self.occupant[site as usize] = particle;
            self.site_of[particle as usize] = site;
            self.occupant[above as usize] = EMPTY;
            self.is_void[site as usize] = false;
            self.is_void[above as usize] = true;
            self.void_moves += 1;
            self.voids[k] = above;
            on_move(particle, above, site);
            k += 1;
        }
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
        self.occupant.iter().filter(|&&p| p != EMPTY).count()
    }

    /// Position of a site (d).
    pub fn position(&self, site: u32) -> Point3<f64> {
        let p = self.lattice.positions[site as usize];
        Point3::new(p[0], p[1], p[2])
    }
}

/// Particle `i` starts on site `i`, so origins cost nothing to keep.
impl ParticleSet for VoidState {
    fn count(&self) -> usize {
        self.site_of.len()
    }
    fn position(&self, id: usize) -> Option<Point3<f64>> {
        let site = self.site_of[id];
        (site != EMPTY).then(|| self.position(site))
    }
    fn origin(&self, id: usize) -> Point3<f64> {
        self.position(id as u32)
    }
    fn returns(&self, id: usize) -> u32 {
        self.returns[id]
    }
}

/// The void model behind the [`Model`] trait.
pub struct VoidModel {
    config: VoidConfig,
    state: Option<VoidState>,
    needs: Needs,
    /// Particle ids followed as tracers, with the seed each belongs to.
    tracer_ids: Vec<(usize, u32)>,
    tracers: Vec<Tracer>,
    moves: Vec<Move>,
    /// This step's drops as (particle, from site, to site), reused between steps.
    events: Vec<(u32, u32, u32)>,
    /// Particle volumes one site stands for on the common clock
    /// ([`crate::model::clock_volume_per_particle`]): about 1, or for a 2D lattice in a 3D
    /// slab about the slab's column behind it, `T (sqrt 3 / 2) sqrt 2`, so that the same
    /// drained volume means the same mean drop for every model.
    volume_per_site: f64,
}

impl VoidModel {
    /// A model with `config`; the lattice is built in `setup`.
    pub fn new(config: VoidConfig) -> Self {
        Self {
            config,
            state: None,
            needs: Needs::NONE,
            tracer_ids: Vec::new(),
            tracers: Vec::new(),
            moves: Vec::new(),
            events: Vec::new(),
            volume_per_site: 1.0,
        }
    }

    /// The state, once set up.
    pub fn state(&self) -> Option<&VoidState> {
        self.state.as_ref()
    }
}

impl Model for VoidModel {
    fn name(&self) -> &str {
        &self.config.name
    }

    fn kind(&self) -> &'static str {
        "void"
    }

    fn provides(&self) -> Needs {
        Needs::PARTICLE_MODEL
    }

    fn setup(&mut self, silo: &Silo, request: &Request, _rng: &mut SimRng) -> Result<()> {
        let lattice = Lattice::build_spaced(
            self.config.lattice,
            silo,
            self.config.spacing,
            &self.config.field_path,
        )
        .map_err(Error::Invalid)?;
        let state = VoidState::full(lattice, self.config.regime);
        // Each tracer is the particle on the site nearest its seed.
        self.tracer_ids = request
            .tracer_seeds
            .iter()
            .enumerate()
            .map(|(seed, p)| {
                let nearest =
                    crate::model::nearest(state.lattice.len(), |s| state.position(s as u32), p)
                        .expect("a built lattice has sites");
                (seed, state.occupant[nearest])
            })
            .collect();
        self.tracers = self
            .tracer_ids
            .iter()
            .map(|&(seed, id)| Tracer {
                seed,
                position: state.position(state.site_of[id as usize]),
                drained: false,
            })
            .collect();
        self.needs = request.needs;
        let top = state
            .lattice
            .positions
            .iter()
            .map(|p| p[2])
            .fold(0.0, f64::max)
            + 0.5 * self.config.spacing;
        self.volume_per_site =
            crate::model::clock_volume_per_particle(silo, state.lattice.len(), top);
        self.state = Some(state);
        Ok(())
    }

    fn step(&mut self, rng: &mut SimRng) -> Result<StepInfo> {
        let state = self.state.as_mut().ok_or_else(|| Error::Model {
            model: self.config.name.clone(),
            message: "step called before setup".into(),
        })?;
        self.moves.clear();
        let active = if self.needs.contains(Needs::VELOCITY) {
            let events = &mut self.events;
            events.clear();
            let active = state.step(rng, self.config.kappa, |id, from, to| {
                events.push((id, from, to))
            });
            self.moves.extend(events.iter().map(|&(id, from, to)| Move {
                id,
                from: state.position(from),
                to: state.position(to),
            }));
            active
        } else {
            state.step(rng, self.config.kappa, |_, _, _| {})
        };
        for (tracer, &(_, id)) in self.tracers.iter_mut().zip(&self.tracer_ids) {
            let site = state.site_of[id as usize];
            if site == EMPTY {
                tracer.drained = true;
            } else {
                tracer.position = state.position(site);
            }
        }
        Ok(StepInfo {
            drained: state.drained as f64 * self.volume_per_site,
            stop: (!active).then_some(StopReason::Drained),
        })
    }

    fn view(&self) -> View<'_> {
        View {
            drained: self
                .state
                .as_ref()
                .map_or(0.0, |s| s.drained as f64 * self.volume_per_site),
            field: None,
            tracers: &self.tracers,
            moves: &self.moves,
            particles: self.state.as_ref().map(|s| s as &dyn ParticleSet),
            step_duration: 1.0,
        }
    }

    fn work(&self) -> WorkCounters {
        let s = self.state.as_ref();
        WorkCounters {
            steps: s.map_or(0, |s| s.steps),
            void_moves: s.map_or(0, |s| s.void_moves),
            particle_updates: s.map_or(0, |s| s.void_moves),
            ..WorkCounters::default()
        }
    }

    fn describe(&self) -> String {
        let s = self.state.as_ref();
        format!(
            "{} lattice, {} sites, {:?}, kappa = {}, a drained particle is {:.4} bulk particle volumes on the clock",
            self.config.lattice.name(),
            s.map_or(0, |s| s.lattice.len()),
            self.config.regime,
            self.config.kappa,
            self.volume_per_site
        ) + &if self.config.spacing == 1.0 {
            String::new()
        } else {
            format!(
                ", sites {} d apart",
                crate::settings::num(self.config.spacing)
            )
        }
    }
}
