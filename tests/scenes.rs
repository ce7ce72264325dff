//! Scene files through the binary: every good scene runs and writes its files; every bad one
//! prints exactly the line in its `.expected` file, exits with status 2 and leaves no output
//! (run with `--max-memory 4G`, so that memory refusals read the same on every machine).
//! Then the command line's own refusals (scene files, `--out`, `--threads`), signals, the
//! output layout, the stop reason and plain progress (stale staging: `tests/staging.rs`).

use std::path::{Path, PathBuf};
use std::process::Command;

fn siloflow() -> Command {
    Command::new(env!("CARGO_BIN_EXE_siloflow"))
}

fn scenes(kind: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/scenes")
        .join(kind);
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("siloflow-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn bad_scenes_give_their_exact_message_and_exit_2() {
    let bad = scenes("bad");
    assert!(bad.len() >= 10);
    for scene in bad {
        let out = scratch("bad");
        let result = siloflow()
            .arg("run")
            .arg(&scene)
            .arg("--out")
            .arg(&out)
            .args(["--quiet", "--max-memory", "4G"])
            .output()
            .unwrap();
        let expected = std::fs::read_to_string(scene.with_extension("expected")).unwrap();
        let expected = expected
            .trim_end()
            .replace("BAD", &scene.display().to_string());
        let stderr = String::from_utf8(result.stderr).unwrap();
        assert_eq!(stderr.trim_end(), expected, "{}", scene.display());
        assert_eq!(
            stderr.lines().count(),
            1,
            "one line for {}",
            scene.display()
        );
        assert_eq!(result.status.code(), Some(2), "{}", scene.display());
        assert_eq!(
            std::fs::read_dir(&out).unwrap().count(),
            0,
            "output left behind by {}",
            scene.display()
        );
    }
}

#[test]
fn good_scenes_run_and_write_their_tables() {
    for scene in scenes("good") {
        let out = scratch("good");
        let result = siloflow()
            .arg("run")
            .arg(&scene)
            .arg("--out")
            .arg(&out)
            .arg("--quiet")
            .output()
            .unwrap();
        assert!(
            result.status.success(),
            "{}: {}",
            scene.display(),
            String::from_utf8_lossy(&result.stderr)
        );
        let dir = PathBuf::from(String::from_utf8(result.stdout).unwrap().trim());
        let manifest = std::fs::read_to_string(dir.join("manifest.toml")).unwrap();
        assert!(manifest.contains("program = \"siloflow"), "{manifest}");
        let profiles = std::fs::read_to_string(dir.join("profiles.csv")).unwrap();
        assert!(profiles.starts_with("model,height [d],x [d]"));
        assert!(!profiles.contains("NaN") && !profiles.contains("inf"));
        // Only the run's directory: nothing partial or old beside it.
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1);
    }
}

#[test]
fn a_failed_run_leaves_the_earlier_result_in_place() {
    let out = scratch("keep");
    let good = out.join("scene.toml");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/good/ckm-slot-2d.toml"),
    )
    .unwrap();
    std::fs::write(&good, format!("name = \"kept\"\n{text}")).unwrap();
    assert!(
        siloflow()
            .arg("run")
            .arg(&good)
            .arg("--out")
            .arg(&out)
            .arg("--quiet")
            .status()
            .unwrap()
            .success()
    );
    let before = std::fs::read_to_string(out.join("kept/run/profiles.csv")).unwrap();
    // The same scene name, failing during model setup (after parsing succeeded).
    let failing = text.replace("method = \"crank-nicolson\"", "method = \"explicit\"");
    std::fs::write(&good, format!("name = \"kept\"\n{failing}")).unwrap();
    let status = siloflow()
        .arg("run")
        .arg(&good)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .status()
        .unwrap();
    assert_eq!(status.code(), Some(2));
    assert_eq!(
        std::fs::read_to_string(out.join("kept/run/profiles.csv")).unwrap(),
        before
    );
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        names.iter().all(|n| !n.starts_with('.')),
        "leftovers: {names:?}"
    );
}

