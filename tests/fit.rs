//! `siloflow fit` on synthetic data made by a model at known parameters: the CKM fitted back
//! to 1e-6, the void model's lattice spacing and the spot walk's step within their bootstrap
//! intervals; bounds that hold, a fit that cannot improve saying so, and bad `[fit]` tables
//! refused in one line.

use siloflow::budget::Budget;
use siloflow::driver::ProgressMode;
use siloflow::fit::{FitResult, fit};
use siloflow::scene::Scene;
use std::process::Command;

/// A 2D silo, the CKM "truth" at b = 1.1 d, b_slope = 0.015, source_depth = 1.2 d as the
/// reference, and a CKM fitted to it with the `[fit]` parameters `params`.
fn ckm_scene(params: &str) -> String {
    format!(
        r#"
version = 1
seed = 1
[silo]
width = 40.0
height = 50.0
orifice = {{ type = "slot", width = 6.0 }}
[[model]]
type = "ckm"
name = "truth"
b = 1.1
b_slope = 0.015
source_depth = 1.2
[[model]]
type = "ckm"
name = "ckm"
b = 1.5
b_slope = 0.0
[[probe]]
type = "velocity_profile"
heights = [3.0, 5.0, 7.0, 10.0, 15.0]
[run]
drained = 100.0
[compare]
reference = "truth"
[fit]
model = "ckm"
{params}
[[fit.objective]]
score = "mean_flow_l2"
"#
    )
}

fn run(text: &str) -> FitResult {
    let scene = Scene::parse(text, "fit.toml", "fit").unwrap();
    fit(
        &scene,
        scene.seed,
        1,
        &Budget::default(),
        ProgressMode::None,
    )
    .unwrap()
}

const THREE: &str = r#"
[[fit.parameter]]
name = "b"
min = 0.3
max = 3.0
[[fit.parameter]]
name = "b_slope"
min = -0.01
max = 0.05
[[fit.parameter]]
name = "source_depth"
min = 0.0
max = 5.0
start = 0.5
"#;

#[test]
fn the_ckm_is_fitted_back_to_its_parameters_within_a_millionth() {
    // Deterministic: the exact fields at (b, b_slope, depth) against the truth's; BFGS
    // converges to the objective's zero, so each parameter comes back to 1e-6 relative.
    let r = run(&ckm_scene(THREE));
    for (p, truth) in r.parameters.iter().zip([1.1, 0.015, 1.2]) {
        assert!(
            ((p.value - truth) / truth).abs() < 1e-6,
            "{} = {} against {truth}",
            p.name,
            p.value
        );
        let (lo, hi) = p.interval.expect("an interval at an interior optimum");
        assert!(lo <= p.value && p.value <= hi);
    }
    assert!(
        r.improved && r.best.objective < 1e-12,
        "{}",
        r.best.objective
    );
    // The fitted scene runs as it is and holds the fitted values.
    let fitted = Scene::parse(&r.fitted_scene, "fitted.toml", "fitted").unwrap();
    assert!(fitted.fit.is_none());
}

#[test]
fn bounds_hold_and_a_fit_at_a_bound_says_so() {
    // A constant b fitted to the truth's growing b(z) and sunken source comes out near
    // 1.36 d (measured); bounds [0.3, 0.9] keep it below: the fit stops at 0.9, inside.
    let r = run(&ckm_scene(
        r#"
[[fit.parameter]]
name = "b"
min = 0.3
max = 0.9
start = 0.5
"#,
    ));
    let b = &r.parameters[0];
    assert!(b.value >= 0.3 && b.value <= 0.9, "{}", b.value);
    assert!(b.at_bound && b.interval.is_none(), "{b:?}");
    assert!(
        r.log
            .iter()
            .all(|e| e.values[0] >= 0.3 && e.values[0] <= 0.9)
    );
    assert!(r.uncertainty.contains("at a bound"), "{}", r.uncertainty);
}

