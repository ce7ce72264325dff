//! What in `compare`'s output is measured rather than computed: each job's wall and CPU
//! seconds. They differ between two runs of the same scene, so any check that two runs wrote
//! the same files (the golden tests, shards merged against one machine, the Slurm check)
//! masks exactly these and nothing else:
//!
//! - `manifest.toml`: `setup_wall_seconds`, `warm_up_wall_seconds`, `run_wall_seconds`,
//!   `cpu_seconds` of every job;
//! - `scores.csv`: the value of each model's `cpu_seconds` row;
//! - `report.md` and `report.html`: that score's value in the score table, and the
//!   "N CPU s" of each model's line under the models.

use std::path::{Path, PathBuf};

/// Manifest keys whose values are measured.
const TIMING_KEYS: [&str; 5] = [
    "cpu_seconds = ",
    "run_wall_seconds = ",
    "setup_wall_seconds = ",
    "warm_up_wall_seconds = ",
    "wall_seconds = ",
];

/// One line with its timing replaced by `T`; any other line unchanged.
pub fn mask_line(line: &str) -> String {
    if let Some(key) = TIMING_KEYS.iter().find(|k| line.starts_with(**k)) {
        return format!("{key}T");
    }
    // A scores.csv row of CPU seconds: every number after the height (compare's value, a
    // fit's start and fitted values) is timing.
    let fields: Vec<&str> = line.split(',').collect();
    if fields.len() >= 5 && fields[1] == "cpu_seconds" {
        return fields
            .iter()
            .enumerate()
            .map(|(i, f)| {
                if i >= 3 && f.parse::<f64>().is_ok() {
                    "T"
                } else {
                    f
                }
            })
            .collect::<Vec<_>>()
            .join(",");
    }
    // report.html's score rows: `<tr><td>model</td><td>cpu_seconds</td><td></td><td>T</td>...`.
    if line.starts_with("<tr>") && line.contains("<td>cpu_seconds</td>") {
        let mut cells: Vec<String> = line.split("<td>").map(String::from).collect();
        if cells.len() > 4 {
            cells[4] = "T</td>".into();
        }
        return cells.join("<td>");
    }
    // A fit report's score rows: `| cpu_seconds |  | start | fitted |  |`.
    if line.starts_with("| cpu_seconds |") {
        let mut cells: Vec<&str> = line.split('|').collect();
        for cell in cells.iter_mut().skip(3).take(2) {
            *cell = " T ";
        }
        return cells.join("|");
    }
    if line.starts_with("| ") && line.contains("| cpu_seconds |") {
        let mut cells: Vec<&str> = line.split('|').collect();
        if cells.len() > 4 {
            cells[4] = " T ";
        }
        return cells.join("|");
    }
    match line.find(" CPU s") {
        Some(end) => {
            let start = line[..end]
                .rfind(|c: char| !(c.is_ascii_digit() || c == '.'))
                .map_or(0, |i| i + 1);
            format!("{}T{}", &line[..start], &line[end..])
        }
        None => line.to_string(),
    }
}

/// `text` with every line's timing masked.
pub fn mask(text: &str) -> String {
    text.split('\n')
        .map(mask_line)
        .collect::<Vec<_>>()
        .join("\n")
}

/// The files under `dir`, relative to it, sorted.
fn files_under(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d)? {
            let path = entry?.path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.push(path.strip_prefix(dir).expect("under dir").to_path_buf());
            }
        }
    }
    out.sort();
    Ok(out)
}

/// How the folders `a` and `b` differ: a file in one only, or a file whose bytes differ
/// (text files compared with their timing masked, others byte for byte). Empty when they
/// hold the same files with the same contents; the second value counts the files compared.
pub fn differences(a: &Path, b: &Path) -> std::io::Result<(Vec<String>, usize)> {
    let (fa, fb) = (files_under(a)?, files_under(b)?);
    let mut out = Vec::new();
    for f in fa.iter().filter(|f| !fb.contains(f)) {
        out.push(format!("{} only in {}", f.display(), a.display()));
    }
    for f in fb.iter().filter(|f| !fa.contains(f)) {
        out.push(format!("{} only in {}", f.display(), b.display()));
    }
    let mut compared = 0;
    for f in fa.iter().filter(|f| fb.contains(f)) {
        let (x, y) = (std::fs::read(a.join(f))?, std::fs::read(b.join(f))?);
        let same = match (std::str::from_utf8(&x), std::str::from_utf8(&y)) {
            (Ok(x), Ok(y)) => mask(x) == mask(y),
            _ => x == y,
        };
        compared += 1;
        if !same {
            out.push(format!("{} differs", f.display()));
        }
    }
    Ok((out, compared))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masking_replaces_timing_only() {
        assert_eq!(mask_line("cpu_seconds = 0.25"), "cpu_seconds = T");
        assert_eq!(mask_line("run_wall_seconds = 1e-3"), "run_wall_seconds = T");
        assert_eq!(
            mask_line("spot,cpu_seconds,,0.7449,,\"all 4 replica(s), x\""),
            "spot,cpu_seconds,,T,,\"all 4 replica(s), x\""
        );
        assert_eq!(
            mask_line("ckm,cpu_seconds,,0.00081,0.00075,,"),
            "ckm,cpu_seconds,,T,T,,"
        );
        assert_eq!(
            mask_line("| cpu_seconds |  | 8.097e-4 | 7.479e-4 |  |"),
            "| cpu_seconds |  | T | T |  |"
        );
        assert_eq!(
            mask_line("| ckm | cpu_seconds |  | 0.00019 |  | all 1 |"),
            "| ckm | cpu_seconds |  | T |  | all 1 |"
        );
        assert_eq!(
            mask_line("- void (replica 0): lattice; drained 500 V_p, 0.25 CPU s"),
            "- void (replica 0): lattice; drained 500 V_p, T CPU s"
        );
        assert_eq!(
            mask_line(
                "<tr><td>ckm</td><td>cpu_seconds</td><td></td><td>0.0476 s</td><td></td></tr>"
            ),
            "<tr><td>ckm</td><td>cpu_seconds</td><td></td><td>T</td><td></td></tr>"
        );
        // Everything else is left alone, numbers included.
        for line in [
            "spot,b_fit,,1.25,0.1,d",
            "drained = 2075.0",
            "| spot | b_p |  | 0.1 |",
        ] {
            assert_eq!(mask_line(line), line);
        }
    }
}