#[test]
fn same_seed_same_files() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/good/ckm-rect-3d.toml");
    let run = |name: &str| {
        let out = scratch(name);
        assert!(
            siloflow()
                .arg("run")
                .arg(&scene)
                .arg("--out")
                .arg(&out)
                .arg("--quiet")
                .status()
                .unwrap()
                .success()
        );
        (
            std::fs::read(out.join("rect3d/run/profiles.csv")).unwrap(),
            std::fs::read(out.join("rect3d/run/tracers.csv")).unwrap(),
        )
    };
    assert_eq!(run("det-a"), run("det-b"));
}

mod random_invalid {
    use super::*;
    use proptest::prelude::*;

    /// A valid scene with one field broken in one of several ways, and the field the error
    /// line must name.
    fn broken(case: usize, value: f64) -> (String, &'static str) {
        let good = |silo: &str, model: &str| {
            format!(
                "version = 1\nseed = 1\n[silo]\n{silo}\n[[model]]\n{model}\n[[probe]]\ntype = \"velocity_profile\"\nheights = [5.0]\n[run]\ndrained = 5.0\n"
            )
        };
        let silo = "width = 20.0\nheight = 30.0\norifice = { type = \"slot\", width = 4.0 }";
        let ckm = "type = \"ckm\"\nb = 1.0";
        match case {
            0 => (
                good(
                    &format!(
                        "width = {}\nheight = 30.0\norifice = {{ type = \"slot\", width = 4.0 }}",
                        -value
                    ),
                    ckm,
                ),
                "silo.width",
            ),
            1 => (
                good(
                    &format!(
                        "width = 20.0\nheight = {}\norifice = {{ type = \"slot\", width = 4.0 }}",
                        -value
                    ),
                    ckm,
                ),
                "silo.height",
            ),
            2 => (
                good(
                    &format!(
                        "width = 20.0\nheight = 30.0\norifice = {{ type = \"slot\", width = {} }}",
                        20.0 + value
                    ),
                    ckm,
                ),
                "silo.orifice.width",
            ),
            3 => (
                good(silo, &format!("type = \"ckm\"\nb = {}", -value)),
                "model[0].b",
            ),
            4 => (
                good(
                    silo,
                    &format!(
                        "type = \"spot\"\nradius = 1.0\nalpha = {}\ndz = 0.1\nb = 1.0",
                        1.0 + value
                    ),
                ),
                "model[0].alpha",
            ),
            5 => (
                good(
                    silo,
                    &format!(
                        "type = \"void\"\nlattice = \"triangular\"\nkappa = 0\nregime = \"steady\"\n# {value}"
                    ),
                ),
                "model[0].kappa",
            ),
            _ => (
                good(silo, &format!("type = \"ckm\"\nb = 1.0\ndz = {}", -value)),
                "model[0].dz",
            ),
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(21))]
        #[test]
        fn invalid_scenes_exit_2_with_one_line_naming_the_field(case in 0usize..7, value in 0.5f64..100.0) {
            let (text, field) = broken(case, value);
            let dir = scratch(&format!("inv-{case}"));
            let scene = dir.join("scene.toml");
            std::fs::write(&scene, text).unwrap();
            let out = dir.join("out");
            let result = siloflow().arg("run").arg(&scene).arg("--out").arg(&out).arg("--quiet").output().unwrap();
            let stderr = String::from_utf8(result.stderr).unwrap();
            prop_assert_eq!(result.status.code(), Some(2), "{}", stderr);
            prop_assert_eq!(stderr.trim_end().lines().count(), 1);
            prop_assert!(stderr.contains(&format!(": {field}: ")), "{} does not name {}", stderr, field);
            prop_assert!(!out.exists() || std::fs::read_dir(&out).unwrap().count() == 0);
        }
    }
}

