//! b fitted from each model's mean flow: the profile variances at the heights fitted as
//! `sigma^2 = 2 b z + c`, overall and per height (`b_fit`).

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::stats::{b_from_variances, mean_ci, profile_variance};
use crate::model::Needs;
use crate::scene::Scene;

/// The b-fit family.
pub struct BFit;

/// Per replica of model `m`: b overall and per height (d).
pub fn per_replica(o: &Outcomes, m: usize) -> Vec<(f64, Vec<f64>)> {
    o.of(m)
        .iter()
        .map(|j| {
            b_from_variances(
                &j.profiles
                    .iter()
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
        for (m, name) in o.names.iter().enumerate() {
            let per_replica = per_replica(o, m);
            let all: Vec<f64> = per_replica.iter().map(|p| p.0).collect();
            out.push(
                name,
                "b_fit",
                None,
                &all,
                "d, sigma^2 = 2 b z + c over all heights",
            );
            for (k, &h) in o.heights.iter().enumerate() {
                let values: Vec<f64> = per_replica.iter().map(|p| p.1[k]).collect();
                out.push(name, "b_fit", Some(h), &values, "d, (sigma^2(h) - c) / 2h");
            }
        }
        out
    }
}
