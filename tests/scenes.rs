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
