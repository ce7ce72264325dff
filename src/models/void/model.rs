//! The void model behind the [`Model`] trait: a [`VoidState`] with the probes' requests,
//! its tracers, the moves it records, the common clock and the warm start.

use super::lattice::Lattice;
use super::{EMPTY, VoidConfig, VoidState};
use crate::error::{Error, Result};
use crate::model::{
    Model, Move, Needs, ParticleSet, Request, StepInfo, StopReason, Tracer, View, WorkCounters,
};
use crate::rng::SimRng;
use crate::silo::Silo;
use nalgebra::Point3;

/// The void model behind the [`Model`] trait.
pub struct VoidModel {
    config: VoidConfig,
    state: Option<VoidState>,
    needs: Needs,
    /// The tracers' seeds (d), kept to pick their particles again when the clock starts.
    tracer_seeds: Vec<Point3<f64>>,
    /// Particle ids followed as tracers, with the seed each belongs to.
    tracer_ids: Vec<(usize, u32)>,
    tracers: Vec<Tracer>,
    moves: Vec<Move>,
    /// This step's drops as (particle, from site, to site), reused between steps.
    events: Vec<(u32, u32, u32)>,
    /// Particles drained before the clock started (the warm start).
    drained_before_clock: u64,
    /// The packing's top (d): its highest site plus half a spacing.
    top: f64,
    /// Particle volumes one site stands for on the common clock
    /// ([`crate::model::clock_volume_per_particle`]): about 1, or for a 2D lattice in a 3D
    /// slab about the slab's column behind it, `T (sqrt 3 / 2) sqrt 2`, so that the same
    /// drained volume means the same mean drop for every model.
    volume_per_site: f64,
    /// The lattice's column period and layer spacing (d), over which profiles spread each
    /// move ([`View::move_cell`]).
    move_cell: [f64; 2],
}

impl VoidModel {
    /// A model with `config`; the lattice is built in `setup`.
    pub fn new(config: VoidConfig) -> Self {
        Self {
            config,
            state: None,
            needs: Needs::NONE,
            tracer_seeds: Vec::new(),
            tracer_ids: Vec::new(),
            tracers: Vec::new(),
            moves: Vec::new(),
            events: Vec::new(),
            drained_before_clock: 0,
            top: 0.0,
            volume_per_site: 1.0,
            move_cell: [0.0; 2],
        }
    }

    /// The state, once set up.
    pub fn state(&self) -> Option<&VoidState> {
        self.state.as_ref()
    }

    /// Each tracer's particle: the one nearest its seed now (on a full lattice, the
    /// particle on the site nearest it).
    fn pick_tracers(&mut self) {
        let state = self.state.as_ref().expect("set up");
        let far = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let count = state.returns.len();
        let at = |id: usize| match state.site_of(id as u32) {
            EMPTY => far,
            site => state.position(site),
        };
        self.tracer_ids = self
            .tracer_seeds
            .iter()
            .enumerate()
            .map(|(seed, p)| {
                let id = crate::model::nearest(count, at, p).expect("a lattice has particles");
                (seed, id as u32)
            })
            .collect();
        self.tracers = self
            .tracer_ids
            .iter()
            .map(|&(seed, id)| Tracer {
                seed,
                position: at(id as usize),
                drained: false,
            })
            .collect();
    }

    /// Drained volume on the clock (particle volumes).
    fn clock_drained(&self, state: &VoidState) -> f64 {
        (state.drained - self.drained_before_clock) as f64 * self.volume_per_site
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
        self.move_cell = lattice.cell();
        let mut state = VoidState::full(lattice, self.config.regime);
        self.needs = request.needs;
        // Positions are read every step only by tracers (and paths, residence), layers,
        // diffusion and packing; velocity, maps and fluctuations use the recorded moves. The
        // end of a compare reads every position once (a rebuild).
        let positions = [
            Needs::TRACERS,
            Needs::PATHS,
            Needs::LAYERS,
            Needs::DIFFUSION,
            Needs::PACKING,
        ];
        state.set_tracking(positions.iter().any(|&n| request.needs.contains(n)));
        let top = state
            .lattice
            .positions
            .iter()
            .map(|p| p[2])
            .fold(0.0, f64::max)
            + 0.5 * self.config.spacing;
        self.volume_per_site =
            crate::model::clock_volume_per_particle(silo, state.lattice.len(), top);
        self.top = top;
        self.drained_before_clock = 0;
        self.state = Some(state);
        self.tracer_seeds = request.tracer_seeds.clone();
        self.pick_tracers();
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
            let site = state.site_of(id);
            if site == EMPTY {
                tracer.drained = true;
            } else {
                tracer.position = state.position(site);
            }
        }
        let state = self.state.as_ref().expect("stepped above");
        Ok(StepInfo {
            drained: self.clock_drained(state),
            stop: (!active).then_some(StopReason::Drained),
        })
    }

    fn view(&self) -> View<'_> {
        View {
            drained: self.state.as_ref().map_or(0.0, |s| self.clock_drained(s)),
            field: None,
            tracers: &self.tracers,
            moves: &self.moves,
            totals: None,
            particles: self.state.as_ref().map(|s| s as &dyn ParticleSet),
            step_duration: 1.0,
            move_cell: self.move_cell,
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

    fn transit_steps(&self) -> u64 {
        // A void rises one layer a step (or waits), so after one step per layer the voids in
        // flight are steady at every height.
        self.state
            .as_ref()
            .map_or(0, |s| s.lattice.layer_start.len().saturating_sub(1) as u64)
    }

    fn start_clock(&mut self) {
        let state = self.state.as_mut().expect("set up");
        state.start_clock();
        self.drained_before_clock = state.drained;
        // In steady flow every void crosses every layer, one a step, so a drained particle
        // drops each layer's particles by one layer spacing over the particles a layer holds:
        // the layers' sites less the voids in flight (one a layer and step inserted). The
        // clock's volume per drained particle becomes that drop's bulk volume, where from
        // rest it was the full packing's (top / sites), about 1 % (one void a layer) short.
        let sites = state.lattice.len() as f64;
        let layers = state.lattice.layer_start.len().saturating_sub(1) as f64;
        let in_flight = state.voids_in_flight() as f64;
        let steady = layers * self.move_cell[1] / (sites - in_flight);
        self.volume_per_site *= steady / (self.top / sites);
        self.pick_tracers();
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
