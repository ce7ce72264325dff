//! The score harness: every score family run on synthetic job outcomes whose answer is known
//! (exact Gaussian profiles, profiles with noise of known size, tracers with known drift and
//! diffusion, layers with known interface widths, paths that are exact parabolas, flow maps of
//! a point-source kinematic flow), including
//! the null case of a model scored against an identical copy of itself.
//!
//! Noise comes from fixed seeds, so every test is deterministic; each stochastic bound is
//! sized so that it would fail for fewer than one seed in a million: the estimates are sums of
//! many independent terms (near normal), and the bounds sit at 5.4 standard errors or more
//! (two-sided normal tail 6.7e-8; Student t with 63 degrees of freedom, the fewest used here,
//! 5.4 is its 1e-6 point), with the standard error computed from the known noise where the
//! estimator's own error is what is under test.

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use siloflow::Scene;
use siloflow::compare::jobs::JobOutcome;
use siloflow::compare::reference::{DataProfile, ReferenceData};
use siloflow::compare::scores::residence::{RadiusBin, ResidenceTimes, quartiles_of, radius_bins};
use siloflow::compare::scores::{Outcomes, ScoreFamily, Scored};
use siloflow::compare::scores::{
    b_fit::BFit, cost::Cost, diffusion::Diffusion, literature::Literature, mean_flow::MeanFlow,
    mixing::Mixing, streamlines::StreamlineScores,
};
use siloflow::compare::stats::{self, squared_distance};
use siloflow::driver::ModelRun;
use siloflow::model::{StopReason, WorkCounters};
use siloflow::probe::diffusion::DiffusionSample;

/// One-in-a-million bound in standard errors (see the module docs).
const SIGMAS: f64 = 5.4;

/// A scene of two void models `a` and `b` (`b` the reference) with profiles at `heights`.
fn scene(heights: &[f64], compare_extra: &str) -> Scene {
    sized_scene(60.0, heights, "", compare_extra)
}

/// [`scene`] `width` (d) wide, with `probe_extra` in the profile probe (its `bin`, say).
fn sized_scene(width: f64, heights: &[f64], probe_extra: &str, compare_extra: &str) -> Scene {
    let text = format!(
        r#"
version = 1
seed = 1
[silo]
width = {width:?}
height = 100.0
orifice = {{ type = "slot", width = 6.0 }}
[[model]]
type = "void"
name = "a"
lattice = "triangular"
[[model]]
type = "void"
name = "b"
lattice = "triangular"
[[probe]]
type = "velocity_profile"
heights = {heights:?}
{probe_extra}
[run]
drained = 100.0
[compare]
reference = "b"
{compare_extra}
"#
    );
    Scene::parse(&text, "harness.toml", "harness").unwrap()
}

fn run() -> ModelRun {
    ModelRun {
        name: String::new(),
        kind: "void".into(),
        description: String::new(),
        tables: Vec::new(),
        files: Vec::new(),
        work: WorkCounters::default(),
        setup_seconds: 0.0,
        warm_up: (0, 0.0),
        warm_up_seconds: 0.0,
        run_seconds: 0.0,
        cpu_seconds: 0.0,
        drained: 100.0,
        stop: StopReason::Target,
    }
}

fn job(model: usize, replica: usize) -> JobOutcome {
    JobOutcome {
        model,
        replica,
        run: run(),
        profiles: Vec::new(),
        paths: Vec::new(),
        particles: Vec::new(),
        drained_origins: Vec::new(),
        diffusion: Vec::new(),
        passages: Vec::new(),
        profile_steps: Vec::new(),
        interface_points: Vec::new(),
        predicts_particles: true,
        slab_columns: false,
        packing: Vec::new(),
        map: Vec::new(),
        residence: Vec::new(),
    }
}

/// A flux-normalised Gaussian of variance `var` (d^2) about x = 30 d on 1 d bins across 60 d.
fn gaussian(var: f64) -> Vec<(f64, f64)> {
    let raw: Vec<(f64, f64)> = (0..60)
        .map(|i| {
            let x = i as f64 + 0.5;
            (x, (-(x - 30.0).powi(2) / (2.0 * var)).exp())
        })
        .collect();
    let flux: f64 = raw.iter().map(|b| b.1).sum();
    raw.into_iter().map(|(x, v)| (x, v / flux)).collect()
}

/// `profile` with independent normal noise of standard deviation `sd` in every bin.
fn noisy(profile: &[(f64, f64)], sd: f64, rng: &mut Xoshiro256PlusPlus) -> Vec<(f64, f64)> {
    profile
        .iter()
        .map(|&(x, v)| {
            let z: f64 = rng.sample(StandardNormal);
            (x, v + sd * z)
        })
        .collect()
}

fn find<'a>(
    scored: &'a Scored,
    model: &str,
    score: &str,
    height: Option<f64>,
) -> &'a siloflow::compare::Score {
    scored
        .scores
        .iter()
        .find(|s| s.model == model && s.score == score && s.height == height)
        .unwrap_or_else(|| panic!("{model} {score} {height:?} not scored"))
}

/// Replicas of models a and b at one height: `a` and `b` give each replica's profile.
fn profile_jobs(
    replicas: usize,
    mut a: impl FnMut() -> Vec<(f64, f64)>,
    mut b: impl FnMut() -> Vec<(f64, f64)>,
) -> Vec<JobOutcome> {
    let mut jobs = Vec::new();
    for (m, make) in [(0, &mut a as &mut dyn FnMut() -> _), (1, &mut b)] {
        for r in 0..replicas {
            let mut j = job(m, r);
            j.profiles = vec![(20.0, make())];
            jobs.push(j);
        }
    }
    jobs
}

#[test]
fn mean_flow_of_a_model_against_an_identical_copy_is_zero_within_its_interval() {
    let s = scene(&[20.0], "");
    let exact = gaussian(2.0 * 1.3 * 20.0);
    let (mut rng_a, mut rng_b) = (
        Xoshiro256PlusPlus::seed_from_u64(17),
        Xoshiro256PlusPlus::seed_from_u64(170),
    );
    // Noise of 20 % of the peak per bin: the naive replica-averaged distance would be ~1.
    let sd = 0.2 * exact[30].1;
    let jobs = profile_jobs(
        64,
        || noisy(&exact, sd, &mut rng_a),
        || noisy(&exact, sd, &mut rng_b),
    );
    let scored = MeanFlow.score(&Outcomes::new(&s, &jobs, None));
    // The profile chart's caption says what is drawn, at which height, from how many runs.
    let (chart, caption) = &scored.captions[0];
    assert_eq!(chart, "profile_20.svg");
    assert!(
        caption.contains("at z = 20 d") && caption.contains("a 64 replicas, b 64 replicas"),
        "{caption}"
    );
    let l2 = find(&scored, "a", "mean_flow_l2", Some(20.0));
    let (low, high) = l2.interval.expect("an interval from 64 replicas");
    eprintln!("null: mean_flow_l2 = {} in [{low}, {high}]", l2.value);
    // The squared estimate is centred on zero: within the one-in-a-million bound (the 95 %
    // interval reaches zero at 95 % of seeds, so that alone is no test).
    let a: Vec<&[(f64, f64)]> = jobs[..64]
        .iter()
        .map(|j| j.profiles[0].1.as_slice())
        .collect();
    let b: Vec<&[(f64, f64)]> = jobs[64..]
        .iter()
        .map(|j| j.profiles[0].1.as_slice())
        .collect();
    let d = squared_distance(&a, &b);
    let (se, _) = d.error.unwrap();
    assert!(d.squared.abs() < SIGMAS * se, "{} vs se {se}", d.squared);
    assert!(l2.value <= (SIGMAS * se).sqrt() && low <= l2.value && l2.value <= high);
    // The replica-averaged distance the driver used to report is far from zero here: about
    // sqrt(60 bins x sd^2 / sum of squares of the profile) = 0.44, with a spread of 1 %.
    let mean_b: Vec<(f64, f64)> = (0..60)
        .map(|i| (b[0][i].0, b.iter().map(|p| p[i].1).sum::<f64>() / 64.0))
        .collect();
    let naive: f64 = a
        .iter()
        .map(|p| stats::profile_distance(p, &mean_b))
        .sum::<f64>()
        / 64.0;
    assert!(naive > 0.35, "naive {naive}");
}

