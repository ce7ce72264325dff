//! `siloflow bench ladder`: the chosen ladders run, their rungs written as a table (stdout and
//! `ladder.csv`) and a log-log chart with each model's Pareto front, and the cheapest route to
//! each decade of error.

use super::{Rung, ckm_ladder, spot_ladder, void_ladder};
use crate::error::{Error, Result};
use crate::probe::Table;
use crate::report::svg::{Chart, STYLES, Series};
use std::fmt::Write;
use std::path::Path;

/// Marks the rungs on the Pareto front: no other rung is both cheaper and more accurate.
pub fn pareto(rungs: &[Rung]) -> Vec<bool> {
    rungs
        .iter()
        .map(|r| {
            !r.bias_only
                && !rungs
                    .iter()
                    .any(|o| !o.bias_only && o.seconds < r.seconds && o.error < r.error)
        })
        .collect()
}

/// Runs the ladders for `model` (`ckm`, `void`, `spot` or `all`), writes `ladder.csv`,
/// `ladder.svg` and `ladder.png` into `out`, and returns the table for stdout.
pub fn ladder(model: &str, out: &Path) -> Result<String> {
    let rungs = run_ladders(model)?;
    let mut text = String::new();
    let _ = writeln!(
        text,
        "{:>6} {:>34} {:>16} {:>12} {:>12} {:>7}",
        "model", "variant", "setting", "CPU s", "rel L2", "pareto (bias: a bias alone)"
    );
    let mut table = Table::new(
        "ladder",
        &[
            "model",
            "variant",
            "setting",
            "cpu_seconds",
            "error",
            "pareto",
        ],
    );
    let mut series: Vec<Series> = Vec::new();
    for m in ["ckm", "void", "spot"] {
        let of: Vec<Rung> = rungs.iter().filter(|r| r.model == m).cloned().collect();
        if of.is_empty() {
            continue;
        }
        let front = pareto(&of);
        push_series(&mut series, m, &of, &front);
        write_rows(&mut text, &mut table, &of, &front);
        write_cheapest_routes(&mut text, m, &of);
    }
    write_files(out, &table, series)?;
    Ok(text)
}

/// The rungs of the ladders `model` names (`ckm`, `void`, `spot` or `all`), in that order.
fn run_ladders(model: &str) -> Result<Vec<Rung>> {
    let mut rungs = Vec::new();
    let all = model == "all";
    if !all && !["ckm", "void", "spot"].contains(&model) {
        return Err(Error::Invalid(crate::error::InvalidField::new(
            "--model",
            format!("unknown model {model:?}: use ckm, void, spot or all"),
        )));
    }
    if all || model == "ckm" {
        rungs.extend(ckm_ladder());
    }
    if all || model == "void" {
        rungs.extend(void_ladder());
    }
    if all || model == "spot" {
        rungs.extend(spot_ladder());
    }
    Ok(rungs)
}

/// Adds model `m`'s chart series: one line per variant (styles taken in turn over the whole
/// chart), then its Pareto `front` as black crosses.
fn push_series(series: &mut Vec<Series>, m: &str, of: &[Rung], front: &[bool]) {
    let mut variants: Vec<String> = Vec::new();
    for r in of {
        if !variants.contains(&r.variant) {
            variants.push(r.variant.clone());
        }
    }
    for v in &variants {
        let points = of
            .iter()
            .filter(|r| &r.variant == v)
            .map(|r| (r.seconds, r.error))
            .collect();
        let short = v
            .replace("crank-nicolson", "CN")
            .replace("backward-euler", "BE")
            .replace(", ", " ");
        let style = STYLES[series.len() % STYLES.len()];
        series.push(Series {
            label: format!("{m} {short}"),
            points,
            style,
            markers_only: false,
        });
    }
    let front_points: Vec<(f64, f64)> = {
        let mut p: Vec<(f64, f64)> = of
            .iter()
            .zip(front)
            .filter(|(_, f)| **f)
            .map(|(r, _)| (r.seconds, r.error))
            .collect();
        p.sort_by(|a, b| a.0.total_cmp(&b.0));
        p
    };
    series.push(Series {
        label: format!("{m} Pareto front"),
        points: front_points,
        style: crate::report::svg::Style {
            colour: "#000000",
            dash: "1,1",
            marker: 6,
        },
        markers_only: true,
    });
}

