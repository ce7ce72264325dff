//! Streamlines from seed points: integrated through a steady field, or the recorded paths of
//! tracers in a particle model.

use super::{Probe, Table};
use crate::model::{MoveFilter, Needs, Request, View};
use crate::models::ckm::{TRACER_TOLERANCE, tracer};
use nalgebra::Point3;

/// Streamlines from `seeds`.
#[derive(Debug, Clone)]
pub struct Streamlines {
    seeds: Vec<Point3<f64>>,
    spacing: f64,
    end_height: f64,
    paths: Vec<Vec<Point3<f64>>>,
}

impl Streamlines {
    /// Streamlines from `seeds` (d) down to `end_height` (d), output every `spacing` (d) of
    /// height.
    pub fn new(seeds: Vec<Point3<f64>>, spacing: f64, end_height: f64) -> Self {
        let paths = seeds.iter().map(|&s| vec![s]).collect();
        Self {
            seeds,
            spacing,
            end_height,
            paths,
        }
    }
}

impl Probe for Streamlines {
    fn request(&self) -> Request {
        Request {
            needs: Needs::PATHS | Needs::TRACERS,
            heights: Vec::new(),
            tracer_seeds: self.seeds.clone(),
            tracer_every: u64::MAX,
            moves: MoveFilter::default(),
            top_of_interest: self.seeds.iter().map(|p| p.z).fold(0.0, f64::max),
        }
    }

    fn observe(&mut self, view: &View<'_>) {
        if view.field.is_some() {
            return;
        }
        for t in view.tracers {
            let path = &mut self.paths[t.seed];
            if path.last() != Some(&t.position) {
                path.push(t.position);
            }
        }
    }

    fn finish(&mut self, view: &View<'_>) -> Table {
        let mut table = Table::new("streamlines", &["seed", "x [d]", "y [d]", "z [d]"]);
        if let Some(field) = view.field {
            for (k, &seed) in self.seeds.iter().enumerate() {
                let end = self.end_height.min(seed.z);
                self.paths[k] =
                    tracer::streamline(field, seed, end, self.spacing, TRACER_TOLERANCE).0;
            }
        }
        for (k, path) in self.paths.iter().enumerate() {
            for p in path {
                table.push(&[k as f64, p.x, p.y, p.z]);
            }
        }
        table
    }
}