#[test]
fn the_null_distance_from_four_replicas_is_bounded_by_the_known_noise() {
    // Four replicas a side, as the shipped scenes run, where the noise the estimate removes is
    // large against any distance: a model against an identical copy of itself, 300 bins of
    // independent noise. Per bin, with n = 4 replicas and noise sd s, the removed term
    // (mean_a - mean_b)^2 - var_a / n - var_b / n has mean 0 and variance
    // 8 s^4 / n^2 + 2 (2 / 3) s^4 / n^2 (the replica variances have 3 degrees of freedom and
    // are independent of the means); the sum over 300 bins is near normal (skewness 0.16, so
    // its one-sided 5e-7 point is 5.5 sd by Cornish-Fisher) and the bound is 6 sd.
    let (width, n) = (300.0, 4usize);
    let s = sized_scene(width, &[20.0], "", "");
    let bins = width as usize;
    let exact: Vec<(f64, f64)> = {
        let raw: Vec<(f64, f64)> = (0..bins)
            .map(|i| {
                let x = i as f64 + 0.5;
                (x, (-(x - 150.0).powi(2) / (2.0 * 52.0)).exp())
            })
            .collect();
        let flux: f64 = raw.iter().map(|b| b.1).sum();
        raw.into_iter().map(|(x, v)| (x, v / flux)).collect()
    };
    let sd = 0.2 * exact[150].1;
    let (mut rng_a, mut rng_b) = (
        Xoshiro256PlusPlus::seed_from_u64(23),
        Xoshiro256PlusPlus::seed_from_u64(230),
    );
    let jobs = profile_jobs(
        n,
        || noisy(&exact, sd, &mut rng_a),
        || noisy(&exact, sd, &mut rng_b),
    );
    let den: f64 = exact.iter().map(|q| q.1 * q.1).sum();
    let nf = n as f64;
    let se = (bins as f64 * (8.0 + 4.0 / 3.0)).sqrt() * sd * sd / nf / den;
    let profiles = |m: usize| -> Vec<&[(f64, f64)]> {
        jobs.iter()
            .filter(|j| j.model == m)
            .map(|j| j.profiles[0].1.as_slice())
            .collect()
    };
    let (a, b) = (profiles(0), profiles(1));
    let squared = stats::debiased_squared_distance(&a, &b);
    eprintln!("null, 4 replicas: squared distance {squared:.3e}, known se {se:.3e}");
    assert!(squared.abs() < 6.0 * se, "{squared} vs se {se}");
    let scored = MeanFlow.score(&Outcomes::new(&s, &jobs, None));
    let l2 = find(&scored, "a", "mean_flow_l2", Some(20.0)).value;
    assert!(l2 <= (6.0 * se).sqrt(), "{l2}");
    // Without the noise removed the estimate is 2 s^2 / n per bin, 11 se here (give or take
    // 0.9): the bound tells the two apart.
    let mean = |set: &[&[(f64, f64)]], i: usize| set.iter().map(|p| p[i].1).sum::<f64>() / nf;
    let naive: f64 = (0..bins)
        .map(|i| (mean(&a, i) - mean(&b, i)).powi(2))
        .sum::<f64>()
        / den;
    assert!(naive > 8.0 * se, "naive {naive} vs se {se}");
}

#[test]
fn mean_flow_recovers_a_known_distance_through_noise() {
    let s = scene(&[20.0], "");
    let (wide, narrow) = (gaussian(52.0), gaussian(30.0));
    let exact: f64 = stats::profile_distance(&wide, &narrow);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(18);
    let sd = 0.2 * wide[30].1;
    let mut jobs = profile_jobs(64, || noisy(&wide, sd, &mut rng), || narrow.clone());
    // The reference is exact: one replica.
    jobs.truncate(65);
    let scored = MeanFlow.score(&Outcomes::new(&s, &jobs, None));
    let l2 = find(&scored, "a", "mean_flow_l2", Some(20.0));
    let (low, high) = l2.interval.unwrap();
    eprintln!("known {exact}: recovered {} in [{low}, {high}]", l2.value);
    // Known noise: the squared estimate's error is that of a sum of 60 bins' squared means.
    let den: f64 = narrow.iter().map(|q| q.1 * q.1).sum();
    let var_mean = sd * sd / 64.0;
    let se_squared =
        (4.0 * exact * exact * den * var_mean + 120.0 * var_mean * var_mean).sqrt() / den;
    assert!(
        (l2.value.powi(2) - exact * exact).abs() < SIGMAS * se_squared,
        "{} vs {exact}",
        l2.value
    );
    assert!(low < exact && exact < high);
}

/// The exact CKM's flux-normalised profile of `scene`'s silo (its 6 d slot as the source) at
/// height `h` (d) for `b` (d), on the probe's 1 d bins.
fn ckm_profile(scene: &Scene, b: f64, h: f64) -> Vec<(f64, f64)> {
    let field = siloflow::models::ckm::ExactField::of_silo(&scene.silo, b).unwrap();
    let probe = siloflow::probe::profile::VelocityProfile::new(vec![h], 60.0, None, 1.0);
    let bins = probe.field_bins(&field, h);
    let flux: f64 = bins.iter().map(|v| v[0]).sum();
    bins.iter()
        .enumerate()
        .map(|(i, v)| (i as f64 + 0.5, v[0] / flux))
        .collect()
}

#[test]
fn b_fit_recovers_the_b_of_exact_kinematic_profiles() {
    // Profiles of the exact CKM at b = 1.3 d: the least-squares fit against the same family
    // returns b to the golden section's precision, overall and at each height, where the old
    // sigma^2 = 2 b z + c read the walls' bending of the spread as a smaller b.
    let heights = [2.0, 4.0, 8.0, 20.0];
    let s = scene(&heights, "");
    let b = 1.3;
    let mut jobs = Vec::new();
    for m in 0..2 {
        let mut j = job(m, 0);
        j.profiles = heights
            .iter()
            .map(|&h| (h, ckm_profile(&s, b, h)))
            .collect();
        jobs.push(j);
    }
    let scored = BFit.score(&Outcomes::new(&s, &jobs, None));
    let fitted = find(&scored, "a", "b_fit", None);
    assert!(
        (fitted.value - b).abs() < 1e-6 * b,
        "b_fit {}",
        fitted.value
    );
    assert!(
        fitted
            .note
            .contains("least squares against the CKM of this silo"),
        "{}",
        fitted.note
    );
    for h in heights {
        let per_height = find(&scored, "a", "b_fit", Some(h)).value;
        assert!((per_height - b).abs() < 1e-6 * b, "{h}: {per_height}");
    }
    // Another b is told apart: 0.6 d is recovered as 0.6 d.
    for j in &mut jobs {
        j.profiles = heights
            .iter()
            .map(|&h| (h, ckm_profile(&s, 0.6, h)))
            .collect();
    }
    let scored = BFit.score(&Outcomes::new(&s, &jobs, None));
    let fitted = find(&scored, "a", "b_fit", None).value;
    assert!((fitted - 0.6).abs() < 1e-6 * 0.6, "b_fit {fitted}");
}