/// Writes one model's rungs as lines of `text` and rows of `table`, marking the `front`.
fn write_rows(text: &mut String, table: &mut Table, of: &[Rung], front: &[bool]) {
    for (r, f) in of.iter().zip(front) {
        let _ = writeln!(
            text,
            "{:>6} {:>34} {:>16} {:>12.3e} {:>12.3e} {:>7}",
            r.model,
            r.variant,
            r.setting,
            r.seconds,
            r.error,
            match (r.bias_only, *f) {
                (true, _) => "bias",
                (false, true) => "*",
                (false, false) => "",
            }
        );
        table.rows.push(vec![
            r.model.into(),
            r.variant.clone(),
            r.setting.clone(),
            r.seconds.to_string(),
            r.error.to_string(),
            f.to_string(),
        ]);
    }
}

/// Writes model `m`'s cheapest route to each decade of error (bias-only rungs excluded).
fn write_cheapest_routes(text: &mut String, m: &str, of: &[Rung]) {
    for target in [1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6] {
        if let Some(best) = of
            .iter()
            .filter(|r| !r.bias_only && r.error <= target)
            .min_by(|a, b| a.seconds.total_cmp(&b.seconds))
        {
            let _ = writeln!(
                text,
                "{m}: cheapest to {target:.0e}: {} at {} ({:.3e} s)",
                best.variant, best.setting, best.seconds
            );
        }
    }
}

/// Writes `ladder.csv`, and the chart of `series` as `ladder.svg` and `ladder.png`, into `out`.
fn write_files(out: &Path, table: &Table, series: Vec<Series>) -> Result<()> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    crate::driver::write_csv(&out.join("ladder.csv"), table)?;
    let chart = Chart {
        title: "Run time against error".into(),
        x_label: "CPU seconds".into(),
        y_label: "relative L2 error".into(),
        series,
        log_x: true,
        log_y: true,
        scatter: false,
    }
    .to_svg();
    let path = out.join("ladder.svg");
    std::fs::write(&path, &chart).map_err(|e| Error::io(&path, e))?;
    let png = crate::report::png::Renderer::new()
        .render(&chart)
        .map_err(|e| Error::io(out.join("ladder.png"), std::io::Error::other(e)))?;
    std::fs::write(out.join("ladder.png"), png)
        .map_err(|e| Error::io(out.join("ladder.png"), e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rung(seconds: f64, error: f64) -> Rung {
        Rung {
            model: "ckm",
            variant: "v".into(),
            setting: String::new(),
            seconds,
            error,
            bias_only: false,
        }
    }

    #[test]
    fn pareto_front_keeps_only_undominated_rungs() {
        let rungs = [
            rung(1.0, 1e-2),
            rung(2.0, 1e-3),
            rung(3.0, 2e-3),
            rung(0.5, 5e-2),
        ];
        assert_eq!(pareto(&rungs), vec![true, true, false, true]);
        // A bias-only rung is never on the front and hides no rung.
        let mut with_bias = rungs.to_vec();
        with_bias.push(Rung {
            bias_only: true,
            ..rung(0.1, 1e-6)
        });
        assert_eq!(pareto(&with_bias), vec![true, true, false, true, false]);
    }

    #[test]
    fn unknown_model_is_refused_by_name() {
        let err = ladder("dem", Path::new("unused")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "--model: unknown model \"dem\": use ckm, void, spot or all"
        );
    }
}
