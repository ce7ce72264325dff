//! The noise of a reference that is one run (a DEM replay): its profile is an average over
//! the run's steps, which are correlated in time, so its error comes from a circular block
//! bootstrap over the steps (Politis and Romano 1992: blocks of consecutive steps drawn with
//! replacement, wrapping at the end), not from replicas it does not have. A distance from
//! such a reference subtracts the reference's noise as it subtracts a model's replica noise,
//! and its interval holds both.
//!
//! Why blocks: steps a snapshot apart carry the same slow fluctuations of the flow, and an
//! iid bootstrap of correlated steps underestimates the variance of their mean by the
//! integrated autocorrelation (`(1 + rho) / (1 - rho)` for an AR(1) of lag-one correlation
//! rho). The tests measure both coverages.

use super::stats::{Estimate, t95};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Bootstrap draws per reference profile.
pub const DRAWS: usize = 400;

/// The block length (steps) for a run of `steps` steps: `ceil(sqrt(steps))`, long against
/// the few-step correlation of a DEM's profile (its snapshots 2 tau apart) and still leaving
/// about `sqrt(steps)` blocks' worth of variety to draw from.
pub fn block_length(steps: usize) -> usize {
    ((steps as f64).sqrt().ceil() as usize).max(1)
}

/// A one-run reference profile and its bootstrap: flux-normalised bin values (1/d).
#[derive(Debug, Clone, PartialEq)]
pub struct NoisyReference {
    /// The profile of all steps.
    pub full: Vec<f64>,
    /// The profiles of the bootstrap draws.
    pub draws: Vec<Vec<f64>>,
    /// Per bin, the variance of the draws (1/d^2): the variance of `full` from the run's noise.
    pub var: Vec<f64>,
    /// Steps and block length (steps) the draws were made with.
    pub steps: usize,
    /// Block length (steps).
    pub block: usize,
}

/// `sum` (per bin, summed downward displacement, d) normalised to unit flux over bins of
/// `width` (d); zeros without flux.
fn normalise(sum: &[f64], width: f64) -> Vec<f64> {
    let flux: f64 = sum.iter().sum::<f64>() * width;
    let norm = if flux > 0.0 { 1.0 / flux } else { 0.0 };
    sum.iter().map(|v| v * norm).collect()
}

/// The circular block bootstrap of the profile of `steps` (per step, per bin, the summed
/// downward displacement, d), on bins `width` (d) wide, with blocks of `block` steps and
/// `draws` draws from the stream of `seed` (fixed, so a comparison is reproducible).
pub fn block_bootstrap(
    steps: &[&[f64]],
    width: f64,
    block: usize,
    draws: usize,
    seed: u64,
) -> NoisyReference {
    let n = steps.len();
    let bins = steps.first().map_or(0, |s| s.len());
    let total = |pick: &mut dyn FnMut() -> usize| {
        let mut sum = vec![0.0; bins];
        for _ in 0..n {
            let s = steps[pick()];
            sum.iter_mut().zip(s).for_each(|(a, b)| *a += b);
        }
        sum
    };
    let mut next = 0;
    let full = normalise(
        &total(&mut || {
            next += 1;
            next - 1
        }),
        width,
    );
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let block = block.clamp(1, n.max(1));
    let draws: Vec<Vec<f64>> = (0..if n > 1 { draws } else { 0 })
        .map(|_| {
            // Blocks of `block` consecutive steps (wrapping) from random starts, cut at n.
            let (mut start, mut within) = (0, block);
            let sum = total(&mut || {
                if within == block {
                    start = rng.random_range(0..n);
                    within = 0;
                }
                within += 1;
                (start + within - 1) % n
            });
            normalise(&sum, width)
        })
        .collect();
    let var = (0..bins)
        .map(|i| {
            let m = draws.len() as f64;
            if m < 2.0 {
                return 0.0;
            }
            let mean = draws.iter().map(|d| d[i]).sum::<f64>() / m;
            draws.iter().map(|d| (d[i] - mean).powi(2)).sum::<f64>() / (m - 1.0)
        })
        .collect();
    NoisyReference {
        full,
        draws,
        var,
        steps: n,
        block,
    }
}

/// Per bin the replica mean of `a` and the variance of that mean (zero for one replica).
fn means(a: &[&[(f64, f64)]]) -> Vec<(f64, f64)> {
    let n = a.len() as f64;
    (0..a[0].len())
        .map(|i| {
            let mean = a.iter().map(|p| p[i].1).sum::<f64>() / n;
            let var = if a.len() > 1 {
                a.iter().map(|p| (p[i].1 - mean).powi(2)).sum::<f64>() / (n - 1.0) / n
            } else {
                0.0
            };
            (mean, var)
        })
        .collect()
}

/// The squared relative L2 distance of the model means `ma` (mean, variance of the mean) from
/// the reference `mb` with its noise variance `vb`, both noises subtracted.
fn debiased(ma: &[(f64, f64)], mb: &[f64], vb: &[f64]) -> f64 {
    let num: f64 = ma
        .iter()
        .zip(mb.iter().zip(vb))
        .map(|(a, (b, v))| (a.0 - b).powi(2) - a.1 - v)
        .sum();
    let den: f64 = mb.iter().zip(vb).map(|(b, v)| b * b - v).sum();
    num / den
}

/// The relative L2 distance between the expected profile of the model replicas `a` and the
/// expected profile of the one-run reference `r`: the square root of the squared distance
/// with the replica noise and the reference's bootstrap noise subtracted (0 where the noise
/// exceeds the difference); its 95 % interval from the variance of the squared distance over
/// the reference's draws plus the delete-one jackknife over `a`'s replicas (with three or
/// more), Student t on `a`'s n - 1 degrees of freedom when the jackknife is there and normal
/// otherwise, mapped through the square root and clipped at zero.
pub fn distance_to_noisy(a: &[&[(f64, f64)]], r: &NoisyReference) -> Estimate {
    let ma = means(a);
    let squared = debiased(&ma, &r.full, &r.var);
    let m = r.draws.len() as f64;
    let over_draws: Vec<f64> = r.draws.iter().map(|d| debiased(&ma, d, &r.var)).collect();
    let mean = over_draws.iter().sum::<f64>() / m.max(1.0);
    let mut variance = if m >= 2.0 {
        over_draws.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / (m - 1.0)
    } else {
        0.0
    };
    let mut quantile = 1.959_963_984_540_054;
    if a.len() >= 3 {
        let n = a.len() as f64;
        let leave_one_out: Vec<f64> = (0..a.len())
            .map(|skip| {
                let rest: Vec<&[(f64, f64)]> = a
                    .iter()
                    .enumerate()
                    .filter(|&(k, _)| k != skip)
                    .map(|(_, p)| *p)
                    .collect();
                debiased(&means(&rest), &r.full, &r.var)
            })
            .collect();
        variance += super::stats::jackknife_variance(&leave_one_out);
        quantile = t95(n - 1.0);
    }
    let half = quantile * variance.sqrt();
    Estimate {
        value: squared.max(0.0).sqrt(),
        interval: (m >= 2.0 || a.len() >= 3).then(|| {
            (
                (squared - half).max(0.0).sqrt(),
                (squared + half).max(0.0).sqrt(),
            )
        }),
    }
}

#[cfg(test)]
mod tests;