/// The exact kinematic profile of a slot `w` (d) wide centred at `c` (d) in a box `width` (d)
/// wide, at height `z` (d) for `b` (d), averaged over bins `bin` (d) wide and flux-normalised
/// (sum of v times bin = 1): made here from the erf solution and its wall images, bin averages
/// integrated in closed form, independently of siloflow's own exact field and quadrature.
fn slot_profile_by_images(width: f64, c: f64, w: f64, b: f64, z: f64, bin: f64) -> Vec<(f64, f64)> {
    use statrs::function::erf::erf;
    let l = (4.0 * b * z).sqrt();
    // The integral of erf((x - s) / l) dx is l F((x - s) / l), F(u) = u erf(u) + exp(-u^2) / sqrt(pi).
    let big_f = |u: f64| u * erf(u) + (-u * u).exp() / std::f64::consts::PI.sqrt();
    let edge_integral = |x0: f64, x1: f64, s: f64| l * (big_f((x1 - s) / l) - big_f((x0 - s) / l));
    let bins = (width / bin).round() as usize;
    let raw: Vec<(f64, f64)> = (0..bins)
        .map(|i| {
            let (x0, x1) = (i as f64 * bin, (i + 1) as f64 * bin);
            let mut v = 0.0;
            // Images of the slot in both walls: centres c + 2 k W and -c + 2 k W.
            for k in -4..=4 {
                for centre in [c + 2.0 * k as f64 * width, -c + 2.0 * k as f64 * width] {
                    v += 0.5
                        * (edge_integral(x0, x1, centre - 0.5 * w)
                            - edge_integral(x0, x1, centre + 0.5 * w));
                }
            }
            (0.5 * (x0 + x1), v / bin)
        })
        .collect();
    let flux: f64 = raw.iter().map(|p| p.1 * bin).sum();
    raw.into_iter().map(|(x, v)| (x, v / flux)).collect()
}

#[test]
fn b_fit_recovers_b_from_profiles_made_apart_from_its_field() {
    // 2 d bins, profiles from the images' closed form (not siloflow's exact field nor its
    // quadrature): b = 1.3 d and 0.6 d come back to 1e-4.
    let heights = [2.0, 4.0, 8.0, 20.0];
    let s = sized_scene(60.0, &heights, "bin = 2.0", "");
    for b in [1.3, 0.6] {
        let jobs: Vec<JobOutcome> = (0..2)
            .map(|m| {
                let mut j = job(m, 0);
                j.profiles = heights
                    .iter()
                    .map(|&h| (h, slot_profile_by_images(60.0, 30.0, 6.0, b, h, 2.0)))
                    .collect();
                j
            })
            .collect();
        let scored = BFit.score(&Outcomes::new(&s, &jobs, None));
        let fitted = find(&scored, "a", "b_fit", None).value;
        assert!((fitted / b - 1.0).abs() < 1e-4, "b {b}: fitted {fitted}");
    }
}

#[test]
fn b_fit_fits_only_the_heights_of_its_window() {
    // At 40 d the flow is plug (a uniform profile): fitted with the others it drags b away;
    // the window [2, 8] leaves it out and recovers b, and scores no row at 40 d.
    let heights = [2.0, 4.0, 8.0, 40.0];
    let b = 1.3;
    let probe_scene = scene(&heights, "");
    let jobs: Vec<JobOutcome> = (0..2)
        .map(|m| {
            let mut j = job(m, 0);
            j.profiles = heights
                .iter()
                .map(|&h| {
                    let profile = if h < 10.0 {
                        ckm_profile(&probe_scene, b, h)
                    } else {
                        (0..60).map(|i| (i as f64 + 0.5, 1.0 / 60.0)).collect()
                    };
                    (h, profile)
                })
                .collect();
            j
        })
        .collect();
    // Every height, the plug flow included, drags b away.
    let all = scene(&heights, "b_fit = { z = [2.0, 40.0] }");
    let scored = BFit.score(&Outcomes::new(&all, &jobs, None));
    let every = find(&scored, "a", "b_fit", None).value;
    assert!((every - b).abs() > 0.1, "b_fit over every height {every}");
    // The default window: the reference's (b's) uniform profile at 40 d has sigma^2 = 300 d^2,
    // beyond (30 / 2.5)^2 = 144 d^2, so 40 d is plug flow and left out; the rest give b.
    let default = scene(&heights, "");
    let scored = BFit.score(&Outcomes::new(&default, &jobs, None));
    let fitted = find(&scored, "a", "b_fit", None);
    assert!((fitted.value - b).abs() < 1e-6 * b, "{}", fitted.value);
    assert!(
        fitted.note.contains("below the plug flow"),
        "{}",
        fitted.note
    );
    assert!(
        fitted.note.contains("1 of 4 heights left out"),
        "{}",
        fitted.note
    );
    let window = scene(&heights, "b_fit = { z = [2.0, 8.0] }");
    let scored = BFit.score(&Outcomes::new(&window, &jobs, None));
    let fitted = find(&scored, "a", "b_fit", None);
    assert!(
        (fitted.value - b).abs() < 1e-6 * b,
        "b_fit {}",
        fitted.value
    );
    assert!(fitted.note.contains("from 2 to 8 d"), "{}", fitted.note);
    assert!(!scored.scores.iter().any(|s| s.height == Some(40.0)));
    assert!((find(&scored, "a", "b_fit", Some(8.0)).value - b).abs() < 1e-6 * b);
}

/// Reference data at `heights` (d), each profile `make(h)` scaled by 5 (data come in any
/// velocity unit), with the standard error `se` (flux-normalised units) in every point.
fn data(heights: &[f64], se: f64, mut make: impl FnMut(f64) -> Vec<(f64, f64)>) -> ReferenceData {
    ReferenceData {
        profiles: heights
            .iter()
            .map(|&h| {
                let profile = make(h);
                DataProfile {
                    height: h,
                    se: Some(vec![5.0 * se; profile.len()]),
                    points: profile.into_iter().map(|(x, v)| (x, 5.0 * v)).collect(),
                }
            })
            .collect(),
        ..ReferenceData::default()
    }
}

#[test]
fn data_chi2_is_chi_squared_for_data_within_their_errors_and_large_otherwise() {
    // The model is the exact profile (one replica: no model error); the data are that
    // profile plus noise of standard deviation se in each of the 60 bins. Then chi^2 is a
    // chi-squared variable with 59 degrees of freedom (60 bins less the unit-flux constraint;
    // the data's flux normalisation moves it by well under 1), and the bounds are its 5e-7 and
    // 1 - 5e-7 quantiles: a false failure is rarer than one seed in a million. (The model
    // error term, from several replicas, is not under test here: with few replicas its
    // estimate makes chi^2 heavier-tailed than chi-squared.)
    use statrs::distribution::{ChiSquared, ContinuousCDF};
    let truth = gaussian(2.0 * 1.3 * 20.0);
    let se = 0.0005;
    let chi = ChiSquared::new(60.0).unwrap();
    let (low, high) = (
        chi.inverse_cdf(5e-7) / 60.0,
        chi.inverse_cdf(1.0 - 5e-7) / 60.0,
    );
    let s = scene(&[20.0], "");
    let jobs = profile_jobs(1, || truth.clone(), || truth.clone());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(41);
    let within = data(&[20.0], se, |_| noisy(&truth, se, &mut rng));
    let scored = MeanFlow.score(&Outcomes::new(&s, &jobs, Some(&within)));
    let chi2 = find(&scored, "a", "data_chi2", Some(20.0));
    assert!(
        (low..high).contains(&chi2.value),
        "{} not in [{low}, {high}]",
        chi2.value
    );
    assert!(
        chi2.note.contains("on 59 degrees of freedom"),
        "{}",
        chi2.note
    );
    assert!(
        chi2.note.contains("at a height of the data"),
        "{}",
        chi2.note
    );
    // Data from a flow with 20 % more variance (sigma 9.5 % wider): far outside.
    let wider = gaussian(1.2 * 2.0 * 1.3 * 20.0);
    let off = data(&[20.0], se, |_| noisy(&wider, se, &mut rng));
    let scored = MeanFlow.score(&Outcomes::new(&s, &jobs, Some(&off)));
    let chi2 = find(&scored, "a", "data_chi2", Some(20.0)).value;
    assert!(chi2 > 3.0 * high, "{chi2}");
}

