//! Tracer positions against drained volume, sampled every few steps.

use super::{Probe, Table};
use crate::model::{MoveFilter, Needs, Request, View};
use nalgebra::Point3;

/// Tracer positions from `seeds`, recorded every `every` steps.
#[derive(Debug, Clone)]
pub struct Tracers {
    seeds: Vec<Point3<f64>>,
    every: u64,
    steps: u64,
    table: Table,
}

impl Tracers {
    /// Tracers started at `seeds` (d), recorded every `every` steps (at least 1).
    pub fn new(seeds: Vec<Point3<f64>>, every: u64) -> Self {
        Self {
            seeds,
            every: every.max(1),
            steps: 0,
            table: Table::new(
                "tracers",
                &["seed", "drained [V_p]", "x [d]", "y [d]", "z [d]", "left"],
            ),
        }
    }

    fn record(&mut self, view: &View<'_>) {
        for t in view.tracers {
            self.table.push(&[
                t.seed as f64,
                view.drained,
                t.position.x,
                t.position.y,
                t.position.z,
                t.drained as u8 as f64,
            ]);
        }
    }
}

impl Probe for Tracers {
    fn request(&self) -> Request {
        Request {
            needs: Needs::TRACERS,
            heights: Vec::new(),
            tracer_seeds: self.seeds.clone(),
            tracer_every: self.every,
            moves: MoveFilter::default(),
            top_of_interest: self.seeds.iter().map(|p| p.z).fold(0.0, f64::max),
        }
    }

    fn start(&mut self, view: &View<'_>) {
        self.record(view);
    }

    fn observe(&mut self, view: &View<'_>) {
        self.steps += 1;
        if self.steps.is_multiple_of(self.every) {
            self.record(view);
        }
    }

    fn finish(&mut self, _view: &View<'_>) -> Table {
        std::mem::replace(&mut self.table, Table::new("tracers", &[]))
    }
}
