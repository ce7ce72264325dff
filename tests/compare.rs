//! The comparison driver on the shipped scenes: bands hold, the models' known differences
//! show, threads do not change the result, and a mean-flow-only scene skips the rest.

use siloflow::Scene;
use siloflow::compare::{self, Comparison, bands};
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::path::Path;

fn scene_text(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("comparisons")
            .join(name),
    )
    .unwrap()
}

/// The band failures, one a line.
fn list(failures: &[bands::BandFailure]) -> String {
    failures.iter().map(|f| format!("\n{f}")).collect()
}

fn value(c: &Comparison, model: &str, score: &str) -> (f64, f64) {
    let s = c
        .get(model, score, None)
        .unwrap_or_else(|| panic!("{model} {score}"));
    (s.value, s.ci95.unwrap_or(0.0))
}

/// Every score the comparison reported is one a band may name (`scene::SCORE_NAMES`), so the
/// list bands are checked against cannot fall behind the families.
fn assert_known_scores(c: &Comparison) {
    for s in &c.scores {
        assert!(
            siloflow::scene::SCORE_NAMES.contains(&s.score.as_str()),
            "score {:?} of {} is missing from SCORE_NAMES",
            s.score,
            s.model
        );
    }
}

#[test]
fn thesis_2d_holds_its_bands_and_shows_the_known_differences() {
    let scene = Scene::parse(&scene_text("thesis-2d.toml"), "thesis-2d.toml", "thesis-2d").unwrap();
    let c = compare::compare(&scene, scene.seed, 2, false).unwrap();
    assert_known_scores(&c);
    let failures = bands::failures(&scene, &c, 2).unwrap();
    assert!(failures.is_empty(), "{}", list(&failures));
    let (void_ratio, void_ci) = value(&c, "void", "b_p_ratio");
    let (spot_ratio, spot_ci) = value(&c, "spot", "b_p_ratio");
    let (void_thick, _) = value(&c, "void", "interface_thickness");
    let (spot_thick, _) = value(&c, "spot", "interface_thickness");
    eprintln!(
        "b_p / b: void {void_ratio:.3} +- {void_ci:.3}, spot {spot_ratio:.4} +- {spot_ci:.4}; interface thickness void {void_thick:.3} d, spot {spot_thick:.3} d (ratio {:.1})",
        void_thick / spot_thick
    );
    assert!((0.5..2.0).contains(&void_ratio));
    assert!(spot_ratio < 0.05);
    assert!(
        void_thick >= 5.0 * spot_thick,
        "void {void_thick} vs spot {spot_thick}"
    );
    // The continuum model predicts no particle diffusion: it says so instead of a number.
    let ckm = c.get("ckm", "b_p", None).unwrap();
    assert!(ckm.value.is_nan() && ckm.note.starts_with("not predicted"));
    assert!(
        c.report.contains("| ckm | b_p |  | not predicted |"),
        "{}",
        c.report
    );
    for file in [
        "profile_20.svg",
        "layers.svg",
        "streamlines.svg",
        "diffusion.svg",
    ] {
        assert!(
            c.charts
                .iter()
                .any(|(f, svg)| f == file && svg.starts_with("<svg")),
            "{file}"
        );
    }
}

/// The thesis scene made small: narrower, lower, fewer replicas, less drained.
fn small_thesis(extra: &str) -> Scene {
    let text = scene_text("thesis-2d.toml")
        .replace("width = 45.0", "width = 25.0")
        .replace("height = 90.0", "height = 40.0")
        .replace("drained = 2000.0", "drained = 300.0")
        .replace("heights = [10.0, 20.0, 40.0]", "heights = [10.0, 20.0]")
        .replace("model_replicas = { void = 32 }", "model_replicas = { void = 3 }")
        .replace("replicas = 4", "replicas = 2")
        .replace("diffusion = { x = [17.5, 27.5], z = [40.0, 88.0], fit_from = 1.0 }", "diffusion = { x = [8.0, 17.0], z = [20.0, 38.0], fit_from = 1.0 }")
        .replace("streamline_seeds = [[12.0, 3.5, 50.0], [17.0, 3.5, 50.0], [28.0, 3.5, 50.0], [33.0, 3.5, 50.0]]", "streamline_seeds = [[8.0, 3.5, 30.0], [17.0, 3.5, 30.0]]");
    let text = match text.find("[[compare.band]]") {
        Some(i) => text[..i].to_string(),
        None => text,
    };
    Scene::parse(&format!("{text}\n{extra}"), "small.toml", "small").unwrap()
}

