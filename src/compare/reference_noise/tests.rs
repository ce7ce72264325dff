//! Coverage of the block-bootstrap interval on synthetic one-run references whose steps carry
//! known AR(1) noise, against the iid bootstrap's; and the null case.

use super::*;
use rand_distr::StandardNormal;

/// Bins of 1 d across 40 d.
const BINS: usize = 40;

/// A flux-normalised Gaussian of variance `var` (d^2) about x = 20 d on 1 d bins.
fn gaussian(var: f64) -> Vec<f64> {
    let raw: Vec<f64> = (0..BINS)
        .map(|i| (-(i as f64 + 0.5 - 20.0).powi(2) / (2.0 * var)).exp())
        .collect();
    let total: f64 = raw.iter().sum();
    raw.iter().map(|v| v / total).collect()
}

/// `steps` steps of a reference whose expected profile is `truth`: each step's bin is
/// `truth + 0.15 sqrt(truth) e`, e an AR(1) in time of lag-one correlation `rho` and unit
/// variance, independent between bins.
fn reference(truth: &[f64], steps: usize, rho: f64, rng: &mut Xoshiro256PlusPlus) -> Vec<Vec<f64>> {
    let mut e: Vec<f64> = (0..BINS).map(|_| rng.sample(StandardNormal)).collect();
    (0..steps)
        .map(|_| {
            for x in e.iter_mut() {
                let z: f64 = rng.sample(StandardNormal);
                *x = rho * *x + (1.0 - rho * rho).sqrt() * z;
            }
            truth
                .iter()
                .zip(&e)
                .map(|(t, x)| t + 0.15 * t.sqrt() * x)
                .collect()
        })
        .collect()
}

/// The model as exact bins `(x, v)`.
fn model(profile: &[f64]) -> Vec<(f64, f64)> {
    profile
        .iter()
        .enumerate()
        .map(|(i, &v)| (i as f64 + 0.5, v))
        .collect()
}

/// Of `trials` synthetic references (AR(1) `rho`, 120 steps), how often the interval of a
/// deterministic model `q`'s distance from the reference, by blocks of `block` steps, holds
/// the true distance of `q` from `truth`.
fn coverage(q: &[f64], truth: &[f64], rho: f64, block: usize, trials: u64) -> f64 {
    let exact: f64 = q
        .iter()
        .zip(truth)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / truth.iter().map(|b| b * b).sum::<f64>();
    let exact = exact.sqrt();
    let q = model(q);
    let mut held = 0;
    for trial in 0..trials {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(500 + trial);
        let steps = reference(truth, 120, rho, &mut rng);
        let views: Vec<&[f64]> = steps.iter().map(|s| s.as_slice()).collect();
        let r = block_bootstrap(&views, 1.0, block, 200, trial);
        let (lo, hi) = distance_to_noisy(&[q.as_slice()], &r).interval.unwrap();
        if lo <= exact && exact <= hi {
            held += 1;
        }
    }
    held as f64 / trials as f64
}

#[test]
fn block_intervals_cover_at_their_rate_where_iid_ones_do_not() {
    let (truth, q) = (gaussian(10.0), gaussian(12.0));
    let trials = 400;
    let block = block_length(120);
    assert_eq!(block, 11);
    let blocks = coverage(&q, &truth, 0.5, block, trials);
    let iid = coverage(&q, &truth, 0.5, 1, trials);
    eprintln!(
        "coverage of the 95 % interval, AR(1) rho 0.5: blocks of {block} {blocks:.3}, iid {iid:.3}"
    );
    // 400 independent trials: the count of intervals holding the truth is binomial, standard
    // deviation sqrt(0.95 0.05 / 400) = 0.0109 at the nominal rate; a false failure rarer
    // than 1e-6 allows 4.89 of them, 0.053 either way.
    let allowed = 4.89 * (0.95f64 * 0.05 / trials as f64).sqrt();
    assert!((blocks - 0.95).abs() < allowed, "blocks {blocks}");
    // The iid bootstrap sees a third of the variance of the mean of an AR(1) at rho 0.5
    // ((1 - rho) / (1 + rho)), so it covers about P(|Z| < 1.96 / sqrt 3) = 0.74 (sd 0.022):
    // below the blocks' lower limit by more than 4.89 of its standard deviations.
    assert!(iid < 0.95 - allowed, "iid {iid}");
}

#[test]
fn a_model_equal_to_the_references_expectation_has_an_interval_reaching_zero() {
    let truth = gaussian(10.0);
    let c = coverage(&truth, &truth, 0.5, block_length(120), 400);
    eprintln!("null: the interval reaches 0 in {c:.3}");
    // The truth 0 is held one-sidedly (the interval is clipped at 0), nominally in 97.5 %:
    // at least the 95 % interval's binomial lower limit of the test above.
    assert!(c > 0.95 - 4.89 * (0.95f64 * 0.05 / 400.0).sqrt(), "{c}");
}
