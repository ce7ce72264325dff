//! Residence times: per model, release height and radius bin, the distribution of the drained
//! volume until a released particle leaves (all replicas pooled): how many were released, how
//! many left within the run, and the quartiles, as `residence.csv` and one chart panel per
//! release height; and against a reference (the reactor's DEM), `residence_l2` per release
//! height: the relative L2 distance of each replica's median residence by radius bin from the
//! reference's (pooled), with the replicas' interval.
//!
//! A particle model's particles still inside at the end of its run are censored: they leave
//! after more than the run drained, which is all that is known of them. A quartile is given
//! only where it falls among the particles that left (else it is blank, "beyond the run").
//! The CKM follows its streamlines to the floor, so its residences are never censored.

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::jobs::JobOutcome;
use crate::model::Needs;
use crate::probe::Table;
use crate::report::number;
use crate::report::svg::{Chart, STYLES, Series, stacked};
use crate::scene::Scene;

/// The residence family.
pub struct ResidenceTimes;

impl ScoreFamily for ResidenceTimes {
    fn names(&self) -> &'static [&'static str] {
        &["residence_l2"]
    }

    fn needs(&self, scene: &Scene) -> Needs {
        if scene.compare.residence.is_some() {
            Needs::TRACERS | Needs::MAP
        } else {
            Needs::NONE
        }
    }

    fn score(&self, o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        let Some(spec) = &o.scene.compare.residence else {
            return out;
        };
        let mut table = Table::new(
            "residence",
            &[
                "model",
                "release [d]",
                "radius from [d]",
                "radius to [d]",
                "released",
                "left",
                "q25 [V_p]",
                "median [V_p]",
                "q75 [V_p]",
            ],
        );
        let released_at = |jobs: &[&JobOutcome], h: f64| -> Vec<(f64, f64)> {
            jobs.iter()
                .flat_map(|j| j.residence.iter())
                .filter(|r| r.0 == h)
                .map(|r| (r.1, r.2))
                .collect()
        };
        for (m, name) in o.names.iter().enumerate() {
            let Some(r) = o.reference_of(m) else {
                continue;
            };
            for &h in &spec.heights {
                let reference = released_at(&o.of(r), h);
                let values: Vec<f64> = o
                    .of(m)
                    .iter()
                    .map(|&j| {
                        let replica = released_at(&[j], h);
                        median_distance(&reference, &replica, spec.radius_bin, o.scene.drained)
                    })
                    .collect();
                if values.is_empty() || reference.is_empty() {
                    continue;
                }
                out.push(
                    name,
                    "residence_l2",
                    Some(h),
                    &values,
                    &format!(
                        "relative L2 of the median residence by {} d radius bin from {}'s, over the bins where {} has a median; a median beyond the model's run counts as the run's {} V_p (then a lower bound)",
                        number::short(spec.radius_bin),
                        o.names[r],
                        o.names[r],
                        number::short(o.scene.drained)
                    ),
                );
            }
        }
        let mut panels = Vec::new();
        for &h in &spec.heights {
            let mut series = Vec::new();
            for m in 0..o.names.len() {
                let values: Vec<(f64, f64)> = o
                    .of(m)
                    .iter()
                    .flat_map(|j| j.residence.iter())
                    .filter(|r| r.0 == h)
                    .map(|r| (r.1, r.2))
                    .collect();
                if values.is_empty() {
                    continue;
                }
                let (mut medians, mut quartiles) = (Vec::new(), Vec::new());
                for bin in radius_bins(&values, spec.radius_bin) {
                    let q = bin.quartiles;
                    let cell = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
                    table.rows.push(vec![
                        o.names[m].clone(),
                        h.to_string(),
                        bin.from.to_string(),
                        bin.to.to_string(),
                        bin.released.to_string(),
                        bin.left.to_string(),
                        cell(q[0]),
                        cell(q[1]),
                        cell(q[2]),
                    ]);
                    if let Some(v) = q[1] {
                        medians.push((bin.centre, v));
                    }
                    quartiles.extend([q[0], q[2]].into_iter().flatten().map(|v| (bin.centre, v)));
                }
                let style = STYLES[m % STYLES.len()];
                series.push(Series {
                    label: format!("{} median", o.names[m]),
                    points: medians,
                    style,
                    markers_only: false,
                });
                series.push(Series {
                    label: format!("{} quartiles", o.names[m]),
                    points: quartiles,
                    style,
                    markers_only: true,
                });
            }
            series.retain(|s| !s.points.is_empty());
            panels.push(Chart {
                title: format!("released at z = {} d", number::short(h)),
                x_label: "radius |x - x_h| [d]".into(),
                y_label: "drained until it leaves [V_p]".into(),
                series,
                log_x: false,
                // The CKM's stagnant corners hold particles for decades longer.
                log_y: true,
                scatter: false,
            });
        }
        out.charts.push((
            "residence.svg".into(),
            stacked(
                "Residence: drained volume until a released particle leaves",
                &panels,
            ),
        ));
        out.captions.push((
            "residence.svg".into(),
            format!(
                "Residence times, one panel per release height: the median (line) and the quartiles (markers) of the drained volume until a particle released in a {} d layer about that height leaves, in radius bins of {} d from the orifice's centre, all replicas pooled, on a logarithmic axis (each labelled decade is ten times the one below). A particle model's run drains {} particle volumes, so a particle still inside at the end is only known to stay longer: a quartile beyond the run is not drawn (it is blank in `residence.csv`, which counts the released and those that left). The CKM follows its streamlines to the floor, so its times are never cut off; in plug flow a particle at height z leaves after z times the bulk particles per unit height.",
                number::short(spec.layer),
                number::short(spec.radius_bin),
                number::short(o.scene.drained)
            ),
        ));
        out.tables.push(table);
        out
    }
}

