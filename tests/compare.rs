//! The comparison driver on the shipped scenes: bands hold, the models' known differences
//! show, threads do not change the result, and a mean-flow-only scene skips the rest.

use siloflow::Scene;
use siloflow::compare::{self, Comparison};
use std::path::Path;
use std::time::Instant;

fn scene_text(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("comparisons")
            .join(name),
    )
    .unwrap()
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
    let violations = c.band_violations(&scene);
    assert!(violations.is_empty(), "{violations:#?}");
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

#[test]
fn mean_flow_only_skips_tracers_paths_and_layers() {
    let full = small_thesis("");
    let text = full.text.clone();
    let keep_until = text.find("[compare]").unwrap();
    let mean_only = Scene::parse(
        &format!("{}\n[compare]\nreplicas = 2\n", &text[..keep_until]),
        "mean.toml",
        "mean",
    )
    .unwrap();
    let timed = |scene: &Scene| {
        let t = Instant::now();
        let c = compare::compare(scene, 5, 1, false).unwrap();
        (c, t.elapsed().as_secs_f64())
    };
    let (everything, t_full) = timed(&full);
    let (mean, t_mean) = timed(&mean_only);
    let work = |c: &Comparison, name: &str| {
        c.runs
            .iter()
            .filter(|r| r.2.name == name)
            .map(|r| r.2.work)
            .fold((0, 0), |a, w| (a.0 + w.tracer_steps, a.1 + w.spot_moves))
    };
    // The CKM integrates no tracers when nothing follows them.
    assert!(work(&everything, "ckm").0 > 0);
    assert_eq!(work(&mean, "ckm").0, 0);
    // Velocity-only spots retire above the highest requested height plus their radius.
    assert!(
        work(&mean, "spot").1 < work(&everything, "spot").1,
        "{:?} vs {:?}",
        work(&mean, "spot"),
        work(&everything, "spot")
    );
    assert!(
        mean.get("void", "interface_thickness", None).is_none()
            && mean.get("spot", "b_p", None).is_none()
    );
    eprintln!(
        "mean flow only: {t_mean:.2} s, everything: {t_full:.2} s, ratio {:.2}; spot moves {} vs {}",
        t_full / t_mean,
        work(&mean, "spot").1,
        work(&everything, "spot").1
    );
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
fn far_field_diffusion_mixing_and_vm_limit_scenes_hold_their_bands() {
    for name in [
        "ckm-far-field.toml",
        "diffusion.toml",
        "mixing-layers.toml",
        "vm-limit.toml",
    ] {
        let (scene, c) = shipped(name);
        assert!(!scene.compare.bands.is_empty(), "{name} has no bands");
        let violations = c.band_violations(&scene);
        assert!(violations.is_empty(), "{name}: {violations:#?}");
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

#[test]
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
    // That bound is lenient (|t| up to 10 passes), and the sum of t^2 (208 at this seed, where
    // about 23 is expected if the flows were equal) shows that relaxation does change the flow
    // a little: it sharpens the profile. How much, directly: the largest relative difference of
    // the mean profiles far from the walls (measured: see the line printed above), held below
    // 15 %, which a real change of the mean flow would break and the replica noise (2-4 % a
    // bin) cannot reach at this fixed seed.
    eprintln!("largest relative difference far from the walls: {largest_relative:.3}");
    assert!(
        largest_relative < 0.15,
        "relaxation changed the mean flow by {largest_relative}"
    );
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
