//! What the reference data itself says: its b fitted from its profiles at the profile heights
//! and its b_p from its diffusion curve, scored as the model `data`.

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::stats::{b_from_variances, fit_line, profile_variance};
use crate::model::Needs;
use crate::scene::Scene;

/// The reference-data family.
pub struct ReferenceDataFits;

impl ScoreFamily for ReferenceDataFits {
    fn needs(&self, _scene: &Scene) -> Needs {
        // The data's profiles are read on the models' bins, which the mean-flow family asks for.
        Needs::NONE
    }

    fn score(&self, o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        let Some(d) = o.data else {
            return out;
        };
        let variances: Vec<(f64, f64)> = super::b_fit::heights(o)
            .iter()
            .filter_map(|&h| {
                let like: Vec<(f64, f64)> = o
                    .jobs
                    .first()?
                    .profiles
                    .iter()
                    .find(|p| p.0 == h)?
                    .1
                    .clone();
                d.profile_on(h, &like).map(|p| (h, profile_variance(&p)))
            })
            .collect();
        if variances.len() >= 2 {
            out.push_value(
                "data",
                "b_fit",
                None,
                b_from_variances(&variances).0,
                None,
                "d, from the reference data's profiles over the b_fit heights",
            );
        }
        let from = o
            .scene
            .compare
            .diffusion
            .as_ref()
            .map_or(1.0, |w| w.fit_from);
        let fit: Vec<(f64, f64)> = d
            .diffusion
            .iter()
            .copied()
            .filter(|p| p.0 >= from)
            .collect();
        if fit.len() >= 2 {
            out.push_value(
                "data",
                "b_p",
                None,
                fit_line(&fit).0 / 2.0,
                None,
                &format!("d, from the reference data, fit from a drop of {from} d"),
            );
        }
        out
    }
}
