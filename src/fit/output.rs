//! What `siloflow fit` writes to `DIR/<scene name>/fit/`, atomically (staged, then renamed):
//! `fitted.toml` (the scene at the fitted values, which runs as it is), `fit.csv` (every
//! evaluation), `scores.csv` (the scores at the fitted values), `report.md`, the charts of
//! the objective against evaluations and the before/after profiles (SVG and PNG), and the
//! manifest.

use super::{FitResult, spec::Method};
use crate::driver;
use crate::error::{Error, Result};
use crate::probe::Table;
use crate::report::number::sig;
use crate::report::svg::{Chart, STYLES, Series};
use crate::scene::Scene;
use std::path::{Component, Path, PathBuf};

/// Writes the fit's files for `scene` under `base`.
pub fn write(scene: &Scene, seed: u64, fit: &FitResult, base: &Path) -> Result<PathBuf> {
    let out_dir = base.join(&scene.name).join("fit");
    let fitted = rebase_paths(scene, &fit.fitted_scene, &out_dir);
    let mut charts = vec![("objective.svg".to_string(), objective_chart(fit))];
    for (h, [reference, start, best]) in &fit.profiles {
        let series = [
            ("reference", reference, 0, true),
            ("start", start, 1, false),
            ("fitted", best, 2, false),
        ]
        .into_iter()
        .filter(|s| !s.1.is_empty())
        .map(|(label, points, style, markers_only)| Series {
            label: label.into(),
            points: points.clone(),
            style: STYLES[style],
            markers_only,
        })
        .collect();
        charts.push((
            format!("profile_{h}.svg"),
            Chart {
                title: format!("{} before and after the fit, z = {h} d", fit.model),
                x_label: "x [d]".into(),
                y_label: "v_z / Q [1/d]".into(),
                series,
                log_x: false,
                log_y: false,
                scatter: false,
            }
            .to_svg(),
        ));
    }
    let report = report(scene, fit, &charts);
    driver::write_directory(scene, base, "fit", |dir| {
        let mut names = Vec::new();
        for t in [log_table(fit), score_table(fit)] {
            let file = format!("{}.csv", t.name);
            driver::write_csv(&dir.join(&file), &t)?;
            names.push(file);
        }
        let mut files = vec![
            ("fitted.toml".to_string(), fitted.clone()),
            ("report.md".to_string(), report.clone()),
        ];
        files.extend(charts.iter().cloned());
        names.extend(crate::report::png::write_all(dir, &charts)?);
        for (file, text) in &files {
            let path = dir.join(file);
            std::fs::write(&path, text).map_err(|e| Error::io(&path, e))?;
            names.push(file.clone());
        }
        let path = dir.join("manifest.toml");
        std::fs::write(&path, driver::manifest(scene, seed, &[], &names))
            .map_err(|e| Error::io(&path, e))
    })
}

/// The scene text with its file paths (a DEM `dump`, `reference_data`) made relative to
/// `out_dir` instead of the scene's own folder, so `fitted.toml` runs where it is written.
fn rebase_paths(scene: &Scene, text: &str, out_dir: &Path) -> String {
    let Ok(mut doc) = text.parse::<toml_edit::DocumentMut>() else {
        return text.to_string();
    };
    let scene_dir = Path::new(&scene.file).parent().unwrap_or(Path::new(""));
    let rebase = |item: &mut toml_edit::Item| {
        if let Some(p) = item.as_str()
            && Path::new(p).is_relative()
            && let Some(r) = relative(&scene_dir.join(p), out_dir)
        {
            *item = toml_edit::value(r.to_string_lossy().as_ref());
        }
    };
    if let Some(models) = doc
        .get_mut("model")
        .and_then(|m| m.as_array_of_tables_mut())
    {
        for t in models.iter_mut() {
            if let Some(item) = t.get_mut("dump") {
                rebase(item);
            }
        }
    }
    if let Some(item) = doc
        .get_mut("compare")
        .and_then(|c| c.as_table_like_mut())
        .and_then(|c| c.get_mut("reference_data"))
    {
        rebase(item);
    }
    doc.to_string()
}

