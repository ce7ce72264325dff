//! `siloflow compare`: every model of a scene on its one silo, run to the same drained volume
//! with only the probes the requested scores need, scored against a reference (another model,
//! literature values, or measured/DEM data) and written up as CSV series, SVG charts and a
//! Markdown report.
//!
//! The pipeline: [`jobs`] runs the (model, replica) jobs in parallel (rayon), each from its own
//! stream (`rng::stream(seed, model, replica)`), gathered in job order so the output is
//! identical, bit for bit, whatever the number of threads; [`scores`] turns their outcomes
//! into scores, tables and charts, one family per file; [`report`] writes the Markdown.

pub mod jobs;
pub mod reference;
pub mod report;
pub mod scores;
pub mod stats;

pub use jobs::DIFFUSION_SNAPSHOTS;
pub use reference::ReferenceData;
pub use scores::diffusion::diffusion;
pub use scores::literature::LITERATURE;
pub use scores::mixing::interfaces;
pub use scores::packing::PACKING_LITERATURE;
pub use stats::{b_from_variances, fit_line, mean_ci, profile_distance, profile_variance};

use crate::driver::{self, ModelRun};
use crate::error::{Error, Result};
use crate::probe::Table;
use crate::scene::Scene;
use std::path::{Path, PathBuf};

/// One score of one model.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    /// Model name (or `data`, `literature`).
    pub model: String,
    /// Score name.
    pub score: String,
    /// Height (d) for per-height scores.
    pub height: Option<f64>,
    /// Value; NaN when the model does not predict it.
    pub value: f64,
    /// Half-width of the 95 % confidence interval over replicas, when there are 2 or more and
    /// the interval is symmetric.
    pub ci95: Option<f64>,
    /// The 95 % confidence interval `(low, high)`, symmetric or not (distances are clipped at
    /// zero), when one can be given.
    pub interval: Option<(f64, f64)>,
    /// Unit, fit window, source, or "not predicted".
    pub note: String,
}

/// Everything a comparison produced.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// Scores.
    pub scores: Vec<Score>,
    /// Series behind every chart, as CSV tables.
    pub tables: Vec<Table>,
    /// Charts: file name and SVG text.
    pub charts: Vec<(String, String)>,
    /// The Markdown report.
    pub report: String,
    /// Per job: model index, replica, run summary.
    pub runs: Vec<(usize, usize, ModelRun)>,
}

impl Comparison {
    /// The value of `score` for `model` (at `height`), if scored.
    pub fn get(&self, model: &str, score: &str, height: Option<f64>) -> Option<&Score> {
        self.scores.iter().find(|s| {
            s.model == model
                && s.score == score
                && match (s.height, height) {
                    (Some(a), Some(b)) => (a - b).abs() < 1e-9,
                    (None, None) => true,
                    _ => false,
                }
        })
    }

    /// Bands of the scene that the scores break, one message each.
    pub fn band_violations(&self, scene: &Scene) -> Vec<String> {
        scene
            .compare
            .bands
            .iter()
            .filter_map(|b| {
                let found = self.get(&b.model, &b.score, b.height);
                let value = found.map_or(f64::NAN, |s| s.value);
                let ok = value.is_finite()
                    && b.min.is_none_or(|m| value >= m)
                    && b.max.is_none_or(|m| value <= m);
                (!ok).then(|| {
                    format!(
                        "{} {} at {:?}: {value} outside [{:?}, {:?}]",
                        b.model, b.score, b.height, b.min, b.max
                    )
                })
            })
            .collect()
    }
}

