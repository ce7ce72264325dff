//! [`CkmModel`]: the kinematic model behind the [`Model`] trait. The field is solved once in
//! `setup`; each step drains a fixed volume and advects the tracers through the field for the
//! time that takes.

use super::config::{CkmConfig, CkmSource, TRACER_TOLERANCE};
use super::{solve, tracer};
use crate::error::{Error, Result};
use crate::model::{Model, Needs, Request, SteadyField, StepInfo, Tracer, View, WorkCounters};
use crate::rng::SimRng;
use crate::silo::Silo;
use std::f64::consts::PI;

/// The kinematic model on one silo.
pub struct CkmModel {
    config: CkmConfig,
    silo: Option<Silo>,
    field: Option<Box<dyn SteadyField>>,
    /// Description of how the field was computed, for manifests.
    solution: String,
    tracers: Vec<Tracer>,
    /// Drained particle volumes per unit model time.
    drain_rate: f64,
    /// Tracers are advected every this many steps (and at the end).
    tracer_every: u64,
    /// Model time not yet applied to the tracers.
    pending_time: f64,
    drained: f64,
    work: WorkCounters,
}

impl CkmModel {
    /// A model with `config`; nothing is computed before `setup`.
    pub fn new(config: CkmConfig) -> Self {
        Self {
            config,
            silo: None,
            field: None,
            solution: String::new(),
            tracers: Vec::new(),
            drain_rate: 1.0,
            tracer_every: 1,
            pending_time: 0.0,
            drained: 0.0,
            work: WorkCounters::default(),
        }
    }

    /// Moves the tracers through the time accumulated since they last moved.
    fn advect_tracers(&mut self) {
        let (Some(field), dt) = (self.field.as_deref(), self.pending_time) else {
            return;
        };
        if dt <= 0.0 {
            return;
        }
        for tracer in self.tracers.iter_mut().filter(|t| !t.drained) {
            let (p, drained, tries) = tracer::advect(field, tracer.position, dt, TRACER_TOLERANCE);
            tracer.position = p;
            tracer.drained = drained;
            self.work.tracer_steps += tries;
        }
        self.pending_time = 0.0;
    }
}

impl Model for CkmModel {
    fn name(&self) -> &str {
        &self.config.name
    }

    fn kind(&self) -> &'static str {
        "ckm"
    }

    fn provides(&self) -> Needs {
        Needs::VELOCITY | Needs::MAP | Needs::TRACERS | Needs::PATHS
    }

    fn setup(&mut self, silo: &Silo, request: &Request, _rng: &mut SimRng) -> Result<()> {
        let cfg = self.config.clone();
        cfg.b
            .validate(&format!("{}.b", cfg.field_path), silo.height())
            .map_err(Error::Invalid)?;
        let seeds_top = request.tracer_seeds.iter().map(|p| p.z).fold(0.0, f64::max);
        let top = request
            .heights
            .iter()
            .copied()
            .fold(seeds_top, f64::max)
            .max(request.top_of_interest)
            .min(silo.height())
            .max(cfg.start_height);
        let every_step = request.needs.contains(Needs::TRACERS)
            || request.needs.contains(Needs::PATHS)
            || request.needs.contains(Needs::MAP);
        if let Some(&h) = request.heights.iter().find(|&&h| h < cfg.start_height) {
            return Err(cfg.invalid(
                "start_height",
                format!("{} d is above the requested height {h} d", cfg.start_height),
            ));
        }
        let (field, solution, updates) =
            solve::solve(&cfg, silo, &request.heights, top, every_step)?;
        self.tracers = request
            .tracer_seeds
            .iter()
            .enumerate()
            .map(|(seed, &position)| Tracer {
                seed,
                position,
                drained: false,
            })
            .collect();
        let particle_volume = if silo.is_3d() { PI / 6.0 } else { PI / 4.0 };
        let flux = match cfg.source {
            // A source of another width carries its own flux at unit speed.
            CkmSource::Orifice => match (cfg.source_width, silo.orifice()) {
                (Some(w), crate::silo::Orifice::Slot { half_width, .. }) => {
                    silo.orifice_measure() * w / (2.0 * half_width)
                }
                (Some(w), crate::silo::Orifice::Rect { half_x, .. }) => {
                    silo.orifice_measure() * w / (2.0 * half_x)
                }
                _ => silo.orifice_measure(),
            },
            CkmSource::Point => silo.thickness().filter(|_| !silo.is_3d()).unwrap_or(1.0),
        };
        self.drain_rate = cfg.packing_fraction * flux / particle_volume;
        self.tracer_every = request.tracer_every.max(1);
        self.work.grid_point_updates = updates;
        self.field = Some(field);
        self.solution = solution;
        self.silo = Some(silo.clone());
        Ok(())
    }

    fn step(&mut self, _rng: &mut SimRng) -> Result<StepInfo> {
        if self.field.is_none() {
            return Err(Error::Model {
                model: self.config.name.clone(),
                message: "step called before setup".into(),
            });
        }
        self.pending_time += self.config.drain_per_step / self.drain_rate;
        self.work.steps += 1;
        if self.work.steps.is_multiple_of(self.tracer_every) {
            self.advect_tracers();
        }
        self.drained += self.config.drain_per_step;
        Ok(StepInfo {
            drained: self.drained,
            stop: None,
        })
    }

    fn finish(&mut self) {
        self.advect_tracers();
    }

    fn view(&self) -> View<'_> {
        View {
            drained: self.drained,
            field: self.field.as_deref(),
            tracers: &self.tracers,
            moves: &[],
            totals: None,
            particles: None,
            step_duration: self.config.drain_per_step / self.drain_rate,
            move_cell: [0.0; 2],
        }
    }

    fn work(&self) -> WorkCounters {
        self.work
    }

    fn describe(&self) -> String {
        self.solution.clone()
    }
}