#[test]
fn threads_do_not_change_the_result() {
    let scene = small_thesis("");
    let one = compare::compare(&scene, 11, 1, false).unwrap();
    let two = compare::compare(&scene, 11, 2, false).unwrap();
    assert_eq!(one.scores.len(), two.scores.len());
    for (a, b) in one.scores.iter().zip(&two.scores) {
        assert_eq!(
            (a.model.as_str(), a.score.as_str()),
            (b.model.as_str(), b.score.as_str())
        );
        if !a.score.contains("cpu") {
            assert_eq!(
                a.value.to_bits(),
                b.value.to_bits(),
                "{} {}",
                a.model,
                a.score
            );
        }
    }
    for (a, b) in one
        .tables
        .iter()
        .zip(&two.tables)
        .filter(|(a, _)| a.name != "scores")
    {
        assert_eq!(a, b, "{}", a.name);
    }
}

/// Jobs start largest first by their model's estimated work (the spot replicas first), ties
/// in job order, and come back in the order asked for whatever the order they ran in (asked
/// for in reverse here, on two threads).
#[test]
fn jobs_start_largest_first_and_come_back_in_the_order_asked() {
    use siloflow::compare::jobs;
    let scene = small_thesis("");
    let list = jobs::job_list(&scene);
    let all: Vec<usize> = (0..list.len()).collect();
    let order = jobs::start_order(&scene, &list, &all);
    let work = |slot: usize| scene.footprints[list[slot].0].updates();
    assert!(
        order
            .windows(2)
            .all(|w| work(w[0]) > work(w[1]) || (work(w[0]) == work(w[1]) && w[0] < w[1]))
    );
    let kinds: Vec<&str> = order
        .iter()
        .map(|&s| scene.models[list[s].0].kind())
        .collect();
    assert_eq!(kinds[..2], ["spot", "spot"], "{order:?}");
    let reversed: Vec<usize> = all.iter().rev().copied().collect();
    let outcomes = jobs::run_jobs(
        &scene,
        11,
        2,
        siloflow::driver::ProgressMode::None,
        compare::scores::needs(&scene),
        &reversed,
    )
    .unwrap();
    let got: Vec<(usize, usize)> = outcomes.iter().map(|o| (o.model, o.replica)).collect();
    let asked: Vec<(usize, usize)> = reversed.iter().map(|&i| list[i]).collect();
    assert_eq!(got, asked);
}

/// The scene without its mixing, diffusion and streamline scores (mean flow only).
fn mean_flow_only(scene: &Scene) -> Scene {
    let mut mean = scene.clone();
    mean.compare.layer_thickness = None;
    mean.compare.diffusion = None;
    mean.compare.streamline_seeds = None;
    mean.compare.bands.clear();
    mean
}

/// Every score of `a` that `b` also has, with `b`'s value.
fn shared_scores(a: &Comparison, b: &Comparison) -> Vec<(String, f64, f64)> {
    a.scores
        .iter()
        .filter(|s| s.score != "cpu_seconds")
        .filter_map(|s| {
            b.get(&s.model, &s.score, s.height).map(|t| {
                (
                    format!("{} {} {:?}", s.model, s.score, s.height),
                    s.value,
                    t.value,
                )
            })
        })
        .collect()
}