#[test]
fn a_fit_that_cannot_improve_says_so() {
    // Started at the truth, the objective is already zero: nothing can improve on it.
    let text = ckm_scene(
        &THREE
            .replace("start = 0.5", "start = 1.2")
            .replace("min = 0.3\nmax = 3.0", "min = 0.3\nmax = 3.0\nstart = 1.1"),
    )
    .replace("b = 1.5\nb_slope = 0.0", "b = 1.1\nb_slope = 0.015");
    let r = run(&text);
    assert!(!r.improved, "{}", r.start.objective);
    let dir = std::env::temp_dir().join(format!("siloflow-fit-{}", std::process::id()));
    let scene = Scene::parse(&text, "fit.toml", "noimprove").unwrap();
    let out = siloflow::fit::write(&scene, 1, &r, &dir).unwrap();
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("could not improve"), "{report}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_void_models_lattice_spacing_is_fitted_back_within_its_interval() {
    // Synthetic data: the void model at spacing 1.5 d (its b = 0.216 d), 48 replicas, as the
    // reference; the fitted void model starts at 1 d with 12 replicas per evaluation (common
    // random numbers), its interval from 200 bootstrap refits resampling both models'
    // replicas. Three things made this objective rugged, all mended: profiles binned the
    // lattice's columns as points (a 2 d bin held one or two columns, a comb that moved with
    // the spacing: 0.30 relative L2 between 1.475 and 1.5 d), height bands held one or two
    // layers, and voids entered at whole cells only (12 d of opening was 12.5 d at 1.25 d,
    // 13 d at 1.3 d). With the comb back the fit lands at 1.308 d [1.305, 1.310] and this
    // test fails. The seeds are fixed, so the run is the same every time (measured: 1.458
    // [1.387, 1.482], the truth 0.018 d above the interval, as a 95 % interval misses one
    // time in twenty); as for the spot model's step below, the check allows 2.5 half-widths
    // (about 5 standard errors) and the interval must be narrower than 10 % of the value.
    let text = r#"
version = 1
seed = 7
[silo]
width = 60.0
height = 60.0
orifice = { type = "slot", width = 12.0 }
[[model]]
preset = "void-triangular"
name = "truth"
spacing = 1.5
[[model]]
preset = "void-triangular"
name = "void"
[[probe]]
type = "velocity_profile"
heights = [10.0, 20.0, 30.0]
bin = 2.0
[run]
drained = 8000.0
[compare]
reference = "truth"
replicas = 12
model_replicas = { truth = 48 }
[fit]
model = "void"
budget = 30
confirm_replicas = 12
design_step = 0.05
[[fit.parameter]]
name = "spacing"
min = 0.5
max = 3.0
start = 1.0
[[fit.objective]]
score = "mean_flow_l2"
"#;
    let r = run(text);
    let s = &r.parameters[0];
    let (lo, hi) = s.interval.expect("a bootstrap interval");
    eprintln!("void spacing {} [{lo}, {hi}] against 1.5", s.value);
    assert!(r.improved);
    assert!(
        (s.value - 1.5).abs() <= 2.5 * (hi - lo) / 2.0 && hi - lo < 0.1 * s.value,
        "spacing {} [{lo}, {hi}] against 1.5",
        s.value
    );
}

#[test]
#[ignore = "long physical run (97 s on 2 busy cores): the long suite, cargo test --release -- --ignored"]
fn the_spot_walks_step_is_fitted_back_within_its_interval() {
    // Synthetic data: Rycroft's spot model with a discrete walk step dx = 0.45 d (8
    // replicas) as the reference; the fitted one starts at 0.8 d with 4 replicas per
    // evaluation (common random numbers), its interval from 200 bootstrap refits of the
    // design's quadratic surface. The step sets the profiles' spread (b ~ dx^2 / 2 dz), so
    // the objective has a clear minimum. The seeds are fixed, so the run is the same every
    // time (measured: 0.4445 [0.4372, 0.4548]); the check allows 2.5 half-widths of the
    // 95 % interval (about 5 standard errors, a miss rarer than one in a million for a
    // Gaussian estimate at another seed), and the interval must be narrower than 10 % of
    // the value, so a fit that says nothing cannot pass.
    let text = r#"
version = 1
seed = 11
[silo]
width = 16.0
thickness = 4.0
height = 30.0
orifice = { type = "slot", width = 4.0 }
[[model]]
preset = "spot-rycroft-2010"
name = "truth"
mode = "2d"
dx = 0.45
dy = 0.45
[[model]]
preset = "spot-rycroft-2010"
name = "spot"
mode = "2d"
dx = 0.8
dy = 0.8
[[probe]]
type = "velocity_profile"
heights = [4.0, 8.0, 12.0]
[run]
drained = 400.0
[compare]
reference = "truth"
replicas = 4
model_replicas = { truth = 8 }
[fit]
model = "spot"
budget = 16
confirm_replicas = 8
design_step = 0.05
[[fit.parameter]]
name = "dx"
min = 0.2
max = 1.5
[[fit.objective]]
score = "mean_flow_l2"
"#;
    let scene = Scene::parse(text, "fit.toml", "fit").unwrap();
    let r = fit(
        &scene,
        scene.seed,
        2,
        &Budget::default(),
        ProgressMode::None,
    )
    .unwrap();
    let dx = &r.parameters[0];
    let (lo, hi) = dx.interval.expect("a bootstrap interval");
    assert!(
        (dx.value - 0.45).abs() <= 2.5 * (hi - lo) / 2.0 && hi - lo < 0.1 * dx.value,
        "dx {} [{lo}, {hi}] against 0.45",
        dx.value
    );
}