#[test]
fn data_between_two_heights_are_interpolated_and_say_so() {
    // Data at 18 and 22 d only: at 20 d the reference is their average, exactly.
    let var = |h: f64| 2.0 * 1.3 * h;
    let s = scene(&[20.0], "");
    let truth = gaussian(var(20.0));
    let jobs = profile_jobs(1, || truth.clone(), || truth.clone());
    let d = data(&[18.0, 22.0], 0.001, |h| gaussian(var(h)));
    let scored = MeanFlow.score(&Outcomes::new(&s, &jobs, Some(&d)));
    let l2 = find(&scored, "a", "data_l2", Some(20.0));
    let (a, b) = (gaussian(var(18.0)), gaussian(var(22.0)));
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..60 {
        num += (truth[i].1 - 0.5 * (a[i].1 + b[i].1)).powi(2);
        den += (0.5 * (a[i].1 + b[i].1)).powi(2);
    }
    let expected = (num / den).sqrt();
    assert!(
        (l2.value - expected).abs() < 1e-9,
        "{} against {expected}",
        l2.value
    );
    assert!(
        l2.note
            .contains("interpolated between the data's heights 18 and 22 d"),
        "{}",
        l2.note
    );
}

#[test]
fn the_datas_b_p_is_weighted_by_its_errors() {
    use siloflow::compare::scores::reference_data::ReferenceDataFits;
    // variance = 2 b_p drop + 0.3 with noise of known standard error, growing with drop; the
    // weighted fit's interval comes from those errors: the bound is 5.4 of them.
    let b_p = 0.05;
    // Drops from 1 d: the fit's default start (no [compare.diffusion] here).
    let drops: Vec<f64> = (2..=40).map(|k| k as f64 * 0.5).collect();
    let errors: Vec<f64> = drops.iter().map(|d| 0.01 + 0.005 * d).collect();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let d = ReferenceData {
        diffusion: drops
            .iter()
            .zip(&errors)
            .map(|(&x, &e)| {
                let z: f64 = rng.sample(StandardNormal);
                (x, 2.0 * b_p * x + 0.3 + e * z)
            })
            .collect(),
        diffusion_se: Some(errors.clone()),
        ..ReferenceData::default()
    };
    let s = scene(&[20.0], "");
    let jobs = profile_jobs(1, || gaussian(10.0), || gaussian(10.0));
    let scored = ReferenceDataFits.score(&Outcomes::new(&s, &jobs, Some(&d)));
    let fit = find(&scored, "data", "b_p", None);
    let half = fit.ci95.unwrap();
    // The slope's standard error from the weights, independently: 1 / sqrt(sum w (x - x_w)^2).
    let w: Vec<f64> = errors.iter().map(|e| 1.0 / (e * e)).collect();
    let mx = drops.iter().zip(&w).map(|(x, w)| w * x).sum::<f64>() / w.iter().sum::<f64>();
    let sxx: f64 = drops
        .iter()
        .zip(&w)
        .map(|(x, w)| w * (x - mx).powi(2))
        .sum();
    let b_p_se = 0.5 / sxx.sqrt();
    assert!(
        (half - 1.96 * b_p_se).abs() < 1e-12,
        "{half} against {}",
        1.96 * b_p_se
    );
    assert!(
        (fit.value - b_p).abs() < SIGMAS * b_p_se,
        "{} against {b_p}",
        fit.value
    );
    assert!(fit.note.contains("weighted by variance_se"), "{}", fit.note);
    // A fit whose objective names b_p scores this family too: it names what it writes.
    let only = siloflow::compare::scores::score_only(&Outcomes::new(&s, &jobs, Some(&d)), &["b_p"]);
    assert!(
        only.scores
            .iter()
            .any(|r| r.model == "data" && r.score == "b_p"),
        "score_only(b_p) left out the data's b_p"
    );
}

/// Particles on a grid in the window, each dropping `drop` with a converging drift
/// `-0.02 (x0 - 30) drop` and lateral noise of variance `2 b_p drop`.
fn drifting(b_p: f64, replicas: usize, seed: u64) -> Vec<JobOutcome> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    (0..replicas)
        .map(|r| {
            let mut j = job(0, r);
            j.diffusion = (1..=8)
                .map(|snapshot| {
                    let mut sample = Vec::new();
                    for i in 0..20 {
                        for k in 0..40 {
                            let (x0, z0) = (20.25 + 0.5 * i as f64, 40.25 + 0.5 * k as f64);
                            let drop = 0.5 * snapshot as f64 * (1.0 + 0.01 * (x0 - 30.0).abs());
                            let noise: f64 = rng.sample(StandardNormal);
                            let dx = -0.02 * (x0 - 30.0) * drop + (2.0 * b_p * drop).sqrt() * noise;
                            sample.push(DiffusionSample { x0, z0, drop, dx });
                        }
                    }
                    sample
                })
                .collect();
            j
        })
        .collect()
}

fn b_p_of(jobs: &[JobOutcome]) -> (f64, f64) {
    let s = scene(
        &[20.0],
        "diffusion = { x = [20.0, 30.0], z = [40.0, 60.0], fit_from = 0.0 }",
    );
    // Model b (the reference) needs jobs too: give it the same samples.
    let mut all = jobs.to_vec();
    all.extend(jobs.iter().cloned().map(|mut j| {
        j.model = 1;
        j
    }));
    let scored = Diffusion.score(&Outcomes::new(&s, &all, None));
    // The snapshots feed the cell rule (the first-passage b_p has its own test, in
    // src/compare/scores/first_passage.rs).
    let b_p = find(&scored, "a", "b_p_cell", None);
    (b_p.value, b_p.ci95.unwrap_or(f64::NAN))
}

#[test]
fn drift_removal_gives_zero_diffusion_for_a_converging_deterministic_flow() {
    let (b_p, _) = b_p_of(&drifting(0.0, 4, 1));
    // Without removal the drift alone gives var x ~ (0.02 * 5 d * drop)^2: b_p of order 0.01 d.
    assert!(b_p.abs() < 1e-9, "b_p {b_p}");
}

#[test]
fn drift_removal_recovers_a_known_diffusion_at_the_experimental_level() {
    // b_p = 0.0024 b with b = 1.3 d: the experimental Peclet number.
    let known = 0.0024 * 1.3;
    let (b_p, ci) = b_p_of(&drifting(known, 4, 2));
    eprintln!("known b_p {known}: recovered {b_p} +- {ci}");
    // 4 replicas x 8 snapshots x 800 particles in 100 cells of 8 per replica: over seeds
    // 100-299 the relative error had mean -0.2 % and standard deviation 2.3 % (largest 7.6 %);
    // 5.4 standard deviations is 12.6 %, so allow 15 %.
    assert!((b_p - known).abs() < 0.15 * known, "{b_p}");
}

#[test]
fn interfaces_of_sharp_layers_have_zero_thickness_and_known_mixing_is_measured() {
    let s = scene(&[20.0], "layer_thickness = 6.0");
    // Two layers of particles on a 0.5 d grid, 0-6 d and 6-12 d, 60 d wide.
    let mut particles = Vec::new();
    for i in 0..120 {
        for k in 0..24 {
            let (x, z) = (0.25 + 0.5 * i as f64, 0.25 + 0.5 * k as f64);
            particles.push(([x, 0.0, z], [x, 0.0, z]));
        }
    }
    let mut sharp = job(0, 0);
    sharp.particles = particles.clone();
    let mut reference = job(1, 0);
    reference.particles = particles.clone();
    let scored = Mixing.score(&Outcomes::new(&s, &[sharp, reference], None));
    assert_eq!(find(&scored, "a", "interface_thickness", None).value, 0.0);
    assert_eq!(
        find(&scored, "a", "layers_distinguishable", None).value,
        1.0
    );
    // Lift every lower-layer particle of the row at z = 5.75 d by 1 d, to 6.75 d: the best
    // split of a column (1 d wide, 48 particles) is then mid-gap between the highest lower
    // particle left (5.25 d) and the lowest upper one (6.25 d), at 5.75 d, and its 2 lifted
    // particles lie 1 d above it, so the RMS wrong-side distance is sqrt(2 / 48).
    for p in particles
        .iter_mut()
        .filter(|p| (p.0[2] - 5.75).abs() < 1e-9)
    {
        p.1[2] += 1.0;
    }
    let mut mixed = job(0, 0);
    mixed.particles = particles;
    let mut reference = job(1, 0);
    reference.particles = mixed.particles.clone();
    let scored = Mixing.score(&Outcomes::new(&s, &[mixed, reference], None));
    let thickness = find(&scored, "a", "interface_thickness", None).value;
    let known = (2.0f64 / 48.0).sqrt();
    assert!((thickness - known).abs() < 1e-12, "{thickness} vs {known}");
}

