//! b fitted from each model's mean flow (`b_fit`, overall and per height): the b whose
//! kinematic profiles for the scene's silo (its walls, the orifice as the source: the CKM the
//! comparison would run; exact in a box and a cylinder, finite volumes on the walls' mapped
//! grid in a hopper or funnel) are nearest the model's flux-normalised profiles in least squares,
//! summed over the fitted heights' bins (per height: that height's bins alone), so that a CKM
//! run at b reports b. A disc orifice has no exact solution; there b comes from the profile
//! variances fitted as `sigma^2 = 2 b z + c` (biased where the walls bend the spread). The
//! heights are those of `[compare] b_fit = { z = [lo, hi] }`. Without it, over the heights below the plug flow:
//! those where the reference's profile (the reference model's replica mean, else the reference
//! data) is still narrow enough that the walls cannot bend its spread, `sigma <= s / 2.5` with
//! `s` the distance from the orifice's centre to the nearer side wall (a Gaussian of that
//! width has 1.2 % of its mass beyond the wall, so `sigma^2 = 2 b z + c` still reads b); where
//! the profile is wider, the flow is turning into plug flow and no kinematic fit means
//! anything. Every profile height when there is no reference.

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::stats::{b_from_variances, mean_ci, profile_variance};
use crate::model::Needs;
use crate::models::ckm::kinematic_field;
use crate::probe::profile::VelocityProfile;
use crate::scene::Scene;
use rayon::prelude::*;

/// The b-fit family.
pub struct BFit;

/// A profile narrower than this many standard deviations from the orifice's centre to the
/// nearer wall has not met the walls (0.6 % of a Gaussian lies beyond 2.5 sigma on one side).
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

/// The exact kinematic profiles b is fitted against: the scene's silo with the orifice as the
/// source, averaged over the velocity probe's bins as the probe averages a CKM's field.
struct Kinematic<'a> {
    o: &'a Outcomes<'a>,
    probe: VelocityProfile,
}

/// Points of the log-spaced scan that brackets the least-squares minimum over `[B_MIN,
/// b_max]`, and golden-section steps after it (each shrinks the bracket, two scan intervals,
/// by 0.618: 60 steps take it to 3e-13 of itself).
const SCAN: usize = 32;
const GOLDEN_STEPS: usize = 60;

impl<'a> Kinematic<'a> {
    /// `None` where the silo has no exact solution (a disc orifice).
    fn new(o: &'a Outcomes<'a>) -> Option<Self> {
        let silo = &o.scene.silo;
        let (heights, bin) = crate::compare::jobs::heights(o.scene);
        kinematic_field(silo, 1.0, &heights)?;
        // A slot's flow does not vary through the thickness: averaging through it (as the
        // probe does for any field) would only repeat the same values, at many times the cost.
        let thickness = match silo.orifice() {
            crate::silo::Orifice::Slot { .. } => None,
            _ => silo.thickness(),
        };
        Some(Self {
            o,
            probe: VelocityProfile::new(heights, silo.width(), thickness, bin),
        })
    }

    /// The exact profile at height `h` (d) for `b` (d), flux-normalised on the probe's bins.
    fn profile(&self, b: f64, h: f64) -> Vec<f64> {
        let field = kinematic_field(&self.o.scene.silo, b, &[h]).expect("checked in new");
        let bins = self.probe.field_bins(field.as_ref(), h);
        let width = self.o.scene.silo.width() / bins.len() as f64;
        let flux: f64 = bins.iter().map(|v| v[0]).sum::<f64>() * width;
        bins.iter().map(|v| v[0] / flux).collect()
    }

