//! Extreme values in every numeric field of every table: each base scene in
//! `tests/robustness/` has each of its numeric values (every key of every table, every element
//! of every array) replaced, one at a time, by each extreme of its kind (0, -1, NaN, plus and
//! minus infinity, 1e-300, 1e300, the largest integers ...). Every case is loaded and
//! validated in-process against a tiny budget: it must be refused with a field error or be
//! accepted with an estimate inside the budget, and never panic. A deterministic sample of
//! the cases is also run through the binary (`run` and `compare` in turn) with the same tiny
//! budget: exit 0 or 2, one line on a refusal, nothing left behind, and a step count the
//! estimate foresaw.
//!
//! Cases are enumerated, not drawn: the coverage is the same on every run, and so is the
//! sample (nothing random, nothing flaky).

use siloflow::Scene;
use siloflow::budget::Budget;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The tiny budget: accepted cases finish at once.
fn tiny() -> Budget {
    Budget {
        memory: 256.0 * 1024.0 * 1024.0,
        memory_source: "set by --max-memory".into(),
        steps: 1e5,
        work: 2e7,
    }
}
const TINY_ARGS: [&str; 6] = [
    "--max-memory",
    "256M",
    "--max-steps",
    "100000",
    "--max-work",
    "20000000",
];

/// One step on the way to a value: a key of a table or an index of an array.
#[derive(Debug, Clone)]
enum Step {
    Key(String),
    Index(usize),
}

/// The path of every numeric value in `v` (integers and floats).
fn numeric_paths(v: &toml::Value, at: &mut Vec<Step>, out: &mut Vec<(Vec<Step>, bool)>) {
    match v {
        toml::Value::Integer(_) => out.push((at.clone(), true)),
        toml::Value::Float(_) => out.push((at.clone(), false)),
        toml::Value::Table(t) => {
            for (k, x) in t {
                at.push(Step::Key(k.clone()));
                numeric_paths(x, at, out);
                at.pop();
            }
        }
        toml::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                at.push(Step::Index(i));
                numeric_paths(x, at, out);
                at.pop();
            }
        }
        _ => {}
    }
}

fn set(v: &mut toml::Value, path: &[Step], value: toml::Value) {
    match path.split_first() {
        None => *v = value,
        Some((Step::Key(k), rest)) => set(v.get_mut(k.as_str()).unwrap(), rest, value),
        Some((Step::Index(i), rest)) => set(v.get_mut(*i).unwrap(), rest, value),
    }
}

fn name(path: &[Step]) -> String {
    path.iter()
        .map(|s| match s {
            Step::Key(k) => format!(".{k}"),
            Step::Index(i) => format!("[{i}]"),
        })
        .collect::<String>()
        .trim_start_matches('.')
        .to_string()
}

/// The extremes put into a float field.
fn float_extremes() -> Vec<toml::Value> {
    [
        0.0,
        -1.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1e-300,
        1e300,
        -1e300,
        i64::MAX as f64,
        f64::MAX,
    ]
    .into_iter()
    .map(toml::Value::Float)
    .collect()
}

/// The extremes put into an integer field (the last three of the wrong type).
fn integer_extremes() -> Vec<toml::Value> {
    let mut v: Vec<toml::Value> = [
        0,
        -1,
        1,
        u32::MAX as i64,
        u32::MAX as i64 + 1,
        i64::MAX,
        i64::MIN,
    ]
    .into_iter()
    .map(toml::Value::Integer)
    .collect();
    v.extend([f64::NAN, f64::INFINITY, 1e300].map(toml::Value::Float));
    v
}

fn bases() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/robustness");
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// A mutated scene: (base, field, value as written, scene text).
struct Case {
    base: String,
    field: String,
    value: String,
    text: String,
}

fn cases() -> (Vec<Case>, usize, usize) {
    let mut all = Vec::new();
    let (mut fields, mut values) = (0, 0);
    for base in bases() {
        let text = std::fs::read_to_string(&base).unwrap();
        let doc: toml::Value = toml::Value::Table(text.parse().unwrap());
        let mut paths = Vec::new();
        numeric_paths(&doc, &mut Vec::new(), &mut paths);
        fields += paths.len();
        for (path, integer) in paths {
            let extremes = if integer {
                integer_extremes()
            } else {
                float_extremes()
            };
            values = values.max(extremes.len());
            for value in extremes {
                let mut d = doc.clone();
                set(&mut d, &path, value.clone());
                all.push(Case {
                    base: base.file_name().unwrap().to_string_lossy().into_owned(),
                    field: name(&path),
                    value: value.to_string(),
                    text: toml::to_string(&d).unwrap(),
                });
            }
        }
    }
    (all, fields, values)
}