#[test]
fn skipping_never_changes_a_result() {
    // What a mean-flow-only scene skips (tracers, paths, layers, diffusion windows; the CKM
    // marches only to the top height) leaves every model's evolution as it was, so every
    // score the two scenes share is the same bit for bit, on the small thesis scene and on
    // every cheap shipped scene.
    // The far-field scene at a tenth of its drainage: the property is step by step, so a
    // shorter run tests it as well (the whole scene cost 35 s a compare).
    let mut scenes = vec![small_thesis("")];
    for name in ["diffusion.toml", "vm-limit.toml", "ckm-far-field.toml"] {
        let scene = shipped_scene(name);
        scenes.push(if name == "ckm-far-field.toml" {
            let text = scene.text.replace("drained = 20000.0", "drained = 2000.0");
            assert_ne!(text, scene.text, "the far-field scene's drainage moved");
            Scene::parse(&text, &scene.file, &scene.name).unwrap()
        } else {
            scene
        });
    }
    for full in &scenes {
        let mean_only = mean_flow_only(full);
        // Two threads: a comparison is the same on any number (threads_do_not_change_the_result).
        let everything = compare::compare(full, 5, 2, false).unwrap();
        let mean = compare::compare(&mean_only, 5, 2, false).unwrap();
        let shared = shared_scores(&mean, &everything);
        assert!(
            shared.iter().any(|s| s.0.contains("mean_flow_l2")),
            "{}",
            full.name
        );
        for (what, skipped, kept) in &shared {
            assert!(
                skipped.to_bits() == kept.to_bits(),
                "{}: {what}: {skipped} skipping vs {kept}",
                full.name
            );
        }
        let work = |c: &Comparison, kind: &str| {
            c.runs
                .iter()
                .filter(|r| r.2.kind == kind)
                .map(|r| r.2.work)
                .fold((0, 0), |a, w| (a.0 + w.tracer_steps, a.1 + w.spot_moves))
        };
        // The CKM integrates no tracers when nothing follows them; a moving packing's spots
        // all rise to the top, skipping or not.
        assert_eq!(work(&mean, "ckm").0, 0);
        assert_eq!(work(&mean, "spot").1, work(&everything, "spot").1);
        assert!(
            mean.get("void", "interface_thickness", None).is_none()
                && mean.get("spot", "b_p", None).is_none()
        );
    }
}

#[test]
fn frozen_spots_retire_early_without_changing_the_mean_flow() {
    // In a frozen packing spots above the top height plus their range move nothing anyone
    // looks at, so retiring them is exact in distribution (the random stream then differs):
    // every profile bin agrees within the bound a false failure crosses once in a million
    // runs of the whole test: the difference over its standard error (each estimated from 8
    // replicas) is near Student t with 14 degrees of freedom, and the bound is its
    // 1 - 1e-6 / (2 bins) point (Bonferroni over the bins).
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/good/spot-frozen-velocity.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let with = |retire: bool| {
        // Long enough (300 steps of 0.2 d) for spots to pass the top height in a 30 d silo.
        let extra = format!("{text}\n[compare]\nreplicas = 8\n")
            .replace("drained = 30.0", "drained = 300.0");
        let extra = extra.replace(
            "type = \"spot\"",
            &format!("type = \"spot\"\nretire_early = {retire}"),
        );
        let scene = Scene::parse(&extra, "frozen.toml", "frozen").unwrap();
        compare::compare(&scene, 3, 1, false).unwrap()
    };
    let (early, kept) = (with(true), with(false));
    let moves = |c: &Comparison| c.runs.iter().map(|r| r.2.work.spot_moves).sum::<u64>();
    assert!(
        moves(&early) < moves(&kept),
        "{} vs {}",
        moves(&early),
        moves(&kept)
    );
    let profiles = |c: &Comparison| -> Vec<(f64, f64)> {
        let t = c.tables.iter().find(|t| t.name == "profiles").unwrap();
        t.rows
            .iter()
            .map(|r| (r[3].parse().unwrap(), r[4].parse().unwrap_or(0.0)))
            .collect()
    };
    let (a, b) = (profiles(&early), profiles(&kept));
    assert_eq!(a.len(), b.len());
    // ci95 / t(7, 0.975) is each bin's standard error.
    let t = |dof: f64, p: f64| StudentsT::new(0.0, 1.0, dof).unwrap().inverse_cdf(p);
    let t95 = t(7.0, 0.975);
    let bound = t(14.0, 1.0 - 1e-6 / (2.0 * a.len() as f64));
    for (k, (p, q)) in a.iter().zip(&b).enumerate() {
        let se = ((p.1 / t95).powi(2) + (q.1 / t95).powi(2)).sqrt();
        assert!(
            (p.0 - q.0).abs() <= bound * se + 1e-12,
            "bin {k}: {} vs {} (se {se})",
            p.0,
            q.0
        );
    }
}

