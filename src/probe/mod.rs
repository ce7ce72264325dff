//! Observables. Each probe declares what it needs ([`Request`]), watches a model through its
//! read-only [`View`] after every step, and finishes into a [`Table`] written as CSV.

pub mod diffusion;
pub mod packing;
pub mod profile;
pub mod residence;
pub mod snapshots;
pub mod streamline;
pub mod tracers;
pub mod velocity_map;

use crate::model::{Needs, Request, View};

/// A table of results: one CSV file, header row first.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// File stem (`profiles` becomes `profiles.csv`).
    pub name: String,
    /// Column names, with units in brackets.
    pub header: Vec<String>,
    /// Rows of values, each as long as the header.
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// An empty table with `header`.
    pub fn new(name: &str, header: &[&str]) -> Self {
        Self {
            name: name.to_string(),
            header: header.iter().map(|s| s.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// Appends a row of numbers.
    pub fn push(&mut self, values: &[f64]) {
        self.rows
            .push(values.iter().map(|v| v.to_string()).collect());
    }

    /// Prefixes every row with `column = value` (the driver's `model` column).
    pub fn with_leading_column(mut self, column: &str, value: &str) -> Self {
        self.header.insert(0, column.to_string());
        for row in &mut self.rows {
            row.insert(0, value.to_string());
        }
        self
    }
}

/// An observable of a running model.
pub trait Probe: Send {
    /// Told, before anything else, what the model provides: a probe that can do without part
    /// of what it would ask (the velocity map's spreads of a model that predicts the mean
    /// field only, the snapshots of a model without particles) drops it here, and says so in
    /// its results, so that one scene's probes run on every model.
    fn fit(&mut self, _provides: Needs) {}
    /// What the probe needs the model to provide.
    fn request(&self) -> Request;
    /// Called once after setup, before the first step.
    fn start(&mut self, _view: &View<'_>) {}
    /// Called after every step.
    fn observe(&mut self, view: &View<'_>);
    /// The results, from everything observed and the final view.
    fn finish(&mut self, view: &View<'_>) -> Table;
    /// Files beside the table (particle snapshots), taken after [`Probe::finish`]: paths
    /// relative to the model's own folder of the output, and their bytes.
    fn files(&mut self) -> Vec<(String, Vec<u8>)> {
        Vec::new()
    }
}

/// Gauss-Legendre nodes on `[-1, 1]` and weights, three points (exact for quintics).
pub(crate) const GAUSS3: [(f64, f64); 3] = [
    (-0.774_596_669_241_483_4, 5.0 / 9.0),
    (0.0, 8.0 / 9.0),
    (0.774_596_669_241_483_4, 5.0 / 9.0),
];