/// `target` relative to directory `from` (both taken from the working directory, `..` and
/// `.` resolved by name); `None` if either cannot be made absolute.
fn relative(target: &Path, from: &Path) -> Option<PathBuf> {
    let normal = |p: &Path| -> Option<Vec<std::ffi::OsString>> {
        let mut parts = Vec::new();
        for c in std::path::absolute(p).ok()?.components() {
            match c {
                Component::ParentDir => {
                    parts.pop();
                }
                Component::Normal(s) => parts.push(s.to_os_string()),
                _ => {}
            }
        }
        Some(parts)
    };
    let (t, f) = (normal(target)?, normal(from)?);
    let common = t.iter().zip(&f).take_while(|(a, b)| a == b).count();
    let mut r = PathBuf::new();
    for _ in common..f.len() {
        r.push("..");
    }
    for part in &t[common..] {
        r.push(part);
    }
    Some(r)
}

/// `fit.csv`: every evaluation.
fn log_table(fit: &FitResult) -> Table {
    let mut header: Vec<String> = vec!["evaluation".into(), "phase".into()];
    header.extend(fit.parameters.iter().map(|p| {
        if p.unit.is_empty() {
            p.name.clone()
        } else {
            format!("{} [{}]", p.name, p.unit)
        }
    }));
    header.push("objective".into());
    header.extend((0..fit.start.terms.len()).map(|k| format!("term {k}")));
    header.push("note".into());
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut table = Table::new("fit", &header);
    for (i, e) in fit.log.iter().enumerate() {
        let mut row = vec![i.to_string(), e.phase.to_string()];
        row.extend(e.values.iter().map(|v| v.to_string()));
        row.push(e.objective.to_string());
        row.extend(e.terms.iter().map(|v| v.to_string()));
        row.push(e.note.clone());
        table.rows.push(row);
    }
    table
}

/// `scores.csv`: the scores of the fitted model (and the reference) at the fitted values.
fn score_table(fit: &FitResult) -> Table {
    let mut table = Table::new(
        "scores",
        &[
            "model",
            "score",
            "height [d]",
            "start",
            "fitted",
            "ci95_low",
            "ci95_high",
        ],
    );
    for s in &fit.best.scores {
        let start = fit
            .start
            .scores
            .iter()
            .find(|t| t.model == s.model && t.score == s.score && t.height == s.height)
            .map_or(String::new(), |t| t.value.to_string());
        let (low, high) = s.interval.map_or((String::new(), String::new()), |(l, h)| {
            (l.to_string(), h.to_string())
        });
        table.rows.push(vec![
            s.model.clone(),
            s.score.clone(),
            s.height.map_or(String::new(), |h| h.to_string()),
            start,
            s.value.to_string(),
            low,
            high,
        ]);
    }
    table
}

/// The objective against evaluations (log scale), the search's best so far beside it.
fn objective_chart(fit: &FitResult) -> String {
    let points: Vec<(f64, f64)> = fit
        .log
        .iter()
        .enumerate()
        .filter(|(_, e)| e.objective.is_finite() && e.objective > 0.0)
        .map(|(i, e)| (i as f64, e.objective))
        .collect();
    let mut best = f64::INFINITY;
    let running: Vec<(f64, f64)> = points
        .iter()
        .map(|&(i, v)| {
            best = best.min(v);
            (i, best)
        })
        .collect();
    Chart {
        title: format!("Objective of the {} fit", fit.model),
        x_label: "evaluation".into(),
        y_label: "objective".into(),
        series: vec![
            Series {
                label: "each evaluation".into(),
                points,
                style: STYLES[0],
                markers_only: true,
            },
            Series {
                label: "best so far".into(),
                points: running,
                style: STYLES[1],
                markers_only: false,
            },
        ],
        log_x: false,
        log_y: true,
        scatter: true,
    }
    .to_svg()
}

