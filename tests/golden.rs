//! Golden outputs: the fast shipped scenes, run and compared through the binary, must write
//! exactly the files they wrote when the goldens were made, byte for byte apart from timing
//! (CPU and wall seconds, masked before hashing). A refactor is held to this; a deliberate
//! change of any output regenerates the goldens in the same commit:
//!
//!     SILOFLOW_BLESS=1 cargo test --release --test golden
//!
//! `tests/golden/hashes.txt` holds one line per output file (case, file, bytes, FNV-1a 64 of
//! the masked text); each case's `scores.csv` is kept whole beside it, so a review of a
//! deliberate change sees the numbers that moved. PNGs are rendered from the SVGs (which are
//! hashed) and only checked to be present and non-empty: their bytes depend on the fonts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

// Timing is masked as `compare::timing` says: the one list of what is measured.
use siloflow::compare::timing::mask;

/// (command, scene) pairs: every shipped scene that runs in a second or two, and a fit.
const CASES: [(&str, &str); 34] = [
    ("run", "comparisons/ckm-disc-3d.toml"),
    ("compare", "comparisons/ckm-disc-3d.toml"),
    ("run", "comparisons/ckm-slot-2d.toml"),
    ("compare", "comparisons/ckm-slot-2d.toml"),
    ("run", "comparisons/diffusion.toml"),
    ("compare", "comparisons/diffusion.toml"),
    ("run", "comparisons/mixing-layers.toml"),
    ("compare", "comparisons/mixing-layers.toml"),
    ("run", "comparisons/spot-snapshots.toml"),
    ("run", "comparisons/vm-limit.toml"),
    ("compare", "comparisons/vm-limit.toml"),
    ("run", "comparisons/void-ckm-2d.toml"),
    ("compare", "comparisons/void-ckm-2d.toml"),
    ("run", "tests/scenes/good/ckm-rect-3d.toml"),
    ("compare", "tests/scenes/good/ckm-rect-3d.toml"),
    ("run", "tests/scenes/good/ckm-slot-2d.toml"),
    ("run", "tests/scenes/good/ckm-wedge.toml"),
    ("run", "tests/scenes/good/ckm-funnel.toml"),
    ("run", "tests/scenes/good/ckm-cylinder.toml"),
    ("run", "tests/scenes/good/void-wedge.toml"),
    ("run", "tests/scenes/good/spot-wedge.toml"),
    ("run", "tests/scenes/good/periodic-slab.toml"),
    ("compare", "tests/scenes/good/compare-data.toml"),
    ("fit", "tests/scenes/good/fit-ckm.toml"),
    ("run", "tests/scenes/good/spot-b-growing.toml"),
    ("run", "tests/scenes/good/spot-influence-shapes.toml"),
    ("run", "tests/scenes/good/spot-frozen-velocity.toml"),
    ("compare", "tests/scenes/good/spot-frozen-velocity.toml"),
    ("run", "tests/scenes/good/spot-stripes.toml"),
    ("compare", "tests/scenes/good/spot-stripes.toml"),
    ("run", "tests/scenes/good/spot-thesis-small.toml"),
    ("compare", "tests/scenes/good/spot-thesis-small.toml"),
    ("run", "tests/scenes/good/void-ckm-2d.toml"),
    ("compare", "tests/scenes/good/void-ckm-2d.toml"),
];

/// FNV-1a, 64 bits: a stable change detector (not a defence against forgery).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(files_under(&path));
        } else {
            out.push(path);
        }
    }
    out.sort();
    out
}

fn case_name(command: &str, scene: &str) -> String {
    format!(
        "{command}-{}",
        scene.trim_end_matches(".toml").replace('/', "_")
    )
}