/// The relative L2 distance `sqrt(sum (m - r)^2 / sum r^2)` of the median residences `m` of
/// `model`'s releases (radius in d, drained volume at exit in V_p, NaN still inside) from the
/// reference's `r`, by radius bins `width` (d) wide, over the bins where the reference has a
/// median; a model's median beyond its run counts as `run_drained` (V_p), which the true
/// median exceeds, so the distance is then a lower bound. NaN without a common bin.
pub fn median_distance(
    reference: &[(f64, f64)],
    model: &[(f64, f64)],
    width: f64,
    run_drained: f64,
) -> f64 {
    let model_bins = radius_bins(model, width);
    let (mut num, mut den) = (0.0, 0.0);
    for bin in radius_bins(reference, width) {
        let Some(r) = bin.quartiles[1] else {
            continue;
        };
        let Some(own) = model_bins.iter().find(|b| b.from == bin.from) else {
            continue;
        };
        let m = own.quartiles[1].unwrap_or(run_drained);
        num += (m - r) * (m - r);
        den += r * r;
    }
    if den > 0.0 {
        (num / den).sqrt()
    } else {
        f64::NAN
    }
}

/// One radius bin of a release's residence times.
#[derive(Debug, Clone, PartialEq)]
pub struct RadiusBin {
    /// Inner radius (d).
    pub from: f64,
    /// Outer radius (d), excluded.
    pub to: f64,
    /// Where the bin is drawn: its middle (d).
    pub centre: f64,
    /// Particles released in the bin.
    pub released: usize,
    /// Of those, the ones that left within the run.
    pub left: usize,
    /// The quartiles of the drained volume until they left ([`quartiles_of`]).
    pub quartiles: [Option<f64>; 3],
}

/// `values` (release radius in d, drained volume until leaving, NaN if still inside) in bins
/// `width` (d) wide from the orifice's centre out to the largest radius; bins that released
/// nothing are left out.
pub fn radius_bins(values: &[(f64, f64)], width: f64) -> Vec<RadiusBin> {
    let bins = (values.iter().map(|v| v.0).fold(0.0, f64::max) / width).floor() as usize + 1;
    (0..bins)
        .filter_map(|b| {
            let (from, to) = (b as f64 * width, (b + 1) as f64 * width);
            let inside: Vec<f64> = values
                .iter()
                .filter(|v| (from..to).contains(&v.0))
                .map(|v| v.1)
                .collect();
            (!inside.is_empty()).then(|| RadiusBin {
                from,
                to,
                centre: 0.5 * (from + to),
                released: inside.len(),
                left: inside.iter().filter(|v| v.is_finite()).count(),
                quartiles: quartiles_of(&inside),
            })
        })
        .collect()
}

/// The 25 %, 50 % and 75 % quantiles (linear between order statistics) of `values`, where NaN
/// stands for "more than any value seen" (censored): a quantile that would need a censored
/// value is none.
pub fn quartiles_of(values: &[f64]) -> [Option<f64>; 3] {
    let mut sorted: Vec<f64> = values.to_vec();
    // NaN sorts last with total_cmp: the censored are beyond every value that left.
    sorted.sort_by(|a, b| match (a.is_nan(), b.is_nan()) {
        (true, true) => std::cmp::Ordering::Equal,
        (true, false) => std::cmp::Ordering::Greater,
        (false, true) => std::cmp::Ordering::Less,
        _ => a.total_cmp(b),
    });
    [0.25, 0.5, 0.75].map(|q| {
        let at = (sorted.len() - 1) as f64 * q;
        let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
        let (a, b) = (sorted[lo], sorted[hi]);
        (a.is_finite() && b.is_finite()).then_some(a + (b - a) * (at - lo as f64))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_distance_is_zero_for_the_same_times_and_exact_for_known_ones() {
        // Bins of 2 d: medians 200 and 500 V_p in the reference.
        let reference = [
            (0.5, 100.0),
            (1.0, 200.0),
            (1.5, 300.0),
            (2.5, 400.0),
            (3.0, 500.0),
            (3.5, 600.0),
        ];
        let norm = (200.0f64.powi(2) + 500.0f64.powi(2)).sqrt();
        assert_eq!(median_distance(&reference, &reference, 2.0, 800.0), 0.0);
        // The inner median 300 instead of 200: 100 / sqrt(200^2 + 500^2).
        let later = [(0.5, 300.0), (1.0, 300.0), (3.0, 500.0)];
        let d = median_distance(&reference, &later, 2.0, 800.0);
        assert!((d - 100.0 / norm).abs() < 1e-12, "{d}");
        // An outer bin still inside at the end counts as the run's 800 V_p.
        let stuck = [(1.0, 200.0), (3.0, f64::NAN)];
        let d = median_distance(&reference, &stuck, 2.0, 800.0);
        assert!((d - 300.0 / norm).abs() < 1e-12, "{d}");
        // A reference bin beyond its own run is left out; so is one the model released
        // nothing in; with no bin in common the distance is none.
        let censored = [(1.0, 200.0), (3.0, f64::NAN)];
        let d = median_distance(&censored, &[(1.0, 250.0), (3.0, 9.0)], 2.0, 800.0);
        assert!((d - 0.25).abs() < 1e-12, "{d}");
        assert_eq!(
            median_distance(&reference, &[(1.0, 200.0)], 2.0, 800.0),
            0.0
        );
        assert!(median_distance(&censored, &[(3.0, 1.0)], 2.0, 800.0).is_nan());
    }
}