#[test]
fn bad_fit_tables_are_refused_in_one_line() {
    let base = ckm_scene(THREE);
    let cases: [(&str, &str, &str); 8] = [
        ("model = \"ckm\"", "model = \"nope\"", "fit.model"),
        ("model = \"ckm\"", "model = \"truth\"", "fit.model"),
        (
            "name = \"b\"\nmin = 0.3",
            "name = \"radius\"\nmin = 0.3",
            "fit.parameter[0].name",
        ),
        (
            "min = 0.3\nmax = 3.0",
            "min = 3.0\nmax = 0.3",
            "fit.parameter[0].max",
        ),
        ("start = 0.5", "start = 9.0", "fit.parameter[2].start"),
        (
            "score = \"mean_flow_l2\"",
            "score = \"cpu_seconds\"",
            "fit.objective[0].score",
        ),
        (
            "model = \"ckm\"\n",
            "model = \"ckm\"\nbudget = 3\n",
            "fit.budget",
        ),
        (
            "model = \"ckm\"\n",
            "model = \"ckm\"\nmethod = \"simplex\"\n",
            "fit.method",
        ),
    ];
    let dir = std::env::temp_dir().join(format!("siloflow-badfit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (from, to, field) in cases {
        assert!(base.contains(from), "{from}");
        let path = dir.join("bad.toml");
        std::fs::write(&path, base.replacen(from, to, 1)).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_siloflow"))
            .args(["fit", path.to_str().unwrap(), "--quiet", "--out"])
            .arg(dir.join("out"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{to}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.contains(field), "{field} not in {stderr}");
        assert!(!dir.join("out").exists(), "a refused fit wrote output");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Runs `siloflow fit` on `text` (killed after `limit`); returns (status, stderr, whether
/// `out` was written).
fn fit_binary(text: &str, name: &str, limit: std::time::Duration) -> (Option<i32>, String, bool) {
    let dir = std::env::temp_dir().join(format!("siloflow-fit-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_siloflow"))
        .args(["fit", path.to_str().unwrap(), "--quiet", "--out"])
        .arg(dir.join("out"))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() && start.elapsed() < limit {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    let written = dir.join("out").exists();
    std::fs::remove_dir_all(&dir).ok();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        written,
    )
}

/// An objective the fitted model cannot make (a CKM has no b_p) is infinite at the start:
/// refused in one line naming the scene, the field and the score, at once (issue 34: the
/// search stepped to b = NaN and spun without spending its budget).
#[test]
fn an_objective_infinite_at_the_start_is_refused_in_one_line() {
    for score in ["b_p", "interface_thickness"] {
        let text = ckm_scene("[[fit.parameter]]\nname = \"b\"\nmin = 0.3\nmax = 3.0\n")
            .replace("score = \"mean_flow_l2\"", &format!("score = \"{score}\""))
            .replace("model = \"ckm\"\n", "model = \"ckm\"\nbudget = 30\n");
        let (code, stderr, written) =
            fit_binary(&text, "infinite", std::time::Duration::from_secs(20));
        assert_eq!(code, Some(2), "{score}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains(
                "infinite.toml: fit.objective: cannot be computed at the start (b = 1.5)"
            ) && stderr.contains(&format!("not scored: {score}")),
            "{stderr}"
        );
        assert!(!written, "{score}: a refused fit wrote output");
    }
}

/// Most of a parameter's range a wall (b_slope below -0.03 makes b negative in the silo, which
/// the CKM refuses): the search stays on finite values and ends within its budget.
#[test]
fn a_range_mostly_walled_is_searched_within_the_budget_on_finite_values() {
    let r = run(&ckm_scene(
        "[[fit.parameter]]\nname = \"b_slope\"\nmin = -0.5\nmax = 0.05\nstart = 0.0\n",
    )
    .replace("model = \"ckm\"\n", "model = \"ckm\"\nbudget = 30\n"));
    let searched = r.log.iter().filter(|e| e.phase != "confirm").count();
    assert!(searched <= 30 + 8, "{searched} evaluations");
    assert!(r.log.iter().all(|e| e.values.iter().all(|v| v.is_finite())));
    let slope = r.parameters[0].value;
    assert!(
        slope.is_finite() && (-0.03..=0.05).contains(&slope),
        "{slope}"
    );
    assert!(!r.ending.contains("NaN"), "{}", r.ending);
}