#[test]
fn exact_parabolas_have_zero_spread_and_identical_paths_zero_distance() {
    let s = scene(&[20.0], "streamline_seeds = [[20.0, 50.0], [40.0, 50.0]]");
    let (xh, c) = (30.0, 2.0);
    let paths: Vec<Vec<Vec<nalgebra::Point3<f64>>>> = [20.0, 40.0]
        .iter()
        .map(|&x0: &f64| {
            let side = (x0 - xh).signum();
            let c0 = (x0 - xh).powi(2) / 50.0;
            vec![
                (0..=500)
                    .map(|k| {
                        let z = 50.0 - 0.1 * k as f64;
                        nalgebra::Point3::new(xh + side * (c0 * z).sqrt(), 0.0, z)
                    })
                    .collect(),
            ]
        })
        .collect();
    let _ = c;
    let mut a = job(0, 0);
    a.paths = paths.clone();
    let mut b = job(1, 0);
    b.paths = paths;
    let scored = StreamlineScores.score(&Outcomes::new(&s, &[a, b], None));
    let spread = find(&scored, "a", "parabola_spread", None).value;
    // The mean path is read at whole heights by linear interpolation between 0.1 d steps.
    assert!(spread < 1e-4, "spread {spread}");
    assert_eq!(find(&scored, "a", "streamline_distance", None).value, 0.0);
}

/// A parabola `x = x_h + side sqrt(c0 z)` from a seed at (x0, 50 d), shifted by `dx` (d),
/// followed down to `bottom` (d) in 0.1 d steps.
fn parabola_path(x0: f64, dx: f64, bottom: f64) -> Vec<nalgebra::Point3<f64>> {
    let xh = 30.0;
    let (side, c0) = ((x0 - xh).signum(), (x0 - xh).powi(2) / 50.0);
    (0..)
        .map(|k| 50.0 - 0.1 * k as f64)
        .take_while(|&z| z >= bottom)
        .map(|z| nalgebra::Point3::new(xh + side * (c0 * z).sqrt() + dx, 0.0, z))
        .collect()
}

#[test]
fn mean_paths_stop_where_most_tracers_have_not_arrived() {
    // Model a: four tracers per seed on the reference's parabola down to 40 d, one of them
    // going on to 10 d shifted 1 d sideways. Below 40 d only one tracer in four has crossed,
    // so the mean path ends at 40 d and the distance is 0 (taken down to 10 d it would be the
    // lone tracer's 1 d over 30 of the 40 heights, 0.75).
    let s = scene(&[20.0], "streamline_seeds = [[20.0, 50.0]]");
    let mut a = job(0, 0);
    let mut long = parabola_path(20.0, 0.0, 40.0);
    long.extend(
        parabola_path(20.0, 1.0, 10.0)
            .into_iter()
            .filter(|p| p.z < 40.0),
    );
    a.paths = vec![vec![
        long,
        parabola_path(20.0, 0.0, 40.0),
        parabola_path(20.0, 0.0, 40.0),
        parabola_path(20.0, 0.0, 40.0),
    ]];
    let mut b = job(1, 0);
    b.paths = vec![vec![parabola_path(20.0, 0.0, 0.5)]];
    let scored = StreamlineScores.score(&Outcomes::new(&s, &[a, b], None));
    let d = find(&scored, "a", "streamline_distance", None).value;
    assert!(d.abs() < 1e-12, "distance {d}");
}

#[test]
fn a_mean_path_needs_more_than_half_of_its_tracers() {
    // Of 10 tracers 6 go on below 40 d to 10 d: a majority, so the path reaches the last
    // height they cross, 11 d (39 heights, 49 to 11). Of 4 tracers 2 go on: exactly half, so
    // the path ends at the last height all four cross, 41 d (9 heights). Counted from the
    // table's rows for the model.
    let s = scene(&[20.0], "streamline_seeds = [[20.0, 50.0]]");
    for (tracers, long, heights) in [(10, 6, 39), (4, 2, 9)] {
        let mut a = job(0, 0);
        a.paths = vec![
            (0..tracers)
                .map(|k| parabola_path(20.0, 0.0, if k < long { 10.0 } else { 40.0 }))
                .collect(),
        ];
        let mut b = job(1, 0);
        b.paths = vec![vec![parabola_path(20.0, 0.0, 0.5)]];
        let scored = StreamlineScores.score(&Outcomes::new(&s, &[a, b], None));
        let rows = scored.tables[0].rows.iter().filter(|r| r[0] == "a").count();
        assert_eq!(rows, heights, "{long} of {tracers} tracers");
    }
}

#[test]
fn the_streamline_distance_has_the_jackknife_interval_of_its_replicas() {
    // Three replicas of model a, each one tracer on the reference's parabola shifted by 0.1,
    // 0.2 and 0.3 d: the mean path is 0.2 d off (distance 0.2), the leave-one-out distances
    // 0.25, 0.2 and 0.15, whose jackknife variance is (2/3)(0.05^2 + 0 + 0.05^2) = 1/300 and
    // 95 % half-width t(2) sqrt(1/300) = 4.3027 x 0.057735 = 0.24841. With one replica, none.
    let s = scene(&[20.0], "streamline_seeds = [[20.0, 50.0]]");
    let mut jobs: Vec<JobOutcome> = (0..3)
        .map(|r| {
            let mut j = job(0, r);
            j.paths = vec![vec![parabola_path(20.0, 0.1 * (r + 1) as f64, 0.5)]];
            j
        })
        .collect();
    let mut b = job(1, 0);
    b.paths = vec![vec![parabola_path(20.0, 0.0, 0.5)]];
    jobs.push(b);
    let scored = StreamlineScores.score(&Outcomes::new(&s, &jobs, None));
    let d = find(&scored, "a", "streamline_distance", None);
    assert!((d.value - 0.2).abs() < 1e-9, "distance {}", d.value);
    let ci = d.ci95.expect("three replicas give an interval");
    assert!((ci - 0.248_41).abs() < 1e-4, "half-width {ci}");
    let single = StreamlineScores.score(&Outcomes::new(&s, &jobs[2..], None));
    assert!(
        find(&single, "a", "streamline_distance", None)
            .ci95
            .is_none()
    );
}

/// A velocity map whose cells have std(v_x) = 0.3 v_z^0.7 exactly (d per step), v_z from
/// 0.001 to 1 across the cells: the log-log fit recovers the slope 0.7 whatever the unit, in
/// every replica (so the jackknife interval has zero width), and a model against an
/// identical copy of itself is at `velocity_map_l2` 0.
#[test]
fn the_temperature_slope_of_an_exact_power_law_is_its_exponent() {
    let s = scene(&[20.0], "velocity_map = { cell = 10.0, min_samples = 10 }");
    let map: Vec<[f64; 8]> = (0..60)
        .map(|k| {
            let vz = 10f64.powf(-3.0 + 3.0 * k as f64 / 59.0);
            let (x, z) = ((k % 6) as f64 * 10.0 + 5.0, (k / 6) as f64 * 10.0 + 5.0);
            [x, 0.0, z, 50.0, 0.0, vz, 0.3 * vz.powf(0.7), 0.1 * vz]
        })
        .collect();
    let jobs: Vec<JobOutcome> = (0..2)
        .flat_map(|m| (0..3).map(move |r| (m, r)))
        .map(|(m, r)| {
            let mut j = job(m, r);
            j.run.work.steps = 50;
            j.map = map.clone();
            j
        })
        .collect();
    let out = siloflow::compare::scores::velocity_map::VelocityMaps
        .score(&Outcomes::new(&s, &jobs, None));
    let get = |model: &str, score: &str| {
        out.scores
            .iter()
            .find(|x| x.model == model && x.score == score)
            .unwrap_or_else(|| panic!("no {score} of {model}"))
    };
    let slope = get("a", "temperature_slope");
    assert!((slope.value - 0.7).abs() < 1e-12, "{}", slope.value);
    let (lo, hi) = slope.interval.unwrap();
    assert!((hi - lo).abs() < 1e-9, "identical replicas: no spread");
    let l2 = get("a", "velocity_map_l2");
    assert!(l2.value.abs() < 1e-12, "{}", l2.value);
    assert!(
        out.charts
            .iter()
            .any(|(f, _)| f == "temperature_scatter.svg")
    );
}

