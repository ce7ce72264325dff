//! b fitted from each model's mean flow: the profile variances at the heights fitted as
//! `sigma^2 = 2 b z + c`, overall and per height (`b_fit`), over the heights of
//! `[compare] b_fit = { z = [lo, hi] }` (every profile height without it).

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::stats::{b_from_variances, mean_ci, profile_variance};
use crate::model::Needs;
use crate::scene::Scene;

/// The b-fit family.
pub struct BFit;

/// Whether profile height `h` (d) is in the scene's b_fit window.
fn fitted(o: &Outcomes, h: f64) -> bool {
    o.scene.compare.b_fit.as_ref().is_none_or(|w| w.contains(h))
}

/// The profile heights (d) b is fitted from, in order.
pub fn heights(o: &Outcomes) -> Vec<f64> {
    o.heights
        .iter()
        .copied()
        .filter(|&h| fitted(o, h))
        .collect()
}

/// Per replica of model `m`: b overall and per fitted height (d).
pub fn per_replica(o: &Outcomes, m: usize) -> Vec<(f64, Vec<f64>)> {
    o.of(m)
        .iter()
        .map(|j| {
            b_from_variances(
                &j.profiles
                    .iter()
                    .filter(|(h, _)| fitted(o, *h))
                    .map(|(h, bins)| (*h, profile_variance(bins)))
                    .collect::<Vec<_>>(),
            )
        })
        .collect()
}

/// The replica mean of model `m`'s overall b (d); NaN without profile heights.
pub fn overall(o: &Outcomes, m: usize) -> f64 {
    if o.heights.is_empty() {
        return f64::NAN;
    }
    let values: Vec<f64> = per_replica(o, m).iter().map(|p| p.0).collect();
    mean_ci(&values).0
}

impl ScoreFamily for BFit {
    fn needs(&self, scene: &Scene) -> Needs {
        super::mean_flow::MeanFlow.needs(scene)
    }

    fn score(&self, o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        if o.heights.is_empty() {
            return out;
        }
        let over = match &o.scene.compare.b_fit {
            Some(w) => format!("the heights from {} to {} d", w.z[0], w.z[1]),
            None => "all heights".into(),
        };
        let heights = heights(o);
        for (m, name) in o.names.iter().enumerate() {
            let per_replica = per_replica(o, m);
            let all: Vec<f64> = per_replica.iter().map(|p| p.0).collect();
            out.push(
                name,
                "b_fit",
                None,
                &all,
                &format!("d, sigma^2 = 2 b z + c over {over}"),
            );
            for (k, &h) in heights.iter().enumerate() {
                let values: Vec<f64> = per_replica.iter().map(|p| p.1[k]).collect();
                out.push(name, "b_fit", Some(h), &values, "d, (sigma^2(h) - c) / 2h");
            }
        }
        out
    }
}
