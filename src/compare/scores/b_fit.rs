//! b fitted from each model's mean flow: the profile variances at the heights fitted as
//! `sigma^2 = 2 b z + c`, overall and per height (`b_fit`), over the heights of
//! `[compare] b_fit = { z = [lo, hi] }`. Without it, over the heights below the plug flow:
//! those where the reference's profile (the reference model's replica mean, else the reference
//! data) is still narrow enough that the walls cannot bend its spread, `sigma <= s / 2.5` with
//! `s` the distance from the orifice's centre to the nearer side wall (a Gaussian of that
//! width has 1.2 % of its mass beyond the wall, so `sigma^2 = 2 b z + c` still reads b); where
//! the profile is wider, the flow is turning into plug flow and no kinematic fit means
//! anything. Every profile height when there is no reference.

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::stats::{b_from_variances, mean_ci, profile_variance};
use crate::model::Needs;
use crate::scene::Scene;

/// The b-fit family.
pub struct BFit;

/// A profile narrower than this many standard deviations from the orifice's centre to the
/// nearer wall has not met the walls (1.2 % of a Gaussian lies beyond 2.5 sigma).
const WALL_SIGMAS: f64 = 2.5;

/// The heights b is fitted from, and how they were chosen (for the notes).
struct Window {
    heights: Vec<f64>,
    described: String,
}

/// The profile heights (d) of the b-fit window, in order, and their description.
fn window(o: &Outcomes) -> Window {
    if let Some(w) = &o.scene.compare.b_fit {
        return Window {
            heights: o
                .heights
                .iter()
                .copied()
                .filter(|&h| w.contains(h))
                .collect(),
            described: format!("the heights from {} to {} d", w.z[0], w.z[1]),
        };
    }
    let silo = &o.scene.silo;
    let centre = silo.orifice().center().0;
    let room = centre.min(silo.width() - centre);
    let limit = (room / WALL_SIGMAS).powi(2);
    let variance_at = |k: usize, h: f64| -> Option<f64> {
        match o.reference {
            Some(r) if o.of(r).iter().all(|j| j.profiles.len() > k) => {
                Some(profile_variance(&o.mean_profile(r, k)))
            }
            Some(_) => None,
            None => {
                let like = &o.jobs.first()?.profiles.get(k)?.1;
                o.data?
                    .profile_on(h, like)
                    .map(|p| profile_variance(&p.bins))
            }
        }
    };
    let judged: Vec<(f64, Option<f64>)> = o
        .heights
        .iter()
        .enumerate()
        .map(|(k, &h)| (h, variance_at(k, h)))
        .collect();
    if judged.iter().all(|(_, v)| v.is_none()) {
        return Window {
            heights: o.heights.clone(),
            described: "all heights (no reference to find the plug flow by)".into(),
        };
    }
    let heights: Vec<f64> = judged
        .iter()
        .filter(|(_, v)| v.is_some_and(|v| v <= limit))
        .map(|(h, _)| *h)
        .collect();
    let left = o.heights.len() - heights.len();
    Window {
        heights,
        described: format!(
            "the heights below the plug flow (the reference's sigma <= {:.3} d, {WALL_SIGMAS} sigma from the orifice's centre to the nearer wall; {left} of {} heights left out)",
            limit.sqrt(),
            o.heights.len()
        ),
    }
}

/// The profile heights (d) b is fitted from, in order.
pub fn heights(o: &Outcomes) -> Vec<f64> {
    window(o).heights
}

/// Per replica of model `m`: b overall and per height of `heights` (d).
fn per_replica(o: &Outcomes, m: usize, heights: &[f64]) -> Vec<(f64, Vec<f64>)> {
    o.of(m)
        .iter()
        .map(|j| {
            b_from_variances(
                &j.profiles
                    .iter()
                    .filter(|(h, _)| heights.contains(h))
                    .map(|(h, bins)| (*h, profile_variance(bins)))
                    .collect::<Vec<_>>(),
            )
        })
        .collect()
}

/// The replica mean of model `m`'s overall b (d); NaN with fewer than two fitted heights.
pub fn overall(o: &Outcomes, m: usize) -> f64 {
    let heights = heights(o);
    if heights.len() < 2 {
        return f64::NAN;
    }
    let values: Vec<f64> = per_replica(o, m, &heights).iter().map(|p| p.0).collect();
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
        let Window {
            heights,
            described: over,
        } = window(o);
        for (m, name) in o.names.iter().enumerate() {
            let per_replica = per_replica(o, m, &heights);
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