fn shipped_scene(name: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("comparisons")
        .join(name);
    Scene::load(&path).unwrap()
}

fn shipped(name: &str) -> (Scene, Comparison) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("comparisons")
        .join(name);
    let scene = Scene::load(&path).unwrap();
    let c = compare::compare(&scene, scene.seed, 2, false).unwrap();
    assert_known_scores(&c);
    (scene, c)
}

#[test]
#[ignore = "long physical run (68 s on 2 busy cores): the long suite, cargo test --release -- --ignored"]
fn far_field_diffusion_mixing_and_vm_limit_scenes_hold_their_bands() {
    for name in [
        "ckm-far-field.toml",
        "diffusion.toml",
        "mixing-layers.toml",
        "vm-limit.toml",
    ] {
        let (scene, c) = shipped(name);
        assert!(!scene.compare.bands.is_empty(), "{name} has no bands");
        let failures = bands::failures(&scene, &c, 2).unwrap();
        assert!(failures.is_empty(), "{name}: {}", list(&failures));
    }
}

#[test]
fn reference_data_is_scored_like_a_model() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/good/compare-data.toml");
    let scene = Scene::load(&path).unwrap();
    let c = compare::compare(&scene, scene.seed, 1, false).unwrap();
    assert_known_scores(&c);
    // The data are this model's exact profile in another unit: distance zero to round-off.
    let same = c.get("same-b", "data_l2", Some(20.0)).unwrap().value;
    let other = c.get("other-b", "data_l2", Some(20.0)).unwrap().value;
    assert!(same < 1e-12, "{same}");
    assert!(other > 0.1, "{other}");
    let b_p = c.get("data", "b_p", None).unwrap().value;
    assert!((b_p - 0.00286).abs() < 1e-12, "{b_p}");
    let b = c.get("data", "b_fit", None).unwrap().value;
    assert!((b - c.get("same-b", "b_fit", None).unwrap().value).abs() < 1e-9);
}

#[test]
fn a_bad_reference_data_file_is_named() {
    let dir = std::env::temp_dir().join(format!("siloflow-bad-data-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("profiles.csv"), "height,x,v\n10,0.5,fast\n").unwrap();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/good/compare-data.toml"),
    )
    .unwrap();
    let text = text.replace("../../data/glass-beads-profile", &dir.display().to_string());
    let scene = Scene::parse(&text, "bad.toml", "bad").unwrap();
    let err = compare::compare(&scene, 1, 1, false)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("profiles.csv") && err.contains("line 2: expected 3 finite numbers"),
        "{err}"
    );
}

/// The mean profile and its standard error per bin of `model` at `height`, from the
/// comparison's `profiles` table (95 % Student-t half-widths over `replicas` replicas).
fn profile_with_errors(
    c: &Comparison,
    model: &str,
    height: f64,
    replicas: usize,
) -> Vec<(f64, f64, f64)> {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    let t95 = StudentsT::new(0.0, 1.0, (replicas - 1) as f64)
        .unwrap()
        .inverse_cdf(0.975);
    let table = c.tables.iter().find(|t| t.name == "profiles").unwrap();
    table
        .rows
        .iter()
        .filter(|r| r[0] == model && r[1].parse::<f64>().unwrap() == height)
        .map(|r| {
            let v = |k: usize| r[k].parse::<f64>().unwrap();
            (v(2), v(3), v(4) / t95)
        })
        .collect()
}