#[test]
fn every_shipped_comparison_bench_and_test_scene_loads() {
    // Long shipped scenes (packing.toml) are not run by the suite; they must at least load.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut checked = 0;
    for dir in ["comparisons", "tests/data", "benches/scenes"] {
        for entry in std::fs::read_dir(root.join(dir)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                if let Err(e) = siloflow::Scene::load(&path) {
                    panic!("{}: {e}", path.display());
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 10, "only {checked} scenes found");
}

/// The scene text of `tests/scenes/good/NAME`.
fn good(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/scenes/good")
            .join(name),
    )
    .unwrap()
}

/// Runs siloflow with `args`; returns (exit code, stdout, stderr).
fn run_cli(args: &[&std::ffi::OsStr]) -> (Option<i32>, String, String) {
    let out = siloflow().args(args).output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Asserts one line on standard error, exit 2, and that the line ends with `tail`.
fn refused(args: &[&std::ffi::OsStr], tail: &str) {
    let (code, _, stderr) = run_cli(args);
    assert_eq!(code, Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.trim_end().ends_with(tail),
        "{stderr:?} does not end with {tail:?}"
    );
}

fn os<S: AsRef<std::ffi::OsStr> + ?Sized>(s: &S) -> &std::ffi::OsStr {
    s.as_ref()
}

#[test]
fn scene_file_problems_are_bad_input() {
    let dir = scratch("files");
    let out = dir.join("out");
    let missing = dir.join("missing.toml");
    refused(
        &[os("run"), os(&missing), os("--out"), os(&out)],
        "missing.toml: no such scene file",
    );
    refused(
        &[os("compare"), os(&dir), os("--out"), os(&out)],
        ": is a directory, not a scene file",
    );
    // A 50 MB scene took 46 s and 2.6 GB before it was refused; over 1 MiB it is not read.
    let big = dir.join("big.toml");
    let mut text = good("ckm-slot-2d.toml");
    text.push_str(&format!("# {}\n", "x".repeat(2 << 20)));
    std::fs::write(&big, &text).unwrap();
    refused(
        &[os("run"), os(&big), os("--out"), os(&out)],
        &format!(
            "big.toml: is {} bytes, more than a scene file's limit of 1048576 (1 MiB)",
            text.len()
        ),
    );
    assert!(!out.exists());
}

#[test]
fn an_unwritable_out_is_refused_before_any_work_naming_the_folder_given() {
    let dir = scratch("unwritable");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, good("ckm-slot-2d.toml")).unwrap();
    // A file where a folder should be: unwritable even for root.
    let blocker = dir.join("blocker");
    std::fs::write(&blocker, "").unwrap();
    let out = blocker.join("out");
    let given = out.display().to_string();
    for command in ["run", "compare"] {
        let started = std::time::Instant::now();
        let (code, _, stderr) = run_cli(&[
            os(command),
            os(&scene),
            os("--out"),
            os(&out),
            os("--quiet"),
        ]);
        assert_eq!(code, Some(2), "{stderr}");
        assert_eq!(
            stderr.trim_end(),
            format!(
                "siloflow: --out {given}: {} is not a folder, so the results cannot be written there",
                blocker.display()
            )
        );
        assert!(started.elapsed().as_secs() < 5);
    }
}

#[test]
fn threads_zero_is_refused_and_too_many_are_clamped_to_the_jobs() {
    let dir = scratch("threads");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, good("ckm-slot-2d.toml")).unwrap();
    let out = dir.join("out");
    refused(
        &[
            os("compare"),
            os(&scene),
            os("--out"),
            os(&out),
            os("--threads"),
            os("0"),
        ],
        "--threads: must be at least 1 (got 0)",
    );
    let (code, _, stderr) = run_cli(&[
        os("compare"),
        os(&scene),
        os("--out"),
        os(&out),
        os("--threads"),
        os("10000"),
        os("--progress"),
        os("none"),
    ]);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(
        stderr.contains("--threads 10000 is more than the scene's 3 jobs: using 3"),
        "{stderr}"
    );
}

