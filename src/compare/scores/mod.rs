//! The score families. Each implements [`ScoreFamily`]: what it needs of the runs, and its
//! scores, tables and charts from their outcomes. [`FAMILIES`] lists them in report order;
//! adding a family is one file here and one line in that list.

pub mod b_fit;
pub mod cost;
pub mod diffusion;
pub mod first_passage;
pub mod flow_index;
pub mod flow_map;
pub mod literature;
pub mod mean_flow;
pub mod mixing;
pub mod packing;
pub mod reference_data;
pub mod residence;
pub mod streamlines;
pub mod velocity_map;

use super::Score;
use super::jobs::{self, JobOutcome};
use super::reference::ReferenceData;
use super::stats::{Estimate, mean_ci};
use crate::model::Needs;
use crate::probe::Table;
use crate::scene::Scene;

/// One family of scores.
pub trait ScoreFamily: Sync {
    /// What the family needs the jobs to observe for `scene` (nothing when the scene does not
    /// ask for it).
    fn needs(&self, scene: &Scene) -> Needs;
    /// The family's scores, tables and charts.
    fn score(&self, outcomes: &Outcomes) -> Scored;
    /// The names of the scores it may write (`scores.csv`'s `score` column).
    fn names(&self) -> &'static [&'static str];
}

/// Every family, in the order of the score table, the CSV files and the figures.
pub const FAMILIES: [&dyn ScoreFamily; 12] = [
    &mean_flow::MeanFlow,
    &b_fit::BFit,
    &flow_index::FlowIndex,
    &diffusion::Diffusion,
    &mixing::Mixing,
    &packing::PackingScores,
    &streamlines::StreamlineScores,
    &velocity_map::VelocityMaps,
    &residence::ResidenceTimes,
    &reference_data::ReferenceDataFits,
    &cost::Cost,
    &literature::Literature,
];

/// The union of every family's needs for `scene`.
pub fn needs(scene: &Scene) -> Needs {
    FAMILIES
        .iter()
        .fold(Needs::NONE, |all, f| all | f.needs(scene))
}

/// Velocity when the scene has profile heights, else nothing: what the families read from
/// the profiles need.
pub fn velocity_if_profiled(scene: &Scene) -> Needs {
    if jobs::heights(scene).0.is_empty() {
        Needs::NONE
    } else {
        Needs::VELOCITY
    }
}

/// What a family produced.
#[derive(Debug, Default)]
pub struct Scored {
    /// Score rows.
    pub scores: Vec<Score>,
    /// Series behind the charts, as CSV tables.
    pub tables: Vec<Table>,
    /// Charts: file name and SVG text.
    pub charts: Vec<(String, String)>,
    /// Figure captions: chart file name and what a reader needs to read it (what is drawn,
    /// from which replicas, what could be misread).
    pub captions: Vec<(String, String)>,
}

impl Scored {
    /// Adds the score `score` of `model` (at `height` in d) from replica `values`: their mean
    /// and Student-t 95 % interval.
    pub fn push(
        &mut self,
        model: &str,
        score: &str,
        height: Option<f64>,
        values: &[f64],
        note: &str,
    ) {
        let (value, ci95) = mean_ci(values);
        self.push_value(model, score, height, value, ci95, note);
    }

    /// Adds a score with an interval that need not be symmetric.
    pub fn push_estimate(
        &mut self,
        model: &str,
        score: &str,
        height: Option<f64>,
        estimate: Estimate,
        note: &str,
    ) {
        self.scores.push(Score {
            model: model.into(),
            score: score.into(),
            height,
            value: estimate.value,
            ci95: None,
            interval: estimate.interval,
            note: note.into(),
        });
    }

    /// Adds a score row as it is.
    pub fn push_value(
        &mut self,
        model: &str,
        score: &str,
        height: Option<f64>,
        value: f64,
        ci95: Option<f64>,
        note: &str,
    ) {
        self.scores.push(Score {
            model: model.into(),
            score: score.into(),
            height,
            value,
            ci95,
            interval: ci95.map(|c| (value - c, value + c)),
            note: note.into(),
        });
    }
}