/// The one-in-a-million upper point of a distance score `d` (`mean_flow_l2`) whose 95 %
/// interval comes from `df` degrees of freedom: the interval gives the squared distance's
/// standard error (`high^2 = D^2 + t95 se` exactly when the estimate `D^2 >= 0`; when it is
/// negative the value is 0 and this se is an overestimate, so the bound is conservative), and
/// the bound is the squared distance plus `t(df, 1 - 5e-7)` of them.
fn one_in_a_million_upper_bound(d: &siloflow::compare::Score, df: f64) -> f64 {
    let t = |p: f64| StudentsT::new(0.0, 1.0, df).unwrap().inverse_cdf(p);
    let (_, high) = d.interval.expect("a distance with an interval");
    let squared = d.value * d.value;
    let se = (high * high - squared) / t(0.975);
    (squared + t(1.0 - 5e-7) * se).sqrt()
}

#[test]
#[ignore = "long physical run (181 s on 2 busy cores): the long suite, cargo test --release -- --ignored"]
fn relaxation_leaves_the_mean_flow_and_the_order_of_b_p_over_b() {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/relaxation-flow.toml");
    let scene = Scene::load(&path).unwrap();
    let c = compare::compare(&scene, scene.seed, 2, false).unwrap();
    let replicas = scene.compare.replicas;
    // Far from the walls: bins whose centres are 3 d or more from both side walls.
    let (lo, hi) = (3.0, scene.silo.width() - 3.0);
    let mut tests = Vec::new();
    let mut largest_relative = 0.0f64;
    for &h in &[6.0, 10.0] {
        let a = profile_with_errors(&c, "unrelaxed", h, replicas);
        let b = profile_with_errors(&c, "relaxed", h, replicas);
        for (p, q) in a.iter().zip(&b) {
            if p.0 >= lo && p.0 <= hi {
                tests.push((h, p.0, (q.1 - p.1) / (p.2 * p.2 + q.2 * q.2).sqrt()));
                largest_relative = largest_relative.max((q.1 - p.1).abs() / p.1);
            }
        }
    }
    // Each bin's difference over its standard error is Welch's t with at least replicas - 1
    // degrees of freedom (the smaller of the two samples'), so bounding every |t| by the
    // two-sided quantile at 1e-6 / (number of bins) makes a false failure rarer than 1e-6 over
    // all bins together (Bonferroni), whatever the correlation between bins.
    let alpha = 1e-6 / tests.len() as f64;
    let critical = StudentsT::new(0.0, 1.0, (replicas - 1) as f64)
        .unwrap()
        .inverse_cdf(1.0 - alpha / 2.0);
    let chi2: f64 = tests.iter().map(|t| t.2 * t.2).sum();
    eprintln!(
        "relaxed - unrelaxed profiles, {} bins far from the walls: sum of t^2 = {chi2:.1}, largest |t| = {:.2} (bound {critical:.1})",
        tests.len(),
        tests.iter().map(|t| t.2.abs()).fold(0.0, f64::max)
    );
    for (h, x, t) in &tests {
        assert!(t.abs() < critical, "height {h} d, x = {x} d: t = {t}");
    }
    // That bound is lenient (|t| up to 10 passes), and the sum of t^2 (81 at this seed, where
    // about 20 is expected if the flows were equal) shows that relaxation does change
    // the flow a little: it sharpens the profile. How much, as a distance: the debiased
    // relative L2 of the relaxed model's expected profile from the unrelaxed one's
    // (`mean_flow_l2`, the scene's reference), bounded above by its one-in-a-million upper
    // point: its 95 % interval gives the squared distance's standard error, and the bound is
    // the squared distance plus t(15, 1 - 5e-7) of them. Rycroft et al. 2006 found relaxation
    // to leave the mean flow close to the unrelaxed one; this holds it within 15 % (measured:
    // 0.051 and 0.076 at 6 and 10 d, upper bounds 0.082 and 0.104).
    for h in [6.0, 10.0] {
        let d = c.get("relaxed", "mean_flow_l2", Some(h)).unwrap();
        let (low, high) = d.interval.expect("16 replicas give an interval");
        let upper = one_in_a_million_upper_bound(d, (replicas - 1) as f64);
        eprintln!(
            "relaxed from unrelaxed at {h} d: {} in [{low}, {high}]; one-in-a-million upper bound {upper:.3}",
            d.value
        );
        assert!(
            upper < 0.15,
            "relaxation changed the mean flow at {h} d by up to {upper}"
        );
    }
    eprintln!("largest relative bin difference far from the walls: {largest_relative:.3}");
    // b_p / b: the same order of magnitude with and without relaxation.
    let (unrelaxed, _) = value(&c, "unrelaxed", "b_p_ratio");
    let (relaxed, _) = value(&c, "relaxed", "b_p_ratio");
    eprintln!("b_p / b: unrelaxed {unrelaxed:.4}, relaxed {relaxed:.4}");
    assert!(
        (0.1..10.0).contains(&(relaxed / unrelaxed)),
        "b_p / b: unrelaxed {unrelaxed}, relaxed {relaxed}"
    );
    // And relaxation did run, after every move.
    let work = &c.get("relaxed", "cpu_seconds", None).unwrap().note;
    assert!(work.contains("relaxations"), "{work}");
}

