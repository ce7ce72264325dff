//! What the reference data itself says: its b fitted from its profiles at the b_fit heights
//! and its b_p from its diffusion curve (over the diffusion fit's drops; weighted by
//! `variance_se` with an interval where the data give it), scored as the model `data`.

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::stats::fit_line;
use crate::model::Needs;
use crate::scene::Scene;

/// The slope of the straight line through `points` weighted by their standard errors `se`
/// (all positive), and the slope's standard error `1 / sqrt(sum w (x - x_w)^2)` with
/// `w = 1 / se^2`, which takes the points as independent (points of one cumulative diffusion
/// curve are correlated, and then the interval is too narrow); NaN where the drops do not
/// spread.
fn weighted_slope(points: &[(f64, f64)], se: &[f64]) -> (f64, f64) {
    let w: Vec<f64> = se.iter().map(|e| 1.0 / (e * e)).collect();
    let total: f64 = w.iter().sum();
    let mx = points.iter().zip(&w).map(|(p, w)| w * p.0).sum::<f64>() / total;
    let my = points.iter().zip(&w).map(|(p, w)| w * p.1).sum::<f64>() / total;
    let sxx: f64 = points
        .iter()
        .zip(&w)
        .map(|(p, w)| w * (p.0 - mx).powi(2))
        .sum();
    let sxy: f64 = points
        .iter()
        .zip(&w)
        .map(|(p, w)| w * (p.0 - mx) * (p.1 - my))
        .sum();
    if sxx > 0.0 {
        (sxy / sxx, (1.0 / sxx).sqrt())
    } else {
        (f64::NAN, f64::NAN)
    }
}

/// The reference-data family.
pub struct ReferenceDataFits;

impl ScoreFamily for ReferenceDataFits {
    fn names(&self) -> &'static [&'static str] {
        &["b_fit", "b_p"]
    }

    fn needs(&self, _scene: &Scene) -> Needs {
        // The data's profiles are read on the models' bins, which the mean-flow family asks for.
        Needs::NONE
    }

    fn score(&self, o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        let Some(d) = o.data else {
            return out;
        };
        let on_bins: Vec<(f64, Vec<(f64, f64)>)> = super::b_fit::heights(o)
            .iter()
            .filter_map(|&h| {
                let k = o.heights.iter().position(|&p| p == h)?;
                let like = &o.jobs.first()?.profiles.get(k)?.1;
                d.profile_on(h, like).map(|p| (h, p.bins))
            })
            .collect();
        if on_bins.len() >= 2 {
            out.push_value(
                "data",
                "b_fit",
                None,
                super::b_fit::of_profiles(o, &on_bins),
                None,
                "d, from the reference data's profiles over the b_fit heights, fitted as the models' are",
            );
        }
        let window = o.scene.compare.diffusion.as_ref();
        let from = window.map_or(1.0, |w| w.fit_from);
        let to = window.and_then(|w| w.fit_to).unwrap_or(f64::INFINITY);
        let kept: Vec<usize> = (0..d.diffusion.len())
            .filter(|&k| (from..=to).contains(&d.diffusion[k].0))
            .collect();
        if kept.len() >= 2 {
            let points: Vec<(f64, f64)> = kept.iter().map(|&k| d.diffusion[k]).collect();
            let errors: Option<Vec<f64>> = d
                .diffusion_se
                .as_ref()
                .map(|se| kept.iter().map(|&k| se[k]).collect());
            let range = if to.is_finite() {
                format!("drops from {from} to {to} d")
            } else {
                format!("drops from {from} d")
            };
            match errors.filter(|e| e.iter().all(|&e| e > 0.0)) {
                Some(e) => {
                    let (slope, slope_se) = weighted_slope(&points, &e);
                    out.push_value(
                        "data",
                        "b_p",
                        None,
                        slope / 2.0,
                        Some(1.96 * slope_se / 2.0),
                        &format!(
                            "d, from the reference data over {range}, weighted by variance_se (interval from those errors, the points taken as independent)"
                        ),
                    );
                }
                None => out.push_value(
                    "data",
                    "b_p",
                    None,
                    fit_line(&points).0 / 2.0,
                    None,
                    &format!("d, from the reference data over {range}"),
                ),
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points (0, 1), (1, 2), (2, 5) with errors 1, 1, 0.5 (weights 1, 1, 4): the weighted
    /// means are x 1.5 and y 3.75, sxx = 2.25 + 0.25 + 1 = 3.5, sxy = 4.125 + 0.875 + 2.5 = 7.5,
    /// so the slope is 15/7 with standard error 1 / sqrt(3.5); drops that do not spread give
    /// no slope and no error (NaN, NaN: not an infinite error).
    #[test]
    fn the_weighted_slope_and_its_error_are_the_closed_forms() {
        let (slope, se) = weighted_slope(&[(0.0, 1.0), (1.0, 2.0), (2.0, 5.0)], &[1.0, 1.0, 0.5]);
        assert!((slope - 15.0 / 7.0).abs() < 1e-12, "{slope}");
        assert!((se - 1.0 / 3.5f64.sqrt()).abs() < 1e-12, "{se}");
        let (flat, flat_se) = weighted_slope(&[(1.0, 1.0), (1.0, 2.0)], &[1.0, 1.0]);
        assert!(flat.is_nan() && flat_se.is_nan(), "{flat} {flat_se}");
    }
}