/// The jobs' outcomes with what every family reads beside them.
pub struct Outcomes<'a> {
    /// The scene compared.
    pub scene: &'a Scene,
    /// Every job, in job order (borrowed: a fit scores many evaluations against one cached
    /// reference).
    pub jobs: Vec<&'a JobOutcome>,
    /// Reference data, when the scene names it.
    pub data: Option<&'a ReferenceData>,
    /// Model names, by model index.
    pub names: Vec<String>,
    /// The model the others are scored against: `[compare] reference`, or the first CKM.
    pub reference: Option<usize>,
    /// Profile heights (d).
    pub heights: Vec<f64>,
    /// Each model's replicas' fitted b (d), overall and per b_fit height: fitted once, when
    /// first asked for (the b_fit and diffusion families both read it).
    pub(super) b_fits: Vec<std::sync::OnceLock<Vec<b_fit::ReplicaFit>>>,
}

impl<'a> Outcomes<'a> {
    /// Gathers what the families read.
    pub fn new(scene: &'a Scene, jobs: &'a [JobOutcome], data: Option<&'a ReferenceData>) -> Self {
        Self::of_jobs(scene, jobs.iter().collect(), data)
    }

    /// [`Outcomes::new`] of jobs held in different places, in job order.
    pub fn of_jobs(
        scene: &'a Scene,
        jobs: Vec<&'a JobOutcome>,
        data: Option<&'a ReferenceData>,
    ) -> Self {
        let names: Vec<String> = scene.models.iter().map(|m| m.name().to_string()).collect();
        let reference = scene.compare.reference.clone().or_else(|| {
            scene
                .models
                .iter()
                .find(|m| m.kind() == "ckm")
                .map(|m| m.name().to_string())
        });
        let reference = reference
            .as_ref()
            .and_then(|r| names.iter().position(|n| n == r));
        Outcomes {
            scene,
            jobs,
            data,
            names,
            reference,
            heights: jobs::heights(scene).0,
            b_fits: (0..scene.models.len())
                .map(|_| Default::default())
                .collect(),
        }
    }

    /// The jobs of model `m`, in replica order.
    pub fn of(&self, m: usize) -> Vec<&'a JobOutcome> {
        self.jobs.iter().copied().filter(|o| o.model == m).collect()
    }

    /// The replica mean of model `m`'s profile at height index `k`.
    pub fn mean_profile(&self, m: usize, k: usize) -> Vec<(f64, f64)> {
        mean_profile(&self.of(m), k)
    }

    /// The model `m` is scored against: its own `model_references` entry or the common
    /// reference, never itself.
    pub fn reference_of(&self, m: usize) -> Option<usize> {
        self.scene
            .compare
            .model_references
            .get(&self.names[m])
            .and_then(|r| self.names.iter().position(|n| n == r))
            .or(self.reference)
            .filter(|&r| r != m)
    }
}

/// The mean over `jobs` (replicas of one model) of their profiles at height index `k`; empty
/// without jobs.
pub fn mean_profile(jobs: &[&JobOutcome], k: usize) -> Vec<(f64, f64)> {
    let Some(first) = jobs.first() else {
        return Vec::new();
    };
    let n = jobs.len() as f64;
    let mut acc = first.profiles[k].1.clone();
    for (i, bin) in acc.iter_mut().enumerate() {
        bin.1 = jobs.iter().map(|o| o.profiles[k].1[i].1).sum::<f64>() / n;
    }
    acc
}

/// Every family's output, concatenated in [`FAMILIES`] order.
pub fn score_all(outcomes: &Outcomes) -> Scored {
    score_families(outcomes, |_| true)
}

/// The output of the families that write any of the scores `wanted` (a fit's objective
/// needs no charts, packing or maps it does not name).
pub fn score_only(outcomes: &Outcomes, wanted: &[&str]) -> Scored {
    score_families(outcomes, |f| f.names().iter().any(|n| wanted.contains(n)))
}

fn score_families(outcomes: &Outcomes, take: impl Fn(&dyn ScoreFamily) -> bool) -> Scored {
    let mut all = Scored::default();
    for family in FAMILIES.into_iter().filter(|f| take(*f)) {
        let mut part = family.score(outcomes);
        all.scores.append(&mut part.scores);
        all.tables.append(&mut part.tables);
        all.charts.append(&mut part.charts);
        all.captions.append(&mut part.captions);
    }
    all
}

#[cfg(test)]
mod tests {
    use super::FAMILIES;
    use crate::scene::SCORE_NAMES;

    #[test]
    fn the_families_name_every_score_and_only_those() {
        let named: std::collections::BTreeSet<&str> = FAMILIES
            .iter()
            .flat_map(|f| f.names().iter().copied())
            .collect();
        let known: std::collections::BTreeSet<&str> = SCORE_NAMES.iter().copied().collect();
        assert_eq!(named, known);
    }
}