/// Runs the comparison of `scene` with `seed` on `threads` threads (0: all cores; never more
/// than there are jobs), reporting progress in `progress` (`true`: bars, `false`: nothing).
pub fn compare(
    scene: &Scene,
    seed: u64,
    threads: usize,
    progress: impl Into<driver::ProgressMode>,
) -> Result<Comparison> {
    let progress = progress.into();
    let data = match &scene.reference_dir {
        Some(dir) => {
            let data = ReferenceData::load(dir).map_err(|e| scene.attribute(e))?;
            check_reference(scene, dir, &data).map_err(|e| scene.attribute(e))?;
            Some(data)
        }
        None => None,
    };
    let outcomes = jobs::run_all(scene, seed, threads, progress, scores::needs(scene))?;
    let scored = scores::score_all(&scores::Outcomes::new(scene, &outcomes, data.as_ref()));
    let mut tables = scored.tables;
    tables.insert(0, score_table(&scored.scores));
    let mut comparison = Comparison {
        scores: scored.scores,
        tables,
        charts: scored.charts,
        report: String::new(),
        runs: outcomes
            .into_iter()
            .map(|o| (o.model, o.replica, o.run))
            .collect(),
    };
    comparison.report = report::report(scene, &comparison);
    Ok(comparison)
}

/// Reference data that would be silently unused is bad input: no rows at all, or profiles
/// at none of the velocity-profile heights (within 1e-9 d) and no diffusion curve.
fn check_reference(scene: &Scene, dir: &Path, data: &ReferenceData) -> Result<()> {
    let field = format!("compare.reference_data ({})", dir.display());
    if data.profiles.is_empty() && data.diffusion.is_empty() {
        return Err(Error::Invalid(crate::InvalidField::new(
            field,
            "holds no data: give profiles.csv (height,x,v) or diffusion.csv (drop,variance) rows",
        )));
    }
    let (heights, _) = jobs::heights(scene);
    let matched = data
        .profiles
        .iter()
        .any(|(h, _)| heights.iter().any(|p| (p - h).abs() < 1e-9));
    if !data.profiles.is_empty() && !matched {
        let given: Vec<String> = data.profiles.iter().map(|(h, _)| h.to_string()).collect();
        return Err(Error::Invalid(crate::InvalidField::new(
            field,
            format!(
                "its profile heights ({} d) match no velocity-profile height of the scene ({} d), so it would be unused",
                given.join(", "),
                heights
                    .iter()
                    .map(|h| h.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )));
    }
    Ok(())
}

/// The scores as the `scores.csv` table.
fn score_table(scores: &[Score]) -> Table {
    let mut table = Table::new(
        "scores",
        &[
            "model",
            "score",
            "height [d]",
            "value",
            "ci95",
            "ci95_low",
            "ci95_high",
            "note",
        ],
    );
    for s in scores {
        let (low, high) = s.interval.map_or((String::new(), String::new()), |(l, h)| {
            (l.to_string(), h.to_string())
        });
        table.rows.push(vec![
            s.model.clone(),
            s.score.clone(),
            s.height.map_or(String::new(), |h| h.to_string()),
            s.value.to_string(),
            s.ci95.map_or(String::new(), |c| c.to_string()),
            low,
            high,
            s.note.clone(),
        ]);
    }
    table
}

/// Writes scores, series, charts and report to `base/<scene name>/compare/`, atomically.
pub fn write(scene: &Scene, seed: u64, c: &Comparison, base: &Path) -> Result<PathBuf> {
    let runs: Vec<ModelRun> = c.runs.iter().map(|(_, _, r)| r.clone()).collect();
    let mut files: Vec<(String, String)> = c.charts.clone();
    files.push(("report.md".into(), c.report.clone()));
    driver::write_directory(scene, base, "compare", |dir| {
        let mut names = Vec::new();
        for t in &c.tables {
            let file = format!("{}.csv", t.name);
            driver::write_csv(&dir.join(&file), t)?;
            names.push(file);
        }
        for (file, text) in &files {
            let path = dir.join(file);
            std::fs::write(&path, text).map_err(|e| Error::io(&path, e))?;
            names.push(file.clone());
        }
        let renderer = crate::report::png::Renderer::new();
        for (file, svg) in &c.charts {
            let png = file.replace(".svg", ".png");
            let path = dir.join(&png);
            let bytes = renderer
                .render(svg)
                .map_err(|e| Error::io(&path, std::io::Error::other(e)))?;
            std::fs::write(&path, bytes).map_err(|e| Error::io(&path, e))?;
            names.push(png);
        }
        let path = dir.join("manifest.toml");
        std::fs::write(&path, driver::manifest(scene, seed, &runs, &names))
            .map_err(|e| Error::io(&path, e))
    })
}
