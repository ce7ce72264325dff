//! The comparison's Markdown report: the score table, the bands, the figures and how each
//! model ran.

use super::Comparison;
use crate::scene::Scene;
use std::fmt::Write as _;

/// The Markdown report of `c`.
pub fn report(scene: &Scene, c: &Comparison) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# siloflow comparison: {}\n", scene.name);
    let _ = writeln!(
        md,
        "Silo {} d wide{}, {} d high; every model run to {} particle volumes drained; {} replica(s) per stochastic model, 95 % intervals from their spread (Student t).\n",
        scene.silo.width(),
        scene
            .silo
            .thickness()
            .map_or(String::new(), |t| format!(", {t} d thick")),
        scene.silo.height(),
        scene.drained,
        scene.compare.replicas
    );
    let _ = writeln!(
        md,
        "## Scores\n\n| model | score | height [d] | value | 95 % CI | note |\n|---|---|---|---|---|---|"
    );
    for s in &c.scores {
        let value = match (s.value.is_nan(), s.note.starts_with("not predicted")) {
            (true, true) => "not predicted".to_string(),
            (true, false) => "not measured".to_string(),
            _ => format!("{:.5}", s.value),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {value} | {} | {} |",
            s.model,
            s.score,
            s.height.map_or(String::new(), |h| h.to_string()),
            match (s.ci95, s.interval) {
                (Some(v), _) => format!("+- {v:.5}"),
                (None, Some((low, high))) => format!("[{low:.5}, {high:.5}]"),
                (None, None) => String::new(),
            },
            s.note
        );
    }
    let violations = c.band_violations(scene);
    if !scene.compare.bands.is_empty() {
        let _ = writeln!(
            md,
            "\n## Bands\n\n{} of {} bands hold.{}",
            scene.compare.bands.len() - violations.len(),
            scene.compare.bands.len(),
            violations
                .iter()
                .map(|v| format!("\n- outside: {v}"))
                .collect::<String>()
        );
    }
    let _ = writeln!(md, "\n## Figures\n");
    for (file, _) in &c.charts {
        let _ = writeln!(
            md,
            "![{file}]({file}) (also as [PNG]({}))\n",
            file.replace(".svg", ".png")
        );
    }
    let _ = writeln!(
        md,
        "Every plotted series is in a CSV beside this report: {}.\n",
        c.tables
            .iter()
            .map(|t| format!("`{}.csv`", t.name))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let short: Vec<String> = c
        .runs
        .iter()
        .filter(|(_, _, run)| run.drained < scene.drained)
        .map(|(m, r, run)| {
            format!(
                "{} (replica {r}) stopped {:?} at {} V_p",
                scene.models[*m].name(),
                run.stop,
                run.drained
            )
        })
        .collect();
    if !short.is_empty() {
        let _ = writeln!(
            md,
            "**Not every model reached the drained volume, so these scores compare unequal drainage:** {}.\n",
            short.join("; ")
        );
    }
    let _ = writeln!(md, "## Models\n");
    for (m, r, run) in &c.runs {
        let _ = writeln!(
            md,
            "- {} (replica {r}): {}; drained {} V_p, {:.2} CPU s",
            scene.models[*m].name(),
            run.description,
            run.drained,
            run.cpu_seconds
        );
    }
    md
}