#[test]
fn relaxation_keeps_packings_physical_and_the_probe_reports_it() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/packing-small.toml");
    let scene = Scene::load(&path).unwrap();
    let c = compare::compare(&scene, scene.seed, 2, false).unwrap();
    assert_known_scores(&c);
    let b = |m: &str| value(&c, m, "badness").0;
    let (none, tenth, every) = (b("unrelaxed"), b("relaxed-1-in-10"), b("relaxed"));
    eprintln!("B: none {none:.3e}, 1 in 10 {tenth:.3e}, every move {every:.3e}");
    // The random fills start free of overlaps, and each relaxation rate cuts B by orders of
    // magnitude (measured at this seed: 0.19, 8.8e-5, 1.4e-6).
    for m in ["unrelaxed", "relaxed-1-in-10", "relaxed"] {
        assert!(
            value(&c, m, "badness_start").0 < 1e-6,
            "{m} starts with overlaps"
        );
        let kept = value(&c, m, "kept").0;
        assert!(kept > 0.0 && kept < 1.0, "{m}: kept {kept}");
        let phi = value(&c, m, "solid_fraction_start").0;
        assert!((0.55..0.64).contains(&phi), "{m}: solid fraction {phi}");
    }
    assert!(none > 0.05, "unrelaxed B {none}");
    assert!(
        tenth < none / 100.0 && every < tenth / 10.0,
        "{none} {tenth} {every}"
    );
    // With relaxation after every move g(r) is empty below 0.99 d in the interior, and hardly
    // a pair anywhere is that close; without it, many are.
    assert_eq!(value(&c, "relaxed", "g_max_below_0.99").0, 0.0);
    assert!(value(&c, "relaxed", "close_pairs").0 < 0.01);
    assert!(value(&c, "unrelaxed", "close_pairs").0 > 0.5);
    for chart in ["badness.svg", "g_r.svg", "solid_fraction.svg"] {
        assert!(c.charts.iter().any(|(name, _)| name == chart), "{chart}");
    }
    for table in ["packing_series", "g_r", "solid_fraction_map"] {
        assert!(c.tables.iter().any(|t| t.name == table), "{table}");
    }
}