/// The downward speed of the point-source kinematic model with b = 1 d about x_h = `xh` (d):
/// `exp(-(x - x_h)^2 / 4z) / sqrt(z)`, whose streamlines are the parabolas
/// `(x - x_h)^2 / z = const` whatever b is.
fn point_source_velocity(xh: f64, x: f64, z: f64) -> (f64, f64) {
    let v = (-(x - xh).powi(2) / (4.0 * z)).exp() / z.sqrt();
    (-v * (x - xh) / (2.0 * z), -v)
}

/// A job's particles (origin, end) still in the silo and the drained ones' origins (d).
type FlowMapParts = (Vec<([f64; 3], [f64; 3])>, Vec<[f64; 3]>);

/// One replica's flow map of the point-source flow about `xh` (d): particles on a 0.5 d grid
/// (x 5-55 d, z 1-70 d), each carried for a time in which a particle at (20 d, 50 d) falls
/// about 3 d (RK4, 0.25 steps); one that reaches z = 1 d has drained. Each end moved by
/// normal noise of sd `noise` (d) in x and z.
fn point_source_map(xh: f64, noise: f64, rng: &mut Xoshiro256PlusPlus) -> FlowMapParts {
    let (mut kept, mut drained) = (Vec::new(), Vec::new());
    let f = |p: (f64, f64)| point_source_velocity(xh, p.0, p.1);
    for i in 0..=100 {
        for k in 0..=138 {
            let o = (5.0 + 0.5 * i as f64, 1.25 + 0.5 * k as f64);
            let (mut p, h) = (o, 0.25);
            let mut out = false;
            for _ in 0..140 {
                let k1 = f(p);
                let k2 = f((p.0 + h / 2.0 * k1.0, p.1 + h / 2.0 * k1.1));
                let k3 = f((p.0 + h / 2.0 * k2.0, p.1 + h / 2.0 * k2.1));
                let k4 = f((p.0 + h * k3.0, p.1 + h * k3.1));
                p.0 += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
                p.1 += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
                if p.1 < 1.0 {
                    out = true;
                    break;
                }
            }
            if out {
                drained.push([o.0, 0.0, o.1]);
            } else {
                let (ex, ez): (f64, f64) = (rng.sample(StandardNormal), rng.sample(StandardNormal));
                kept.push(([o.0, 0.0, o.1], [p.0 + noise * ex, 0.0, p.1 + noise * ez]));
            }
        }
    }
    (kept, drained)
}

/// Model a, `replicas` flow maps of the point-source flow about `xh` with end noise `noise`
/// (d), each also holding the one tracer per seed a run would give it (3 d of the parabola);
/// model b (the reference) the exact parabolas about x = 30 d to the floor.
fn flow_map_jobs(xh: f64, noise: f64, replicas: usize, seed: u64) -> Vec<JobOutcome> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut jobs: Vec<JobOutcome> = (0..replicas)
        .map(|r| {
            let mut j = job(0, r);
            (j.particles, j.drained_origins) = point_source_map(xh, noise, &mut rng);
            j.paths = vec![
                vec![parabola_path(20.0, 0.0, 47.0)],
                vec![parabola_path(40.0, 0.0, 47.0)],
            ];
            j
        })
        .collect();
    let mut b = job(1, 0);
    b.paths = vec![
        vec![parabola_path(20.0, 0.0, 0.5)],
        vec![parabola_path(40.0, 0.0, 0.5)],
    ];
    jobs.push(b);
    jobs
}

/// Model a's table rows per seed: (seed, z, x).
fn rows_of_a(scored: &Scored) -> Vec<(usize, f64, f64)> {
    scored.tables[0]
        .rows
        .iter()
        .filter(|r| r[0] == "a")
        .map(|r| {
            (
                r[1].parse().unwrap(),
                r[2].parse().unwrap(),
                r[3].parse().unwrap(),
            )
        })
        .collect()
}

#[test]
fn a_flow_map_gives_the_streamline_over_the_descent_a_run_does_not_cover() {
    // The point-source flow's particles move about 3 d in the "run" at the seeds (20 d and
    // 40 d, 50 d up), as their one tracer each does; the flow map stitches their
    // displacements into the parabola down to where most of the particles about the path
    // have drained. Followed by its tracers alone (before issue 33 item 7's flow map), model
    // a's path would end 3 d below the seeds.
    let s = scene(&[20.0], "streamline_seeds = [[20.0, 50.0], [40.0, 50.0]]");
    let jobs = flow_map_jobs(30.0, 0.0, 1, 1);
    let scored = StreamlineScores.score(&Outcomes::new(&s, &jobs, None));
    let rows = rows_of_a(&scored);
    for seed in 0..2 {
        let heights = rows.iter().filter(|r| r.0 == seed).count();
        assert!(heights >= 35, "seed {seed}: {heights} heights of 49");
    }
    // The method's own error on an exact flow, 0.018 d (measured): the kernel's mean of a
    // curved displacement field (second order in its 1 d radius: 0.015 d by 20 d up) and,
    // near the floor, steps of up to 10 d read quadratically (up to 0.09 d at 5 d up).
    let d = find(&scored, "a", "streamline_distance", None).value;
    assert!(d < 0.03, "distance {d}");
    // Moved 0.5 d sideways, the flow's parabolas about 30.5 d: the distance is the mean gap
    // between the two parabolas over the heights the path covers, computed exactly.
    let jobs = flow_map_jobs(30.5, 0.0, 1, 1);
    let scored = StreamlineScores.score(&Outcomes::new(&s, &jobs, None));
    let rows = rows_of_a(&scored);
    let gap = |x0: f64, z: f64| {
        let side = (x0 - 30.0).signum();
        let moved = 30.5 + side * ((x0 - 30.5).powi(2) / 50.0 * z).sqrt();
        (moved - (30.0 + side * ((x0 - 30.0).powi(2) / 50.0 * z).sqrt())).abs()
    };
    let expected: f64 = [20.0, 40.0]
        .iter()
        .enumerate()
        .map(|(seed, &x0)| {
            let zs: Vec<f64> = rows.iter().filter(|r| r.0 == seed).map(|r| r.1).collect();
            zs.iter().map(|&z| gap(x0, z)).sum::<f64>() / zs.len() as f64
        })
        .sum::<f64>()
        / 2.0;
    let d = find(&scored, "a", "streamline_distance", None).value;
    assert!(
        (d - expected).abs() < 0.01,
        "distance {d}, expected {expected}"
    );
}

#[test]
fn a_noisy_flow_map_of_the_references_flow_is_near_zero_within_its_interval() {
    // Four replicas of the reference's own flow, each particle's end moved by noise of sd
    // 0.1 d in x and z. A step averages N >= 4 x 12 particles (a 1 d kernel on a 0.5 d grid),
    // so its error has sd at most 0.1 / sqrt(48) = 0.0144 d in each coordinate, and a path of
    // at most 25 steps (about 2 d each) has an error of sd at most 0.0144 sqrt(2 x 25) = 0.10
    // d at any height (the x and z errors added as if independent and never damped, though
    // the converging flow shrinks them). The distance, the mean |error| over the heights, is
    // at most the root mean square error, which exceeds 6 of those sd with probability under
    // 1.5e-7 (a chi-squared bound with one degree of freedom holds for any correlation
    // between heights), plus the method's own 0.03 d at most: so below 0.6 d, and so must
    // its interval's lower end be (measured at this seed: 0.026 d, interval 0.007-0.046).
    let s = scene(&[20.0], "streamline_seeds = [[20.0, 50.0], [40.0, 50.0]]");
    let jobs = flow_map_jobs(30.0, 0.1, 4, 7);
    let scored = StreamlineScores.score(&Outcomes::new(&s, &jobs, None));
    let d = find(&scored, "a", "streamline_distance", None);
    let (low, _) = d.interval.expect("four replicas give an interval");
    assert!(d.value < 0.6, "distance {}", d.value);
    assert!(low < 0.6, "interval from {low}");
}

