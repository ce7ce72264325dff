//! Bands from several seeds: a shipped scene's bands are checked by a test at one seed, so each
//! must hold at all but a stated fraction of seeds. [`derive`] runs the comparison at several
//! seeds and gives, per band, the values, their mean and spread, and the interval a new seed's
//! value falls outside of with probability `false_failure` (the Student-t prediction interval
//! `mean +- t(n - 1, 1 - p / 2) sd sqrt(1 + 1 / n)`, which allows for the spread itself being
//! estimated from few seeds; scores are near normal across seeds, being means over replicas).

use super::compare;
use super::stats::mean_ci;
use crate::error::Result;
use crate::scene::{BandSpec, Scene};
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::fmt::Write as _;

/// One band's values over the seeds and the interval they support.
#[derive(Debug, Clone)]
pub struct BandSeeds {
    /// The band as the scene states it.
    pub band: BandSpec,
    /// The score at each seed (in the score's unit).
    pub values: Vec<f64>,
    /// Their mean.
    pub mean: f64,
    /// Their sample standard deviation.
    pub sd: f64,
    /// The prediction interval at the false-failure rate asked for.
    pub interval: (f64, f64),
}

/// Runs `scene` at every seed of `seeds` and derives each band's prediction interval at
/// two-sided false-failure rate `false_failure` (1e-6: one seed in a million).
pub fn derive(
    scene: &Scene,
    seeds: &[u64],
    threads: usize,
    false_failure: f64,
) -> Result<Vec<BandSeeds>> {
    let mut values = vec![Vec::new(); scene.compare.bands.len()];
    for &seed in seeds {
        let c = compare(scene, seed, threads, false)?;
        for (b, v) in scene.compare.bands.iter().zip(&mut values) {
            v.push(
                c.get(&b.model, &b.score, b.height)
                    .map_or(f64::NAN, |s| s.value),
            );
        }
    }
    let n = seeds.len() as f64;
    let t = StudentsT::new(0.0, 1.0, n - 1.0)
        .expect("two or more seeds")
        .inverse_cdf(1.0 - false_failure / 2.0);
    Ok(scene
        .compare
        .bands
        .iter()
        .zip(values)
        .map(|(band, values)| {
            let (mean, _) = mean_ci(&values);
            let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let half = t * sd * (1.0 + 1.0 / n).sqrt();
            BandSeeds {
                band: band.clone(),
                values,
                mean,
                sd,
                interval: (mean - half, mean + half),
            }
        })
        .collect())
}

/// A plain-text table of [`derive`]'s result.
pub fn table(rows: &[BandSeeds], false_failure: f64) -> String {
    let mut text = String::new();
    let _ = writeln!(
        text,
        "{:<8} {:<24} {:>6} {:>10} {:>10} {:>24} {:>22}",
        "model",
        "score",
        "height",
        "mean",
        "sd",
        format!("interval ({false_failure:e})"),
        "band now"
    );
    for r in rows {
        let bound = |b: Option<f64>| b.map_or("-".to_string(), |v| format!("{v}"));
        let _ = writeln!(
            text,
            "{:<8} {:<24} {:>6} {:>10.4e} {:>10.3e} {:>11.4e},{:>11.4e} {:>10},{:>10}  values {:?}",
            r.band.model,
            r.band.score,
            r.band.height.map_or("-".to_string(), |h| h.to_string()),
            r.mean,
            r.sd,
            r.interval.0,
            r.interval.1,
            bound(r.band.min),
            bound(r.band.max),
            r.values
        );
    }
    text
}