/// The striped schedule moves spots in an order fixed by stripes and colours rather than the
/// shuffle alone; in law it should be the serial model. Both schedules of the relaxed Rycroft
/// spot, 12 replicas each on their own random packings (tests/data/stripes-flow.toml): every
/// profile bin far from the walls agrees within Welch's t at one in a million (Bonferroni
/// over the bins, as in `relaxation_leaves_the_mean_flow_and_the_order_of_b_p_over_b`), the
/// striped mean flow lies within 10 % of the serial one by its one-in-a-million upper bound,
/// and b_p agrees within its jackknife errors at one in a million (measured at this seed: sum
/// of t^2 23.8 over 30 bins, upper bounds 0.046-0.064, b_p t = 0.04). The b_p bound is
/// lenient: a first design, one round of stripes a step, gave b_p 7-9 % low (t about -2 at
/// 16 replicas), which it would not have caught (BENCHMARKS.md); that it records every move is
/// `striped_runs_are_the_same_on_any_number_of_threads`'s to check (profiles are normalised).
#[test]
#[ignore = "long physical run (184 s on 2 busy cores): the long suite, cargo test --release -- --ignored"]
fn the_striped_schedule_has_the_serial_schedules_mean_flow_and_b_p() {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/stripes-flow.toml");
    let scene = Scene::load(&path).unwrap();
    let c = compare::compare(&scene, scene.seed, 2, false).unwrap();
    let replicas = scene.compare.replicas;
    let t = |p: f64| {
        StudentsT::new(0.0, 1.0, (replicas - 1) as f64)
            .unwrap()
            .inverse_cdf(p)
    };
    let (lo, hi) = (3.0, scene.silo.width() - 3.0);
    let mut tests = Vec::new();
    for &h in &[6.0, 12.0, 18.0] {
        let a = profile_with_errors(&c, "serial", h, replicas);
        let b = profile_with_errors(&c, "stripes", h, replicas);
        for (p, q) in a.iter().zip(&b) {
            if p.0 >= lo && p.0 <= hi {
                tests.push((h, p.0, (q.1 - p.1) / (p.2 * p.2 + q.2 * q.2).sqrt()));
            }
        }
    }
    let critical = t(1.0 - 1e-6 / tests.len() as f64 / 2.0);
    let chi2: f64 = tests.iter().map(|t| t.2 * t.2).sum();
    eprintln!(
        "stripes - serial profiles, {} bins: sum of t^2 = {chi2:.1}, largest |t| = {:.2} (bound {critical:.1})",
        tests.len(),
        tests.iter().map(|t| t.2.abs()).fold(0.0, f64::max)
    );
    for (h, x, t) in &tests {
        assert!(t.abs() < critical, "height {h} d, x = {x} d: t = {t}");
    }
    for h in [6.0, 12.0, 18.0] {
        let d = c.get("stripes", "mean_flow_l2", Some(h)).unwrap();
        let (low, high) = d.interval.expect("12 replicas give an interval");
        let upper = one_in_a_million_upper_bound(d, (replicas - 1) as f64);
        eprintln!(
            "stripes from serial at {h} d: {} in [{low}, {high}]; one-in-a-million upper bound {upper:.3}",
            d.value
        );
        assert!(
            upper < 0.10,
            "the schedules' mean flows differ at {h} d by up to {upper}"
        );
    }
    let (serial, serial_ci) = value(&c, "serial", "b_p");
    let (stripes, stripes_ci) = value(&c, "stripes", "b_p");
    let se = (serial_ci.powi(2) + stripes_ci.powi(2)).sqrt() / t(0.975);
    let z = (stripes - serial) / se;
    eprintln!(
        "b_p: serial {serial:.5} +- {serial_ci:.5}, stripes {stripes:.5} +- {stripes_ci:.5}: t = {z:.2}"
    );
    assert!(z.abs() < t(1.0 - 5e-7), "b_p: t = {z}");
}

/// b_fit in a wedge hopper fits against the CKM on the hopper's own walls: a CKM run at b
/// reports b (within 1e-3: the run's grid meets its tolerance, the fit's has 128 cells
/// across). Fitted against a box's exact solution instead, as before the shapes, the same
/// runs read 0.61 for 0.8 and 0.97 for 2.0.
#[test]
fn b_fit_recovers_a_ckms_b_on_a_wedge_hoppers_walls() {
    let text = r#"
version = 1
seed = 1
[silo]
shape = "wedge"
width = 30.0
height = 40.0
half_angle = 30.0
orifice = { type = "slot", width = 6.0 }
[[model]]
type = "ckm"
name = "slow"
b = 0.8
[[model]]
type = "ckm"
name = "fast"
b = 2.0
[[probe]]
type = "velocity_profile"
heights = [3.0, 5.0, 10.0, 15.0]
[run]
drained = 10.0
"#;
    let scene = Scene::parse(text, "wedge.toml", "wedge").unwrap();
    let c = compare::compare(&scene, scene.seed, 2, false).unwrap();
    for (model, b) in [("slow", 0.8), ("fast", 2.0)] {
        let (fitted, _) = value(&c, model, "b_fit");
        assert!(
            (fitted - b).abs() < 1e-3 * b,
            "{model}: b_fit {fitted} for b = {b}"
        );
    }
}