#[test]
fn bad_reference_data_is_refused_before_the_jobs() {
    let dir = scratch("refdata");
    let text = good("compare-data.toml");
    let cases = [
        (
            "empty",
            "height,x,v\n",
            "holds no data: give profiles.csv (height,x,v) or diffusion.csv (drop,variance) rows",
        ),
        (
            "elsewhere",
            "height,x,v\n33,0.5,1.0\n33,1.5,2.0\n",
            "its profile heights (33 d) reach no velocity-profile height of the scene (10, 20 d): none matches and none lies between two of them, so it would be unused",
        ),
        (
            "bracketing-nothing",
            "height,x,v\n21,0.5,1.0\n21,1.5,1.0\n33,0.5,1.0\n33,1.5,1.0\n",
            "its profile heights (21, 33 d) reach no velocity-profile height of the scene (10, 20 d): none matches and none lies between two of them, so it would be unused",
        ),
        (
            "negative-error",
            "height,x,v,v_se\n10,0.5,1.0,-0.1\n",
            "line 2: expected 4 finite numbers, v_se >= 0",
        ),
        (
            "wrong-header",
            "height,x,v,sigma\n10,0.5,1.0,0.1\n",
            "header must be height,x,v or height,x,v,v_se (got height,x,v,sigma)",
        ),
        // Data that would be passed over without a word (issue 34): refused, saying why.
        (
            "negative-v",
            "height,x,v\n10,0.5,-1.0\n10,1.5,-2.0\n",
            "its profile at height 10 d carries no downward flux (v integrates to -1.500000): v is the downward speed, positive; a DEM's v_z (negative downward) must be given as -v_z",
        ),
        (
            "zero-v",
            "height,x,v\n10,0.5,0\n10,1.5,0\n20,0.5,1\n20,1.5,1\n",
            "its profile at height 10 d has v = 0 at every point: no flux to normalise by",
        ),
        (
            "one-point",
            "height,x,v\n10,0.5,1.0\n20,0.5,1.0\n",
            "its profile at height 10 d has one point: a profile needs v at two x positions at least",
        ),
        (
            "duplicate",
            "height,x,v\n10,0.5,1.0\n10,1.5,2.0\n10,0.5,3.0\n",
            "line 4: height 10 d, x 0.5 d again (first on line 2): each point once",
        ),
        (
            "beside",
            "height,x,v\n10,50,1.0\n10,51,2.0\n",
            "its profile at height 10 d lies at x = 50 to 51 d, outside the silo (x = 0 to 40 d): x is measured from the silo's left wall",
        ),
    ];
    for (name, profiles, tail) in cases {
        let data = dir.join(name);
        std::fs::create_dir_all(&data).unwrap();
        std::fs::write(data.join("profiles.csv"), profiles).unwrap();
        let scene = dir.join(format!("{name}.toml"));
        std::fs::write(&scene, text.replace("../../data/glass-beads-profile", name)).unwrap();
        let out = dir.join("out");
        refused(
            &[
                os("compare"),
                os(&scene),
                os("--out"),
                os(&out),
                os("--quiet"),
            ],
            tail,
        );
        assert!(!out.exists());
    }
}

/// A scene that runs for many seconds: a steady void model and ten million particle volumes.
fn long_scene(dir: &Path) -> PathBuf {
    let scene = dir.join("long.toml");
    std::fs::write(
        &scene,
        "version = 1\nseed = 1\n[silo]\nwidth = 60.0\nheight = 100.0\norifice = { type = \"slot\", width = 6.0 }\n[[model]]\ntype = \"void\"\nlattice = \"triangular\"\n[[probe]]\ntype = \"velocity_profile\"\nheights = [20.0]\n[run]\ndrained = 1e7\n",
    )
    .unwrap();
    scene
}