    /// The b (d) minimising the summed squared difference between `profiles` (height in d,
    /// flux-normalised bins) and the exact profiles: a log-spaced scan, then golden sections
    /// about its best point.
    fn fit(&self, profiles: &[(f64, &[(f64, f64)])]) -> f64 {
        if profiles.is_empty() {
            return f64::NAN;
        }
        // Each height's squared residual relative to its exact profile's squared norm, as
        // mean_flow_l2 weighs them: profiles scale as 1 / sigma, so unweighted sums would let
        // the lowest, least kinematic height decide b.
        let cost = |ln_b: f64| -> f64 {
            profiles
                .iter()
                .map(|(h, bins)| {
                    let exact = self.profile(ln_b.exp(), *h);
                    let norm: f64 = exact.iter().map(|c| c * c).sum();
                    exact
                        .iter()
                        .zip(bins.iter())
                        .map(|(c, m)| (m.1 - c).powi(2))
                        .sum::<f64>()
                        / norm
                })
                .sum()
        };
        let (lo, hi) = (
            crate::models::ckm::settings::B_MIN.ln(),
            crate::models::ckm::settings::b_max(&self.o.scene.silo).ln(),
        );
        let step = (hi - lo) / (SCAN - 1) as f64;
        let (best, lowest) = (0..SCAN)
            .map(|k| (k, cost(lo + step * k as f64)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("SCAN > 0");
        // No fit: a profile with a NaN bin, or a minimum at the edge of the range (the best b
        // may lie beyond it, and the edge would only look like a fit).
        if !lowest.is_finite() || best == 0 || best == SCAN - 1 {
            return f64::NAN;
        }
        let (mut a, mut b) = (
            lo + step * best.saturating_sub(1) as f64,
            lo + step * (best + 1).min(SCAN - 1) as f64,
        );
        let r = (5f64.sqrt() - 1.0) / 2.0;
        let (mut c, mut d) = (b - r * (b - a), a + r * (b - a));
        let (mut fc, mut fd) = (cost(c), cost(d));
        for _ in 0..GOLDEN_STEPS {
            if fc < fd {
                (b, d, fd) = (d, c, fc);
                c = b - r * (b - a);
                fc = cost(c);
            } else {
                (a, c, fc) = (c, d, fd);
                d = a + r * (b - a);
                fd = cost(d);
            }
        }
        (0.5 * (a + b)).exp()
    }
}

/// b overall and per height of `heights` (d) of one run's `profiles`, and how it was fitted.
fn fit_profiles(
    o: &Outcomes,
    profiles: &[(f64, Vec<(f64, f64)>)],
    heights: &[f64],
) -> (f64, Vec<f64>) {
    let fitted: Vec<(f64, &[(f64, f64)])> = profiles
        .iter()
        .filter(|(h, _)| heights.contains(h))
        .map(|(h, bins)| (*h, bins.as_slice()))
        .collect();
    match Kinematic::new(o) {
        Some(k) => (
            if fitted.len() >= 2 {
                k.fit(&fitted)
            } else {
                f64::NAN
            },
            fitted
                .iter()
                .map(|p| k.fit(std::slice::from_ref(p)))
                .collect(),
        ),
        None => b_from_variances(
            &fitted
                .iter()
                .map(|(h, bins)| (*h, profile_variance(bins)))
                .collect::<Vec<_>>(),
        ),
    }
}

/// How b is fitted on this scene's silo, for the notes.
fn method(o: &Outcomes) -> (&'static str, &'static str) {
    if Kinematic::new(o).is_some() {
        (
            "d, least squares against the CKM of this silo (orifice as source; exact, or finite volumes on the walls' mapped grid)",
            "d, least squares against the CKM at this height",
        )
    } else {
        (
            "d, sigma^2 = 2 b z + c (a disc orifice has no exact CKM to fit)",
            "d, (sigma^2(h) - c) / 2h",
        )
    }
}

/// One replica's fitted b (d): overall, and at each b_fit height.
pub type ReplicaFit = (f64, Vec<f64>);

/// Per replica of model `m`: b overall and per b_fit height (d), fitted on first use, the
/// replicas in parallel (on rayon's current pool: `compare`'s threads).
fn per_replica<'o>(o: &'o Outcomes, m: usize) -> &'o [ReplicaFit] {
    o.b_fits[m].get_or_init(|| {
        let heights = heights(o);
        o.of(m)
            .par_iter()
            .map(|j| fit_profiles(o, &j.profiles, &heights))
            .collect()
    })
}

/// b (d) of profiles that are not a model's (reference data on the models' bins) over the
/// b_fit heights, fitted as the models' are.
pub fn of_profiles(o: &Outcomes, profiles: &[(f64, Vec<(f64, f64)>)]) -> f64 {
    fit_profiles(o, profiles, &heights(o)).0
}

/// The replica mean of model `m`'s overall b (d); NaN with fewer than two fitted heights.
pub fn overall(o: &Outcomes, m: usize) -> f64 {
    let heights = heights(o);
    if heights.len() < 2 {
        return f64::NAN;
    }
    let values: Vec<f64> = per_replica(o, m).iter().map(|p| p.0).collect();
    mean_ci(&values).0
}

impl ScoreFamily for BFit {
    fn names(&self) -> &'static [&'static str] {
        &["b_fit"]
    }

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
        let (overall_note, height_note) = method(o);
        for (m, name) in o.names.iter().enumerate() {
            let per_replica = per_replica(o, m);
            let all: Vec<f64> = per_replica.iter().map(|p| p.0).collect();
            out.push(
                name,
                "b_fit",
                None,
                &all,
                &format!("{overall_note}, over {over}"),
            );
            for (k, &h) in heights.iter().enumerate() {
                let values: Vec<f64> = per_replica.iter().map(|p| p.1[k]).collect();
                out.push(name, "b_fit", Some(h), &values, height_note);
            }
        }
        out
    }
}
