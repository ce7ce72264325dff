//! Coverage of a deterministic fit's 95 % interval: the exact CKM profiles of a 2D silo at
//! b = 1.3 d plus noise written as reference data (`v`, `v_se`), a CKM's b fitted back to
//! them by `siloflow fit` many times with fresh noise, and the share of intervals holding the
//! truth checked against 95 % within its binomial error, for independent noise and for
//! neighbour-correlated noise (the data's `v_se` then understates the error).

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use siloflow::budget::Budget;
use siloflow::compare::jobs;
use siloflow::compare::scores;
use siloflow::driver::ProgressMode;
use siloflow::fit::fit;
use siloflow::rng::SimRng;
use siloflow::scene::Scene;
use statrs::distribution::{Binomial, DiscreteCDF};
use std::path::Path;

/// The truth's b (d).
const TRUTH: f64 = 1.3;

/// The silo, its probe and the truth's table; `fit` the `[compare]` and `[fit]` tables.
fn scene_text(models: &str, tail: &str) -> String {
    format!(
        r#"
version = 1
seed = 1
[silo]
width = 30.0
height = 40.0
orifice = {{ type = "slot", width = 6.0 }}
{models}
[[probe]]
type = "velocity_profile"
heights = [4.0, 8.0, 12.0]
bin = 1.0
[run]
drained = 100.0
{tail}
"#
    )
}

/// The exact CKM profiles at b = [`TRUTH`]: per height, `(x [d], v / Q [1/d])` per bin.
fn exact_profiles() -> Vec<(f64, Vec<(f64, f64)>)> {
    let text = scene_text(
        &format!("[[model]]\ntype = \"ckm\"\nname = \"truth\"\nb = {TRUTH}"),
        "",
    );
    let scene = Scene::parse(&text, "truth.toml", "truth").unwrap();
    let out = jobs::run_jobs(
        &scene,
        1,
        1,
        ProgressMode::None,
        scores::needs(&scene),
        &[0],
    )
    .unwrap();
    out[0].profiles.clone()
}

/// How the synthetic data's noise is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Noise {
    /// Independent Gaussian noise of standard deviation `v_se` per bin.
    Independent,
    /// Each bin's noise the mean of its own and its right neighbour's independent draws,
    /// scaled to standard deviation `v_se`: correlation 0.5 between neighbours, which the
    /// data's `v_se` does not say.
    Neighbours,
}

/// Writes one noisy data set into `dir`: each height's exact profile plus noise of standard
/// deviation 3 % of the profile's peak per bin, `v_se` that deviation.
fn write_data(dir: &Path, exact: &[(f64, Vec<(f64, f64)>)], noise: Noise, rng: &mut SimRng) {
    let mut csv = String::from("height,x,v,v_se\n");
    for (h, bins) in exact {
        let peak = bins.iter().map(|b| b.1).fold(0.0, f64::max);
        let se = 0.03 * peak;
        let z: Vec<f64> = (0..=bins.len())
            .map(|_| StandardNormal.sample(rng))
            .collect();
        for (i, &(x, v)) in bins.iter().enumerate() {
            let e = match noise {
                Noise::Independent => z[i],
                Noise::Neighbours => (z[i] + z[i + 1]) / 2f64.sqrt(),
            };
            csv.push_str(&format!("{h},{x},{},{se}\n", v + se * e));
        }
    }
    std::fs::write(dir.join("profiles.csv"), csv).unwrap();
}

/// `fits` fits of b to fresh noisy data (seed `seed`) with objective `score`; returns how many
/// intervals held the truth, and how many fits gave one.
fn coverage(noise: Noise, score: &str, fits: usize, seed: u64) -> (usize, usize) {
    let exact = exact_profiles();
    let dir = std::env::temp_dir().join(format!(
        "siloflow-coverage-{}-{:?}-{seed}",
        std::process::id(),
        noise
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let text = scene_text(
        "[[model]]\ntype = \"ckm\"\nname = \"ckm\"\nb = 0.8",
        &format!(
            r#"[compare]
reference_data = {:?}
[fit]
model = "ckm"
budget = 60
[[fit.parameter]]
name = "b"
min = 0.3
max = 4.0
[[fit.objective]]
score = "{score}"
"#,
            dir.display().to_string()
        ),
    );
    let mut rng = SimRng::seed_from_u64(seed);
    let (mut hits, mut given) = (0, 0);
    for _ in 0..fits {
        write_data(&dir, &exact, noise, &mut rng);
        let scene = Scene::parse(&text, "coverage.toml", "coverage").unwrap();
        let r = fit(&scene, 1, 1, &Budget::default(), ProgressMode::None).unwrap();
        if let Some((lo, hi)) = r.parameters[0].interval {
            given += 1;
            hits += usize::from(lo <= TRUTH && TRUTH <= hi);
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    (hits, given)
}

/// The acceptance range of hits out of `n` intervals of 95 % coverage: each tail of
/// Binomial(n, 0.95) outside it holds less than 5e-7, so a method that covers 95 % fails
/// less than once in a million runs (seeds).
fn acceptance(n: usize) -> (u64, u64) {
    let b = Binomial::new(0.95, n as u64).unwrap();
    let lo = (0..=n as u64).find(|&k| b.cdf(k) >= 5e-7).unwrap();
    let hi = (0..=n as u64).find(|&k| b.sf(k) < 5e-7).unwrap();
    (lo, hi)
}

fn check(noise: Noise, score: &str, fits: usize, seed: u64) {
    let (hits, given) = coverage(noise, score, fits, seed);
    let (lo, hi) = acceptance(fits);
    eprintln!(
        "{noise:?} noise, {score}: {hits} of {fits} intervals held b = {TRUTH} ({given} given); acceptance [{lo}, {hi}]"
    );
    assert_eq!(given, fits, "every fit gives an interval");
    assert!(
        (lo..=hi).contains(&(hits as u64)),
        "{noise:?} noise, {score}: {hits} of {fits} intervals held the truth, outside [{lo}, {hi}]"
    );
}

/// The suite's coverage checks: 60 fits each (about 15 s), the acceptance range from the
/// exact binomial tails (about 47 of 60 at the least), which catches the old curvature
/// interval at 66-72 % with correlated noise but not at 86 %; the long suite's 400 fits per
/// case resolve a 5 % shortfall.
#[test]
fn fit_intervals_cover_with_independent_noise() {
    check(Noise::Independent, "data_chi2", 60, 11);
}

#[test]
fn fit_intervals_cover_with_neighbour_correlated_noise() {
    check(Noise::Neighbours, "data_chi2", 60, 22);
}

#[test]
#[ignore = "long suite: 400 fits (about 100 s)"]
fn coverage_long_independent_chi2() {
    check(Noise::Independent, "data_chi2", 400, 101);
}

#[test]
#[ignore = "long suite: 400 fits (about 100 s)"]
fn coverage_long_neighbours_chi2() {
    check(Noise::Neighbours, "data_chi2", 400, 202);
}

#[test]
#[ignore = "long suite: 400 fits (about 100 s)"]
fn coverage_long_independent_l2() {
    check(Noise::Independent, "data_l2", 400, 303);
}

#[test]
#[ignore = "long suite: 400 fits (about 100 s)"]
fn coverage_long_neighbours_l2() {
    check(Noise::Neighbours, "data_l2", 400, 404);
}