#[test]
fn the_base_scenes_are_accepted_under_the_tiny_budget() {
    // Otherwise every mutation would be refused for the base's sake and prove nothing.
    for base in bases() {
        let scene = Scene::load_with(&base, &tiny());
        assert!(scene.is_ok(), "{}: {}", base.display(), scene.unwrap_err());
    }
}

#[test]
fn extreme_values_are_refused_in_one_line_or_run_within_the_budget() {
    let (cases, fields, values) = cases();
    let budget = tiny();
    let mut accepted = Vec::new();
    let mut refused = 0;
    for (k, case) in cases.iter().enumerate() {
        let result = catch_unwind(AssertUnwindSafe(|| {
            Scene::parse_with(&case.text, "case.toml", "case", &budget)
        }));
        let what = format!("{} {} = {}", case.base, case.field, case.value);
        match result {
            Err(_) => panic!("{what}: validation panicked"),
            Ok(Err(e)) => {
                assert!(e.is_bad_input(), "{what}: {e} is not bad input");
                let line = e.to_string();
                assert_eq!(line.lines().count(), 1, "{what}: {line}");
                refused += 1;
            }
            Ok(Ok(scene)) => {
                for (m, f) in scene.footprints.iter().enumerate() {
                    assert!(
                        f.steps <= budget.steps
                            && f.bytes() <= budget.memory
                            && f.updates() <= budget.work,
                        "{what}: model {m} accepted over the budget: {f:?}"
                    );
                }
                accepted.push(k);
            }
        }
    }
    eprintln!(
        "extreme values: {fields} numeric fields in {} base scenes, up to {values} values each: {} cases, {refused} refused, {} accepted",
        bases().len(),
        cases.len(),
        accepted.len()
    );
    assert!(fields >= 80, "only {fields} fields covered");
    assert!(refused > 0 && !accepted.is_empty());

    // Through the binary: every accepted case and every 10th refused one, `run` and
    // `compare` in turn (a few seconds: the budget makes every run short).
    let refused_sample = (0..cases.len())
        .filter(|k| !accepted.contains(k))
        .step_by(10);
    let sample: Vec<usize> = accepted.iter().copied().chain(refused_sample).collect();
    let root = std::env::temp_dir().join(format!("siloflow-robust-{}", std::process::id()));
    for (n, &k) in sample.iter().enumerate() {
        let case = &cases[k];
        let what = format!("{} {} = {}", case.base, case.field, case.value);
        let dir = root.join(n.to_string());
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("case.toml");
        std::fs::write(&file, &case.text).unwrap();
        let out = dir.join("out");
        let command = if n % 2 == 0 { "run" } else { "compare" };
        let result = Command::new(env!("CARGO_BIN_EXE_siloflow"))
            .args([command, "--quiet"])
            .arg(&file)
            .arg("--out")
            .arg(&out)
            .args(TINY_ARGS)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&result.stderr);
        let code = result.status.code();
        assert!(
            code == Some(0) || code == Some(2),
            "{command} {what}: exit {code:?} (a panic is 101, an abort a signal): {stderr}"
        );
        if code == Some(2) {
            assert_eq!(
                stderr.trim_end().lines().count(),
                1,
                "{command} {what}: {stderr}"
            );
            assert!(
                !out.exists() || std::fs::read_dir(&out).unwrap().count() == 0,
                "{command} {what}: output left behind"
            );
        } else {
            let scene = Scene::parse_with(&case.text, "case.toml", "case", &tiny()).unwrap();
            let manifest =
                std::fs::read_to_string(out.join("case").join(command).join("manifest.toml"))
                    .unwrap();
            let doc: toml::Table = manifest.parse().unwrap();
            let models = doc["model"].as_array().unwrap();
            for m in models {
                let name = m["name"].as_str().unwrap();
                let index = scene.models.iter().position(|c| c.name() == name).unwrap();
                let steps = m["work"]["steps"].as_integer().unwrap() as f64;
                let foreseen = scene.footprints[index].steps;
                assert!(
                    steps <= 10.0 * foreseen + 100.0,
                    "{command} {what}: {name} took {steps} steps, estimated {foreseen}"
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    eprintln!(
        "extreme values: {} cases run through the binary",
        sample.len()
    );
}