/// Runs one case; returns (file relative to the output, line for the hash list), and the
/// masked scores.csv when there is one.
fn run_case(root: &Path, command: &str, scene: &str) -> (Vec<String>, Option<String>) {
    let out = std::env::temp_dir().join(format!(
        "siloflow-golden-{}-{}",
        std::process::id(),
        case_name(command, scene)
    ));
    let _ = std::fs::remove_dir_all(&out);
    let status = Command::new(env!("CARGO_BIN_EXE_siloflow"))
        .current_dir(root)
        .args([command, scene, "--quiet", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success(), "{command} {scene} failed: {status}");
    let mut lines = Vec::new();
    let mut scores = None;
    for path in files_under(&out) {
        let relative = path.strip_prefix(&out).unwrap().display().to_string();
        let bytes = std::fs::read(&path).unwrap();
        if relative.ends_with(".png") {
            assert!(!bytes.is_empty(), "{command} {scene}: {relative} is empty");
            let svg = path.with_extension("svg");
            assert!(
                svg.exists(),
                "{command} {scene}: {relative} without its SVG"
            );
            continue;
        }
        // A gzipped dump is held by its text (the compressed bytes are the encoder's choice).
        let bytes = if relative.ends_with(".gz") {
            let mut text = Vec::new();
            std::io::Read::read_to_end(
                &mut flate2::read::MultiGzDecoder::new(bytes.as_slice()),
                &mut text,
            )
            .unwrap();
            text
        } else {
            bytes
        };
        let text = String::from_utf8(bytes).expect("text output");
        let masked = mask(&text);
        if relative.ends_with("scores.csv") {
            scores = Some(masked.clone());
        }
        lines.push(format!(
            "{} {relative} {} {:016x}",
            case_name(command, scene),
            masked.len(),
            fnv1a(masked.as_bytes())
        ));
    }
    let _ = std::fs::remove_dir_all(&out);
    (lines, scores)
}

#[test]
fn fast_scenes_write_their_golden_outputs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let golden = root.join("tests/golden");
    let bless = std::env::var_os("SILOFLOW_BLESS").is_some();
    let mut lines = Vec::new();
    let mut scores = BTreeMap::new();
    for (command, scene) in CASES {
        let (mut case_lines, case_scores) = run_case(root, command, scene);
        lines.append(&mut case_lines);
        if let Some(s) = case_scores {
            scores.insert(case_name(command, scene), s);
        }
    }
    let listing = lines.join("\n") + "\n";
    if bless {
        let _ = std::fs::remove_dir_all(&golden);
        std::fs::create_dir_all(golden.join("scores")).unwrap();
        std::fs::write(golden.join("hashes.txt"), &listing).unwrap();
        for (case, text) in &scores {
            std::fs::write(golden.join("scores").join(format!("{case}.csv")), text).unwrap();
        }
        return;
    }
    for (case, text) in &scores {
        let path = golden.join("scores").join(format!("{case}.csv"));
        let expected = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (bless the goldens?)", path.display()));
        for (k, (a, b)) in expected.lines().zip(text.lines()).enumerate() {
            assert_eq!(a, b, "{case}/scores.csv line {} differs", k + 1);
        }
        assert_eq!(expected, *text, "{case}/scores.csv differs in length");
    }
    let expected = std::fs::read_to_string(golden.join("hashes.txt")).unwrap();
    let expected: Vec<&str> = expected.lines().collect();
    let found: Vec<&str> = listing.lines().collect();
    let missing: Vec<&&str> = expected.iter().filter(|l| !found.contains(l)).collect();
    let new: Vec<&&str> = found.iter().filter(|l| !expected.contains(l)).collect();
    assert!(
        missing.is_empty() && new.is_empty(),
        "outputs differ from the goldens.\nexpected but not written:\n{}\nwritten but not expected:\n{}",
        missing
            .iter()
            .map(|l| format!("  {l}"))
            .collect::<Vec<_>>()
            .join("\n"),
        new.iter()
            .map(|l| format!("  {l}"))
            .collect::<Vec<_>>()
            .join("\n"),
    );
}
