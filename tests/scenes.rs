//! Scene files through the binary: every good scene runs and writes its files; every bad one
//! prints exactly the line in its `.expected` file, exits with status 2 and leaves no output.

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
            .arg("--quiet")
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
    let before = std::fs::read_to_string(out.join("kept/profiles.csv")).unwrap();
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
        std::fs::read_to_string(out.join("kept/profiles.csv")).unwrap(),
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
            std::fs::read(out.join("rect3d/profiles.csv")).unwrap(),
            std::fs::read(out.join("rect3d/tracers.csv")).unwrap(),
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
fn every_shipped_comparison_and_test_scene_loads() {
    // Long shipped scenes (packing.toml) are not run by the suite; they must at least load.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut checked = 0;
    for dir in ["comparisons", "tests/data"] {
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