#[test]
fn the_literature_rows_are_the_published_values_with_their_sources() {
    // Bazant 2006 (b of glass beads 1.3 d; b_p / b from DEM 0.0025) and Choi et al. 2004
    // (b_p / b 0.0024 in experiment), whatever the scene and its jobs.
    let s = scene(&[10.0], "");
    let scored = Literature.score(&Outcomes::new(&s, &[], None));
    assert_eq!(scored.scores.len(), 3);
    for (model, score, value, source) in [
        ("literature", "b", 1.3, "Bazant 2006"),
        ("literature", "b_p_ratio", 0.0025, "DEM: Bazant 2006"),
        (
            "literature (experiment)",
            "b_p_ratio",
            0.0024,
            "Choi et al., PRL 2004",
        ),
    ] {
        let row = find(&scored, model, score, None);
        assert_eq!(row.value, value, "{model} {score}");
        assert!(row.note.contains(source), "{model} {score}: {}", row.note);
        assert_eq!((row.ci95, row.interval), (None, None));
    }
}

#[test]
fn cost_sums_every_replicas_cpu_and_shows_the_first_replicas_counters_that_ran() {
    let s = scene(&[10.0], "");
    let mut jobs = vec![job(0, 0), job(0, 1), job(1, 0)];
    jobs[0].run.cpu_seconds = 1.5;
    jobs[0].run.work.steps = 7;
    jobs[0].run.work.void_moves = 3;
    jobs[1].run.cpu_seconds = 2.25;
    jobs[1].run.work.steps = 9;
    jobs[2].run.cpu_seconds = 0.5;
    let scored = Cost.score(&Outcomes::new(&s, &jobs, None));
    assert_eq!(scored.scores.len(), 2);
    let a = find(&scored, "a", "cpu_seconds", None);
    assert_eq!(a.value, 3.75);
    assert_eq!(a.note, "all 2 replica(s); replica 0: steps 7, void_moves 3");
    let b = find(&scored, "b", "cpu_seconds", None);
    assert_eq!(b.value, 0.5);
    assert_eq!(b.note, "all 1 replica(s); replica 0: ");
}

#[test]
fn quartiles_are_linear_between_order_statistics_and_none_past_the_censored() {
    // Order statistics 1..=5: the 25 %, 50 %, 75 % points fall on 2, 3, 4 exactly; of 1..=4
    // between them (1.75, 2.5, 3.25). NaN (still inside at the end) sorts past every value.
    assert_eq!(
        quartiles_of(&[5.0, 1.0, 4.0, 2.0, 3.0]),
        [Some(2.0), Some(3.0), Some(4.0)]
    );
    assert_eq!(
        quartiles_of(&[4.0, 3.0, 2.0, 1.0]),
        [Some(1.75), Some(2.5), Some(3.25)]
    );
    // Two of five censored: the 75 % point needs the fourth, censored; the median is the
    // third, which left.
    assert_eq!(
        quartiles_of(&[f64::NAN, 2.0, f64::NAN, 1.0, 3.0]),
        [Some(2.0), Some(3.0), None]
    );
    // The 25 % point between a left value and a censored one is none as well.
    assert_eq!(quartiles_of(&[1.0, f64::NAN]), [None, None, None]);
    assert_eq!(
        quartiles_of(&[f64::NAN, 6.0, 2.0]),
        [Some(4.0), Some(6.0), None]
    );
    // Any NaN is censored, a negative one too (x86's 0/0), which total_cmp alone would sort
    // before every number.
    assert_eq!(
        quartiles_of(&[-f64::NAN, 6.0, 2.0]),
        [Some(4.0), Some(6.0), None]
    );
    assert_eq!(
        quartiles_of(&[2.0, -f64::NAN, 1.0, 3.0, 4.0]),
        [Some(2.0), Some(3.0), Some(4.0)]
    );
}

#[test]
fn radius_bins_hold_their_releases_and_are_drawn_at_their_middle() {
    // Bins 0.5 d wide out to the largest radius 1.6 d: [0, 0.5), [0.5, 1), [1, 1.5) is empty
    // and left out, [1.5, 2).
    let values = [
        (0.1, 10.0),
        (0.4, 30.0),
        (0.2, 20.0),
        (0.6, f64::NAN),
        (1.6, 5.0),
    ];
    let bin = |from: f64, released, left, quartiles| RadiusBin {
        from,
        to: from + 0.5,
        centre: from + 0.25,
        released,
        left,
        quartiles,
    };
    assert_eq!(
        radius_bins(&values, 0.5),
        vec![
            bin(0.0, 3, 3, [Some(15.0), Some(20.0), Some(25.0)]),
            bin(0.5, 1, 0, [None, None, None]),
            bin(1.5, 1, 1, [Some(5.0), Some(5.0), Some(5.0)]),
        ]
    );
}

#[test]
fn residence_tables_pool_replicas_in_radius_bins_and_count_the_censored() {
    // Model a: two replicas releasing at 10 d (radii below 0.5 and 0.5-1 d, bins 0.5 d) and
    // one particle at 20 d; model b: one release at 10 d. Each row counts the released and
    // those that left, with the quartiles of the drained volume.
    let s = scene(
        &[10.0],
        "residence = { heights = [10.0, 20.0], radius_bin = 0.5, layer = 2.0 }",
    );
    let mut jobs = vec![job(0, 0), job(0, 1), job(1, 0)];
    jobs[0].residence = vec![
        (10.0, 0.4, 100.0),
        (10.0, 0.2, 300.0),
        (10.0, 0.6, f64::NAN),
    ];
    jobs[1].residence = vec![(10.0, 0.3, 200.0), (20.0, 0.1, 50.0), (10.0, 0.9, 400.0)];
    jobs[2].residence = vec![(10.0, 0.1, 70.0)];
    let scored = ResidenceTimes.score(&Outcomes::new(&s, &jobs, None));
    // Against the reference b (one particle at 10 d, radius 0.1: median 70 V_p), each of a's
    // replicas has the inner bin's median 200 (100 and 300 pooled in the first, 200 alone in
    // the second): residence_l2 = 130 / 70 in both; the outer bin, which b did not release
    // in, and the release at 20 d, which b has none of, are not compared; b is not scored
    // against itself.
    assert_eq!(scored.scores.len(), 1, "{:?}", scored.scores);
    let row = &scored.scores[0];
    assert_eq!(
        (row.model.as_str(), row.score.as_str(), row.height),
        ("a", "residence_l2", Some(10.0))
    );
    assert!((row.value - 130.0 / 70.0).abs() < 1e-12, "{}", row.value);
    let table = scored
        .tables
        .iter()
        .find(|t| t.name == "residence")
        .unwrap();
    let rows: Vec<Vec<&str>> = table
        .rows
        .iter()
        .map(|r| r.iter().map(|c| c.as_str()).collect())
        .collect();
    assert_eq!(
        rows,
        vec![
            vec!["a", "10", "0", "0.5", "3", "3", "150", "200", "250"],
            vec!["a", "10", "0.5", "1", "2", "1", "", "", ""],
            vec!["b", "10", "0", "0.5", "1", "1", "70", "70", "70"],
            vec!["a", "20", "0", "0.5", "1", "1", "50", "50", "50"],
        ]
    );
    // One panel per release height, each model's median line and quartile markers in its
    // own style (the second model's colour is the palette's second).
    assert_eq!(scored.charts.len(), 1);
    let (file, svg) = &scored.charts[0];
    assert_eq!(file, "residence.svg");
    for text in [
        "released at z = 10 d",
        "released at z = 20 d",
        "a median",
        "a quartiles",
        "b median",
        "#d62728",
    ] {
        assert!(svg.contains(text), "{text} not drawn");
    }
    assert!(scored.captions[0].1.contains("radius bins of 0.5 d"));
    // No release table, no output.
    let none = ResidenceTimes.score(&Outcomes::new(&scene(&[10.0], ""), &jobs, None));
    assert!(none.tables.is_empty() && none.charts.is_empty());
}

