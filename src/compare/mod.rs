//! `siloflow compare`: every model of a scene on its one silo, run to the same drained volume
//! with only the probes the requested scores need, scored against a reference (another model,
//! literature values, or measured/DEM data) and written up as CSV series, SVG charts and a
//! Markdown report.
//!
//! The pipeline: [`jobs`] runs the (model, replica) jobs in parallel (rayon), each from its own
//! stream (`rng::stream(seed, model, replica)`), gathered in job order so the output is
//! identical, bit for bit, whatever the number of threads; [`scores`] turns their outcomes
//! into scores, tables and charts, one family per file; [`report`] writes the Markdown.
//! [`compare`] runs both halves in one process; [`shard`] runs the jobs as N independent
//! shards (`compare --shard K/N`, for a cluster) and merges their outcomes into the same
//! scoring ([`from_outcomes`]), so the files written are the same either way.

pub mod bands;
pub mod jobs;
pub mod reference;
pub mod reference_noise;
pub mod report;
pub mod scores;
pub mod shard;
pub mod stats;
pub mod timing;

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
use crate::report::number;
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
    /// Figure captions: chart file name and caption text.
    pub captions: Vec<(String, String)>,
    /// The Markdown report.
    pub report: String,
    /// The same report as one self-contained HTML page (figures inline, no network).
    pub html: String,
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

    /// Every band of the scene checked against the scores, in the scene's order.
    pub fn band_checks(&self, scene: &Scene) -> Vec<BandCheck> {
        scene
            .compare
            .bands
            .iter()
            .map(|b| {
                let value = self
                    .get(&b.model, &b.score, b.height)
                    .map(|s| s.value)
                    .filter(|v| v.is_finite());
                let held = value
                    .is_some_and(|v| b.min.is_none_or(|m| v >= m) && b.max.is_none_or(|m| v <= m));
                BandCheck {
                    model: b.model.clone(),
                    score: b.score.clone(),
                    height: b.height,
                    min: b.min,
                    max: b.max,
                    value,
                    held,
                }
            })
            .collect()
    }

    /// Bands of the scene that the scores break, one plain sentence each.
    pub fn band_violations(&self, scene: &Scene) -> Vec<String> {
        self.band_checks(scene)
            .iter()
            .filter(|b| !b.held)
            .map(BandCheck::describe)
            .collect()
    }
}

/// One band of a scene (`[[compare.band]]`) checked against the comparison's score.
#[derive(Debug, Clone, PartialEq)]
pub struct BandCheck {
    /// Model name.
    pub model: String,
    /// Score name.
    pub score: String,
    /// Height (d) for per-height scores.
    pub height: Option<f64>,
    /// Lowest value allowed, in the score's unit.
    pub min: Option<f64>,
    /// Highest value allowed, in the score's unit.
    pub max: Option<f64>,
    /// The score's value; none when it was not scored or is not a number.
    pub value: Option<f64>,
    /// Whether the value lies within the bounds.
    pub held: bool,
}

impl BandCheck {
    /// The bounds in words: "from 0.7 to 1.05", "at most 0.3", "at least 0.99".
    pub fn bounds(&self) -> String {
        let n = number::plain;
        match (self.min, self.max) {
            (Some(lo), Some(hi)) => format!("from {} to {}", n(lo), n(hi)),
            (Some(lo), None) => format!("at least {}", n(lo)),
            (None, Some(hi)) => format!("at most {}", n(hi)),
            (None, None) => "any value".into(),
        }
    }

    /// The value in words: four significant digits, or "not scored".
    pub fn value_text(&self) -> String {
        self.value
            .map_or("not scored".into(), |v| number::sig(v, 4))
    }

    /// One sentence: "void mean_flow_l2 at z = 20 d is 0.8156, outside from 0.7 to 1.05".
    pub fn describe(&self) -> String {
        let at = self.height.map_or(String::new(), |h| {
            format!(" at z = {} d", number::sig(h, 4))
        });
        match self.value {
            Some(v) => format!(
                "{} {}{at} is {}, {} the band {}",
                self.model,
                self.score,
                number::sig(v, 4),
                if self.held { "inside" } else { "outside" },
                self.bounds()
            ),
            None => format!(
                "{} {}{at} was not scored (no value), so the band {} cannot hold",
                self.model,
                self.score,
                self.bounds()
            ),
        }
    }
}