/// `report.md`.
fn report(scene: &Scene, fit: &FitResult, charts: &[(String, String)]) -> String {
    let spec = scene.fit.as_ref().expect("a fitted scene");
    let mut md = format!("# Fit of {} ({})\n\n", fit.model, scene.name);
    let reference = scene
        .compare
        .reference
        .clone()
        .map_or("the reference data".to_string(), |r| {
            format!("the {r} model")
        });
    md += &format!(
        "The {} model's parameters fitted to {reference} by {} ({}). Objective: the sum over its terms of weight x squared residual ({}). Start {} -> fitted {}{}.\n\n",
        fit.model,
        match fit.method {
            Method::Bfgs => "BFGS with central-difference gradients",
            Method::NelderMead => "Nelder-Mead with common random numbers",
        },
        fit.ending,
        spec.objective
            .iter()
            .map(|t| format!(
                "{} x {}{}",
                sig(t.weight, 3),
                t.score,
                t.heights.as_ref().map_or(String::new(), |h| format!(
                    " at z = {} d",
                    h.iter().map(|v| sig(*v, 4)).collect::<Vec<_>>().join(", ")
                ))
            ))
            .collect::<Vec<_>>()
            .join(" + "),
        sig(fit.start.objective, 4),
        sig(fit.best.objective, 4),
        if fit.confirm_replicas > 1 {
            format!(
                " (re-run at the fitted values with fresh seeds, {} replicas)",
                fit.confirm_replicas
            )
        } else {
            String::new()
        }
    );
    if !fit.improved {
        md += "**The fit could not improve on the start**: no evaluation had a lower objective than the start's. The start may already be the optimum, or the objective may not depend on these parameters.\n\n";
    }
    md += "| parameter | start | fitted | 95 % interval | bounds | scale |\n|---|---|---|---|---|---|\n";
    for p in &fit.parameters {
        md += &format!(
            "| {}{} | {} | {}{} | {} | [{}, {}] | {} |\n",
            p.name,
            if p.unit.is_empty() {
                String::new()
            } else {
                format!(" ({})", p.unit)
            },
            sig(p.start, 6),
            sig(p.value, 6),
            if p.at_bound { " (at a bound)" } else { "" },
            p.interval.map_or("none".into(), |(l, h)| format!(
                "[{}, {}]{}",
                sig(l, 4),
                sig(h, 4),
                if p.clipped {
                    " (clipped at a bound)"
                } else {
                    ""
                }
            )),
            sig(p.bounds.0, 4),
            sig(p.bounds.1, 4),
            p.scale
        );
    }
    md += &format!("\n{}.\n\n", fit.uncertainty);
    if let Some((b, interval)) = fit.effective_b {
        md += &format!(
            "Effective (long-run) b of the fitted {} at the fitted values: {} d{} (the parameters above are the model's own, not b).\n\n",
            fit.model,
            sig(b, 4),
            interval.map_or(String::new(), |(l, h)| format!(
                ", 95 % interval [{}, {}] d over the refits",
                sig(l, 4),
                sig(h, 4)
            ))
        );
    }
    if let Some(c) = &fit.correlation {
        let mut strong = Vec::new();
        for i in 0..c.nrows() {
            for j in i + 1..c.ncols() {
                if c[(i, j)].abs() > 0.9 {
                    strong.push(format!(
                        "{} and {} (correlation {})",
                        fit.parameters[i].name,
                        fit.parameters[j].name,
                        sig(c[(i, j)], 3)
                    ));
                }
            }
        }
        md += &if strong.is_empty() {
            "No two parameters are strongly correlated (|correlation| <= 0.9).\n\n".to_string()
        } else {
            format!(
                "Strongly correlated (|correlation| > 0.9): {}; the data constrain a combination of them better than each alone.\n\n",
                strong.join("; ")
            )
        };
    }
    md += "## Scores at the start and at the fitted values\n\n| score | z (d) | start | fitted | 95 % interval |\n|---|---|---|---|---|\n";
    for s in super::scores_of(&fit.best, &fit.model) {
        let start = fit
            .start
            .scores
            .iter()
            .find(|t| t.model == s.model && t.score == s.score && t.height == s.height)
            .map_or("".into(), |t| sig(t.value, 4));
        md += &format!(
            "| {} | {} | {start} | {} | {} |\n",
            s.score,
            s.height.map_or(String::new(), |h| sig(h, 4)),
            sig(s.value, 4),
            s.interval.map_or(String::new(), |(l, h)| format!(
                "[{}, {}]",
                sig(l, 4),
                sig(h, 4)
            ))
        );
    }
    md += "\n## Figures\n\n";
    for (file, _) in charts {
        let png = file.replace(".svg", ".png");
        md += &format!("![{file}]({png})\n\n");
    }
    md += "`fitted.toml` is the scene at the fitted values (the [fit] table left out); `siloflow compare fitted.toml` runs it. `fit.csv` lists every evaluation.\n";
    md
}