#[test]
fn sigint_and_sigterm_stop_the_run_with_their_status_and_leave_nothing() {
    let dir = scratch("signals");
    let scene = long_scene(&dir);
    for (signal, status) in [("-INT", 130), ("-TERM", 143)] {
        let out = dir.join(format!("out{signal}"));
        let child = siloflow()
            .args([os("run"), os(&scene), os("--out"), os(&out), os("--quiet")])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(700));
        let killed = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let result = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert_eq!(result.status.code(), Some(status), "{stderr}");
        assert!(stderr.contains("stopped by SIG"), "{stderr}");
        let left: Vec<_> = std::fs::read_dir(&out)
            .map(|d| d.map(|e| e.unwrap().path()).collect())
            .unwrap_or_default();
        assert!(left.is_empty(), "left behind: {left:?}");
    }
}

#[test]
fn run_and_compare_keep_each_others_results() {
    let dir = scratch("layout");
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        format!("name = \"both\"\n{}", good("ckm-slot-2d.toml")),
    )
    .unwrap();
    let out = dir.join("out");
    let go = |command: &str| {
        let (code, stdout, stderr) = run_cli(&[
            os(command),
            os(&scene),
            os("--out"),
            os(&out),
            os("--quiet"),
        ]);
        assert_eq!(code, Some(0), "{stderr}");
        assert_eq!(PathBuf::from(stdout.trim()), out.join("both").join(command));
    };
    go("compare");
    go("run");
    assert!(out.join("both/compare/report.md").exists());
    assert!(out.join("both/compare/scores.csv").exists());
    go("compare");
    assert!(out.join("both/run/profiles.csv").exists());
    let mut names: Vec<String> = std::fs::read_dir(out.join("both"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["compare", "run"]);
}

#[test]
fn a_run_stopped_by_max_steps_says_so_and_plain_progress_reaches_a_pipe() {
    let dir = scratch("maxsteps");
    let scene = dir.join("scene.toml");
    let text = good("ckm-slot-2d.toml");
    let drained = text
        .lines()
        .find(|l| l.starts_with("drained"))
        .unwrap()
        .to_string();
    std::fs::write(
        &scene,
        format!(
            "name = \"m\"\n{}",
            text.replace(&drained, "drained = 1000.0\nmax_steps = 40")
        ),
    )
    .unwrap();
    let out = dir.join("out");
    // Standard error is a pipe here: progress comes as plain lines by default.
    let (code, _, stderr) = run_cli(&[os("run"), os(&scene), os("--out"), os(&out)]);
    assert_eq!(code, Some(0), "{stderr}");
    let manifest = std::fs::read_to_string(out.join("m/run/manifest.toml")).unwrap();
    assert!(manifest.contains("stop = \"MaxSteps\""), "{manifest}");
    // Three models, a line each every 10 % (of the step cap, which comes first).
    let tenths = stderr.lines().filter(|l| l.contains(" % (")).count();
    assert_eq!(tenths, 30, "{stderr}");
    assert!(
        stderr.contains("exact: 100 % (40 of 1000 V_p drained, 40 steps"),
        "{stderr}"
    );
}

#[test]
fn a_comparison_whose_dump_does_not_fit_fails_before_any_model_runs() {
    // tests/scenes/bad/dem-outside-wedge.toml (a dump outside the wedge's walls) compared with
    // a spot model beside it: the DEM job runs first, alone, so the one line is the dump's and
    // no other model has begun (it would print a progress line: before the data jobs ran
    // first, the spot and CKM jobs, the larger, started first and ran to their end).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("tests/scenes/bad/dem-outside-wedge.toml"))
        .unwrap()
        .replace(
            "../../data/dem-small/dump.gz",
            &root
                .join("tests/data/dem-small/dump.gz")
                .display()
                .to_string(),
        )
        + "\n[[model]]\npreset = \"spot-rycroft-2010\"\nname = \"spot\"\nradius = 1.2\nwall_buffer = 0.0\n";
    let dir = scratch("dem-first");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, text).unwrap();
    let (code, _, stderr) = run_cli(&[
        "compare".as_ref(),
        scene.as_os_str(),
        "--progress".as_ref(),
        "plain".as_ref(),
        "--out".as_ref(),
        dir.join("out").as_os_str(),
    ]);
    assert_eq!(code, Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("model[0].origin"), "{stderr}");
}