/// Runs the comparison of `scene` with `seed` on `threads` threads (0: all cores; never more
/// than there are jobs), reporting progress in `progress` (`true`: bars, `false`: nothing).
/// It is [`jobs::run_all`] followed by [`from_outcomes`], the two halves `compare --shard`
/// and `merge` run apart (see [`shard`]).
pub fn compare(
    scene: &Scene,
    seed: u64,
    threads: usize,
    progress: impl Into<driver::ProgressMode>,
) -> Result<Comparison> {
    // Bad reference data is refused before hours of jobs, not after.
    let data = reference_data(scene)?;
    let outcomes = jobs::run_all(scene, seed, threads, progress.into(), scores::needs(scene))?;
    // The scores' own parallel parts (the b fits) on the same number of threads.
    Ok(jobs::pool(threads)?.install(|| from_outcomes(scene, outcomes, data.as_ref())))
}

/// The scene's reference data (`compare.reference_data`), loaded and checked to be used;
/// none when the scene names none.
pub fn reference_data(scene: &Scene) -> Result<Option<ReferenceData>> {
    let Some(dir) = &scene.reference_dir else {
        return Ok(None);
    };
    let data = ReferenceData::load(dir).map_err(|e| scene.attribute(e))?;
    check_reference(scene, dir, &data).map_err(|e| scene.attribute(e))?;
    Ok(Some(data))
}

/// Scores, tables, charts and report from the jobs' outcomes, given in the order of
/// [`jobs::job_list`] (every job once): what `compare` and `merge` share.
pub fn from_outcomes(
    scene: &Scene,
    outcomes: Vec<jobs::JobOutcome>,
    data: Option<&ReferenceData>,
) -> Comparison {
    let scored = scores::score_all(&scores::Outcomes::new(scene, &outcomes, data));
    let mut tables = scored.tables;
    tables.insert(0, score_table(&scored.scores));
    let mut comparison = Comparison {
        scores: scored.scores,
        tables,
        charts: scored.charts,
        captions: scored.captions,
        report: String::new(),
        html: String::new(),
        runs: outcomes
            .into_iter()
            .map(|o| (o.model, o.replica, o.run))
            .collect(),
    };
    let document = report::document(scene, &comparison);
    comparison.report = document.markdown();
    comparison.html = document.html(&comparison.charts);
    comparison
}

/// Reference data that would be silently unused is bad input: no rows at all, or profiles
/// that reach none of the velocity-profile heights (matched within 1e-6 d, or between two of
/// the data's heights).
fn check_reference(scene: &Scene, dir: &Path, data: &ReferenceData) -> Result<()> {
    let field = format!("compare.reference_data ({})", dir.display());
    if data.profiles.is_empty() && data.diffusion.is_empty() {
        return Err(Error::Invalid(crate::InvalidField::new(
            field,
            "holds no data: give profiles.csv (height,x,v) or diffusion.csv (drop,variance) rows",
        )));
    }
    // Data beside the silo would put no flux on any model's bins: unused, so refused.
    let width = scene.silo.width();
    for p in &data.profiles {
        let inside = p
            .points
            .iter()
            .filter(|q| (0.0..=width).contains(&q.0))
            .count();
        if inside == 0 {
            let (lo, hi) = (p.points[0].0, p.points[p.points.len() - 1].0);
            return Err(Error::Invalid(crate::InvalidField::new(
                field,
                format!(
                    "its profile at height {} d lies at x = {lo} to {hi} d, outside the silo (x = 0 to {width} d): x is measured from the silo's left wall",
                    p.height
                ),
            )));
        }
    }
    let (heights, _) = jobs::heights(scene);
    let matched = heights.iter().any(|&h| data.match_height(h).is_some());
    if !data.profiles.is_empty() && !matched {
        let given: Vec<String> = data.profiles.iter().map(|p| p.height.to_string()).collect();
        return Err(Error::Invalid(crate::InvalidField::new(
            field,
            format!(
                "its profile heights ({} d) reach no velocity-profile height of the scene ({} d): none matches and none lies between two of them, so it would be unused",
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
    files.push(("report.html".into(), c.html.clone()));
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
        names.extend(crate::report::png::write_all(dir, &c.charts)?);
        let path = dir.join("manifest.toml");
        std::fs::write(&path, driver::manifest(scene, seed, &runs, &names))
            .map_err(|e| Error::io(&path, e))
    })
}