/// A scene of void models `a` and `b` and a CKM `c`, with `compare_extra` in `[compare]`.
fn three_models(compare_extra: &str) -> Scene {
    let text = format!(
        "version = 1\nseed = 1\n[silo]\nwidth = 60.0\nheight = 100.0\norifice = {{ type = \"slot\", width = 6.0 }}\n[[model]]\ntype = \"void\"\nname = \"a\"\nlattice = \"triangular\"\n[[model]]\ntype = \"void\"\nname = \"b\"\nlattice = \"triangular\"\n[[model]]\ntype = \"ckm\"\nname = \"c\"\nb = 1.0\n[[probe]]\ntype = \"velocity_profile\"\nheights = [10.0]\n[run]\ndrained = 100.0\n[compare]\n{compare_extra}\n"
    );
    Scene::parse(&text, "harness.toml", "harness").unwrap()
}

#[test]
fn each_model_is_scored_against_its_own_reference_never_itself() {
    // No reference named: the first CKM (c) for every model but itself.
    let s = three_models("");
    let o = Outcomes::new(&s, &[], None);
    assert_eq!(o.reference, Some(2));
    assert_eq!(
        [o.reference_of(0), o.reference_of(1), o.reference_of(2)],
        [Some(2), Some(2), None]
    );
    // A named reference, and a model's own: a against b, b and c against a.
    let s = three_models("reference = \"a\"\nmodel_references = { a = \"b\" }");
    let o = Outcomes::new(&s, &[], None);
    assert_eq!(o.reference, Some(0));
    assert_eq!(
        [o.reference_of(0), o.reference_of(1), o.reference_of(2)],
        [Some(1), Some(0), Some(0)]
    );
}

#[test]
fn a_models_mean_profile_averages_its_replicas_bin_by_bin() {
    let s = scene(&[10.0], "");
    let mut jobs = vec![job(0, 0), job(0, 1), job(1, 0)];
    jobs[0].profiles = vec![(10.0, vec![(0.5, 1.0), (1.5, 4.0)])];
    jobs[1].profiles = vec![(10.0, vec![(0.5, 3.0), (1.5, 2.0)])];
    jobs[2].profiles = vec![(10.0, vec![(0.5, 7.0), (1.5, 9.0)])];
    let o = Outcomes::new(&s, &jobs, None);
    assert_eq!(o.of(0).len(), 2);
    assert_eq!(o.of(0)[1].replica, 1);
    assert_eq!(o.mean_profile(0, 0), vec![(0.5, 2.0), (1.5, 3.0)]);
    assert_eq!(o.mean_profile(1, 0), vec![(0.5, 7.0), (1.5, 9.0)]);
    assert!(siloflow::compare::scores::mean_profile(&[], 0).is_empty());
}

#[test]
fn score_rows_carry_their_mean_and_student_t_interval() {
    let mut scored = Scored::default();
    // Replicas 1, 2, 3: mean 2, sd 1, half-width t(2) / sqrt 3 = 4.302653 / 1.732051.
    scored.push("a", "x", Some(5.0), &[1.0, 2.0, 3.0], "note");
    let half = 4.302652729749464 / 3f64.sqrt();
    let row = &scored.scores[0];
    assert_eq!(
        (row.value, row.height, row.note.as_str()),
        (2.0, Some(5.0), "note")
    );
    let ci = row.ci95.unwrap();
    assert!((ci - half).abs() < 1e-9, "{ci}");
    let (lo, hi) = row.interval.unwrap();
    assert!((lo - (2.0 - half)).abs() < 1e-12 && (hi - (2.0 + half)).abs() < 1e-12);
    // One replica: no interval.
    scored.push("a", "y", None, &[4.0], "");
    assert_eq!((scored.scores[1].value, scored.scores[1].ci95), (4.0, None));
    assert_eq!(scored.scores[1].interval, None);
    // An asymmetric estimate keeps its interval and has no half-width.
    scored.push_estimate(
        "b",
        "z",
        None,
        stats::Estimate {
            value: 1.0,
            interval: Some((0.0, 3.0)),
        },
        "e",
    );
    let row = &scored.scores[2];
    assert_eq!((row.model.as_str(), row.score.as_str()), ("b", "z"));
    assert_eq!((row.ci95, row.interval), (None, Some((0.0, 3.0))));
    scored.push_value("c", "w", None, 2.0, Some(0.5), "");
    assert_eq!(scored.scores[3].interval, Some((1.5, 2.5)));
}

#[test]
fn a_scenes_needs_are_its_families_and_only_named_families_score() {
    use siloflow::compare::scores::{needs, score_all, score_only};
    use siloflow::model::Needs;
    let plain = scene(&[10.0], "");
    let with_residence = scene(&[10.0], "residence = { heights = [20.0] }");
    assert!(!needs(&plain).contains(Needs::MAP));
    assert!(needs(&plain).contains(Needs::VELOCITY));
    assert!(needs(&with_residence).contains(Needs::TRACERS | Needs::MAP));
    assert!(needs(&with_residence).contains(Needs::VELOCITY));
    let mut jobs = vec![job(0, 0), job(1, 0)];
    for j in jobs.iter_mut() {
        j.profiles = vec![(10.0, gaussian(4.0))];
    }
    let o = Outcomes::new(&plain, &jobs, None);
    let only = score_only(&o, &["cpu_seconds"]);
    assert_eq!(only.scores.len(), 2);
    assert!(only.scores.iter().all(|s| s.score == "cpu_seconds"));
    let all = score_all(&o);
    for name in ["cpu_seconds", "mean_flow_l2", "b_fit"] {
        assert!(all.scores.iter().any(|s| s.score == name), "{name}");
    }
    assert!(all.scores.iter().any(|s| s.model == "literature"));
}

/// The data's own b and b_p, read as the models' are: exact CKM profiles at b = 1.3 d at two
/// heights or more give the data's b_fit 1.3 (none from one height alone); an exact variance
/// line 2 x 0.05 x drop + 0.3 gives b_p 0.05 by the plain line fit, without errors and with
/// an error of 0 among them (no error bar: not the weighted fit).
#[test]
fn the_datas_b_fit_and_unweighted_b_p_are_the_known_values() {
    use siloflow::compare::scores::reference_data::ReferenceDataFits;
    let heights = [2.0, 4.0, 8.0];
    let s = scene(&heights, "");
    let b = 1.3;
    let mut jobs = Vec::new();
    for m in 0..2 {
        let mut j = job(m, 0);
        j.profiles = heights
            .iter()
            .map(|&h| (h, ckm_profile(&s, b, h)))
            .collect();
        jobs.push(j);
    }
    let profiles = data(&heights, 0.01, |h| ckm_profile(&s, b, h));
    let scored = ReferenceDataFits.score(&Outcomes::new(&s, &jobs, Some(&profiles)));
    let fitted = find(&scored, "data", "b_fit", None).value;
    assert!((fitted - b).abs() < 1e-6 * b, "data b_fit {fitted}");
    let one = data(&heights[..1], 0.01, |h| ckm_profile(&s, b, h));
    let scored = ReferenceDataFits.score(&Outcomes::new(&s, &jobs, Some(&one)));
    assert!(
        !scored
            .scores
            .iter()
            .any(|r| r.model == "data" && r.score == "b_fit")
    );
    let drops: Vec<f64> = (2..=20).map(|k| k as f64 * 0.5).collect();
    let line: Vec<(f64, f64)> = drops.iter().map(|&x| (x, 0.1 * x + 0.3)).collect();
    let mut with_zero = vec![0.01; drops.len()];
    with_zero[3] = 0.0;
    for se in [None, Some(with_zero)] {
        let d = ReferenceData {
            diffusion: line.clone(),
            diffusion_se: se,
            ..ReferenceData::default()
        };
        let scored = ReferenceDataFits.score(&Outcomes::new(&s, &jobs, Some(&d)));
        let fit = find(&scored, "data", "b_p", None);
        assert!((fit.value - 0.05).abs() < 1e-12, "data b_p {}", fit.value);
        assert!(!fit.note.contains("weighted"), "{}", fit.note);
    }
}
