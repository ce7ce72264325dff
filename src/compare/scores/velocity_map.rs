//! Velocity and granular-temperature maps (the thesis's Figs. 8, 11 and 12, Guaqueta 2003
//! 5.5-5.6): per model the cell maps of mean v_z, v_x and of std(v_x), std(v_z), the std(v_x)
//! against v_z scatter with its fitted log-log slope, and the scores `velocity_map_l2` (the
//! debiased relative L2 distance of the expected v_z map from the reference's),
//! `temperature_slope` (the log-log slope) and `temperature_linear_slope` (the straight-line
//! slope, which is what Choi measured: about 0.2).
//!
//! Units: every map is in units of U, the silo's mean descent speed (the drained volume per
//! step over the bulk particles per unit height), so a plug flow is 1 everywhere and the
//! models' unrelated steps drop out of the mean maps. A spread is that of one model step's
//! displacement in the same unit, so it still depends on what a step is (a model with finer
//! steps fluctuates more per drained volume); the slopes do not depend on the unit at all.
//!
//! Replicas are pooled cell by cell (counts, sums and sums of squares); the slopes' intervals
//! are the delete-one jackknife over replicas (Student t), the distance's as `mean_flow_l2`'s.

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::jobs::{JobOutcome, MapRow};
use crate::compare::stats::{Estimate, fit_line, jackknife_ci, profile_distance_estimate};
use crate::model::Needs;
use crate::probe::Table;
use crate::probe::velocity_map::MapGrid;
use crate::report::number;
use crate::report::svg::{self, Chart, HeatPanel, STYLES, Series};
use crate::scene::{MapSpec, Scene};

/// The velocity-map family.
pub struct VelocityMaps;

/// Choi's slope of std(v_x) against v_z, as the thesis quotes it.
pub const CHOI_SLOPE: f64 = 0.2;

/// A pooled cell: particle-steps, mean v_x, mean v_z, std v_x, std v_z (U).
type Cell = [f64; 5];

/// A model's scatter: its index, the cells' `(v_z, std v_x)` (U) and the fitted line
/// `(slope, intercept)` in log-log.
type Scatter = (usize, Vec<(f64, f64)>, Option<(f64, f64)>);

impl ScoreFamily for VelocityMaps {
    fn names(&self) -> &'static [&'static str] {
        &[
            "velocity_map_l2",
            "temperature_slope",
            "temperature_linear_slope",
        ]
    }

    fn needs(&self, scene: &Scene) -> Needs {
        if scene.compare.velocity_map.is_some() {
            Needs::VELOCITY | Needs::MAP | Needs::TEMPERATURE
        } else {
            Needs::NONE
        }
    }

    fn score(&self, o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        let Some(spec) = &o.scene.compare.velocity_map else {
            return out;
        };
        let grid = MapGrid::new(&o.scene.silo, spec.cell, spec.cell_y);
        let mut table = Table::new(
            "velocity_map",
            &[
                "model",
                "x [d]",
                "y [d]",
                "z [d]",
                "samples",
                "v_x [U]",
                "v_z [U]",
                "std v_x [U]",
                "std v_z [U]",
            ],
        );
        let mut maps = Vec::new();
        let mut scatter = Vec::new();
        for m in 0..o.names.len() {
            let jobs: Vec<&JobOutcome> =
                o.of(m).into_iter().filter(|j| !j.map.is_empty()).collect();
            if jobs.is_empty() {
                continue;
            }
            let pooled = pool(o.scene, &jobs);
            for (row, cell) in jobs[0].map.iter().zip(&pooled) {
                let mut r = vec![o.names[m].clone()];
                r.extend(row[..3].iter().chain(cell).map(|v| v.to_string()));
                table.rows.push(r);
            }
            scores(o, m, &jobs, spec, &mut out, &mut scatter);
            maps.push((m, collapse(&grid, &pooled)));
        }
        if maps.is_empty() {
            return out;
        }
        out.push_value(
            "literature",
            "temperature_linear_slope",
            None,
            CHOI_SLOPE,
            None,
            "std(v_x) against v_z, linear with a slope of about 0.2: Choi's experiments above the orifice at large z, v_z varied by the orifice width, as quoted by Guaqueta 2003, 5.6",
        );
        charts(o, &grid, &maps, scatter, &mut out);
        out.tables.push(table);
        out
    }
}

/// Bulk particles per unit height: the volume one d of fall drains at the CKM's density.
fn per_height(scene: &Scene) -> f64 {
    match scene.silo.thickness() {
        Some(t) => 2f64.sqrt() * scene.silo.width() * t,
        None => 2.0 / 3f64.sqrt() * scene.silo.width(),
    }
}

/// The factor taking job `j`'s d per step to units of U.
fn to_u(scene: &Scene, j: &JobOutcome) -> f64 {
    let per_step = j.run.drained / j.run.work.steps.max(1) as f64;
    per_height(scene) / per_step
}

/// The jobs' maps pooled cell by cell, in U: counts add, means and mean squares are
/// count-weighted. A mean-field model (no counts) keeps its one job's mean and NaN spreads.
fn pool(scene: &Scene, jobs: &[&JobOutcome]) -> Vec<Cell> {
    let cells = jobs[0].map.len();
    (0..cells)
        .map(|k| {
            if jobs[0].map[k][3].is_nan() {
                let f = to_u(scene, jobs[0]);
                let r = &jobs[0].map[k];
                return [f64::NAN, r[4] * f, r[5] * f, f64::NAN, f64::NAN];
            }
            let mut acc = [0.0; 5];
            for j in jobs {
                let f = to_u(scene, j);
                let r: &MapRow = &j.map[k];
                let n = r[3];
                if n == 0.0 {
                    continue;
                }
                acc[0] += n;
                acc[1] += n * r[4] * f;
                acc[2] += n * r[5] * f;
                // A cell of one sample has no spread of its own: its square is the mean's.
                let (sx, sz) = if n < 2.0 { (0.0, 0.0) } else { (r[6], r[7]) };
                acc[3] += n * (sx * sx + r[4] * r[4]) * f * f;
                acc[4] += n * (sz * sz + r[5] * r[5]) * f * f;
            }
            cell_of(acc)
        })
        .collect()
}

/// A pooled cell from its count and sums `[n, sum x, sum z, sum x^2, sum z^2]`.
fn cell_of(acc: [f64; 5]) -> Cell {
    let n = acc[0];
    if n == 0.0 {
        return [0.0, f64::NAN, f64::NAN, f64::NAN, f64::NAN];
    }
    let (mx, mz) = (acc[1] / n, acc[2] / n);
    let sd = |sq: f64, m: f64| {
        if n < 2.0 {
            f64::NAN
        } else {
            (sq / n - m * m).max(0.0).sqrt()
        }
    };
    [n, mx, mz, sd(acc[3], mx), sd(acc[4], mz)]
}

/// The map through the thickness: cells of one (x, z) pooled over y, row-major from the
/// floor up, as the heat panels draw them.
fn collapse(grid: &MapGrid, cells: &[Cell]) -> Vec<Cell> {
    if grid.ny == 1 {
        return cells.to_vec();
    }
    (0..grid.nx * grid.nz)
        .map(|k| {
            let (ix, iz) = (k % grid.nx, k / grid.nx);
            let column: Vec<&Cell> = (0..grid.ny)
                .map(|iy| &cells[(iz * grid.ny + iy) * grid.nx + ix])
                .collect();
            if column[0][0].is_nan() {
                let mean = |i: usize| column.iter().map(|c| c[i]).sum::<f64>() / grid.ny as f64;
                return [f64::NAN, mean(1), mean(2), f64::NAN, f64::NAN];
            }
            let mut acc = [0.0; 5];
            for c in column.iter().filter(|c| c[0] > 0.0) {
                acc[0] += c[0];
                acc[1] += c[0] * c[1];
                acc[2] += c[0] * c[2];
                acc[3] += c[0] * (c[3].max(0.0).powi(2) + c[1] * c[1]);
                acc[4] += c[0] * (c[4].max(0.0).powi(2) + c[2] * c[2]);
            }
            cell_of(acc)
        })
        .collect()
}

/// The cells the temperature fit takes: enough particle-steps, moving down, fluctuating.
fn fit_cells(cells: &[Cell], min_samples: f64) -> Vec<usize> {
    (0..cells.len())
        .filter(|&k| {
            let c = &cells[k];
            c[0] >= min_samples && c[2] > 0.0 && c[3] > 0.0 && c[3].is_finite()
        })
        .collect()
}

/// The log-log and the straight-line slope of std(v_x) against v_z over `chosen` cells.
fn slopes(cells: &[Cell], chosen: &[usize]) -> (f64, f64) {
    let usable: Vec<&Cell> = chosen
        .iter()
        .map(|&k| &cells[k])
        .filter(|c| c[2] > 0.0 && c[3] > 0.0)
        .collect();
    if usable.len() < 3 {
        return (f64::NAN, f64::NAN);
    }
    let log: Vec<(f64, f64)> = usable.iter().map(|c| (c[2].ln(), c[3].ln())).collect();
    let linear: Vec<(f64, f64)> = usable.iter().map(|c| (c[2], c[3])).collect();
    (fit_line(&log).0, fit_line(&linear).0)
}

/// One fitted slope and its jackknife interval over replicas (none with one replica).
fn with_interval(value: f64, leave_one_out: &[f64]) -> Estimate {
    let finite = leave_one_out.iter().all(|v| v.is_finite());
    let interval = (leave_one_out.len() >= 2 && finite && value.is_finite()).then(|| {
        let half = jackknife_ci(leave_one_out);
        (value - half, value + half)
    });
    Estimate { value, interval }
}

/// Model `m`'s scores, and its scatter points (v_z, std v_x) with the fitted line.
fn scores(
    o: &Outcomes,
    m: usize,
    jobs: &[&JobOutcome],
    spec: &MapSpec,
    out: &mut Scored,
    scatter: &mut Vec<Scatter>,
) {
    let name = &o.names[m];
    let pooled = pool(o.scene, jobs);
    if let Some(r) = o.reference_of(m) {
        let reference: Vec<&JobOutcome> =
            o.of(r).into_iter().filter(|j| !j.map.is_empty()).collect();
        if !reference.is_empty() {
            out.push_estimate(
                name,
                "velocity_map_l2",
                None,
                map_distance(o.scene, jobs, &reference),
                &format!(
                    "relative L2 over the map's cells of the expected v_z from {}'s (in U), replica noise subtracted; cells every replica of both fills",
                    o.names[r]
                ),
            );
        }
    }
    let mean_field = pooled.iter().all(|c| c[0].is_nan());
    if mean_field {
        for score in ["temperature_slope", "temperature_linear_slope"] {
            out.push_value(
                name,
                score,
                None,
                f64::NAN,
                None,
                "not predicted (the mean field only: no fluctuations)",
            );
        }
        return;
    }
    let chosen = fit_cells(&pooled, spec.min_samples);
    let (log_slope, linear_slope) = slopes(&pooled, &chosen);
    let leave_one_out: Vec<(f64, f64)> = (0..jobs.len())
        .filter(|_| jobs.len() >= 2)
        .map(|skip| {
            let rest: Vec<&JobOutcome> = jobs
                .iter()
                .enumerate()
                .filter(|&(k, _)| k != skip)
                .map(|(_, j)| *j)
                .collect();
            slopes(&pool(o.scene, &rest), &chosen)
        })
        .collect();
    let how = format!(
        "least squares over the {} cells with at least {} particle-steps (all {} replicas pooled), v_z > 0; 95 % jackknife interval over replicas",
        chosen.len(),
        number::plain(spec.min_samples),
        jobs.len()
    );
    out.push_estimate(
        name,
        "temperature_slope",
        None,
        with_interval(
            log_slope,
            &leave_one_out.iter().map(|s| s.0).collect::<Vec<_>>(),
        ),
        &format!("d ln std(v_x) / d ln v_z, {how}"),
    );
    out.push_estimate(
        name,
        "temperature_linear_slope",
        None,
        with_interval(
            linear_slope,
            &leave_one_out.iter().map(|s| s.1).collect::<Vec<_>>(),
        ),
        &format!("d std(v_x) / d v_z, {how}"),
    );
    let points: Vec<(f64, f64)> = chosen
        .iter()
        .map(|&k| (pooled[k][2], pooled[k][3]))
        .collect();
    let line = log_slope.is_finite().then(|| {
        let log: Vec<(f64, f64)> = points.iter().map(|p| (p.0.ln(), p.1.ln())).collect();
        fit_line(&log)
    });
    scatter.push((m, points, line));
}

/// `velocity_map_l2` of `jobs` from `reference`: each replica's v_z map in U as a profile
/// over the cells every replica of both sets has samples in (a mean-field map has all).
fn map_distance(scene: &Scene, jobs: &[&JobOutcome], reference: &[&JobOutcome]) -> Estimate {
    let maps = |set: &[&JobOutcome]| -> Vec<Vec<f64>> {
        set.iter()
            .map(|j| {
                let f = to_u(scene, j);
                j.map
                    .iter()
                    .map(|r| if r[3] == 0.0 { f64::NAN } else { r[5] * f })
                    .collect()
            })
            .collect()
    };
    let (a, b) = (maps(jobs), maps(reference));
    let keep: Vec<usize> = (0..a[0].len())
        .filter(|&k| a.iter().chain(&b).all(|m| m[k].is_finite()))
        .collect();
    let profile =
        |m: &Vec<f64>| -> Vec<(f64, f64)> { keep.iter().map(|&k| (k as f64, m[k])).collect() };
    let (pa, pb): (Vec<_>, Vec<_>) = (
        a.iter().map(profile).collect(),
        b.iter().map(profile).collect(),
    );
    let ra: Vec<&[(f64, f64)]> = pa.iter().map(|p| p.as_slice()).collect();
    let rb: Vec<&[(f64, f64)]> = pb.iter().map(|p| p.as_slice()).collect();
    profile_distance_estimate(&ra, &rb)
}

/// The `q` quantile (0..1) of the finite values, 0 for none.
fn quantile(mut values: Vec<f64>, q: f64) -> f64 {
    values.retain(|v| v.is_finite());
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * q).round() as usize]
}

/// `v` rounded up to two significant digits (a colour bar's end).
fn round_up(v: f64) -> f64 {
    if v <= 0.0 || !v.is_finite() {
        return 1.0;
    }
    let scale = 10f64.powf(v.log10().floor() - 1.0);
    (v / scale).ceil() * scale
}

/// The four heat maps and the scatter, with their captions.
fn charts(
    o: &Outcomes,
    grid: &MapGrid,
    maps: &[(usize, Vec<Cell>)],
    scatter: Vec<Scatter>,
    out: &mut Scored,
) {
    heat_maps(o, grid, maps, out);
    temperature_scatter(o, &scatter, out);
}

/// The heat maps of mean v_z, v_x and their spreads, one panel a model, with captions.
fn heat_maps(o: &Outcomes, grid: &MapGrid, maps: &[(usize, Vec<Cell>)], out: &mut Scored) {
    let (w, h) = (o.scene.silo.width(), o.scene.silo.height());
    let replicas = |m: usize| {
        let n = o.of(m).len();
        format!(
            "{} ({n} {})",
            o.names[m],
            if n == 1 { "run" } else { "replicas" }
        )
    };
    let quantities: [(&str, usize, &str, bool); 4] = [
        ("map_v_z.svg", 2, "mean v_z (downward)", false),
        ("map_v_x.svg", 1, "mean v_x", true),
        (
            "map_std_v_x.svg",
            3,
            "std(v_x), granular temperature",
            false,
        ),
        (
            "map_std_v_z.svg",
            4,
            "std(v_z), granular temperature",
            false,
        ),
    ];
    for (file, index, what, signed) in quantities {
        let shown: Vec<&(usize, Vec<Cell>)> = maps
            .iter()
            .filter(|(_, cells)| cells.iter().any(|c| c[index].is_finite()))
            .collect();
        if shown.is_empty() {
            continue;
        }
        let all: Vec<f64> = shown
            .iter()
            .flat_map(|(_, cells)| {
                cells
                    .iter()
                    .map(|c| if signed { c[index].abs() } else { c[index] })
            })
            .collect();
        let top = round_up(quantile(all, 0.99));
        let range = if signed { (-top, top) } else { (0.0, top) };
        let panels: Vec<HeatPanel> = shown
            .iter()
            .map(|(m, cells)| HeatPanel {
                title: o.names[*m].clone(),
                nx: grid.nx,
                bin: grid.size[0],
                values: cells.iter().map(|c| c[index]).collect(),
            })
            .collect();
        out.charts.push((
            file.into(),
            svg::heat_panels(
                &format!(
                    "{what} on {} d cells, in units of the mean descent speed U",
                    number::short(grid.size[0])
                ),
                w,
                h,
                &panels,
                range,
                "[U]",
            ),
        ));
        let left_out: Vec<&str> = maps
            .iter()
            .filter(|(m, _)| !shown.iter().any(|(s, _)| s == m))
            .map(|(m, _)| o.names[*m].as_str())
            .collect();
        out.captions.push((
            file.into(),
            format!(
                "{} of every model on {} d cells (averaged through the thickness), all replicas pooled: {}. Unit: U, the silo's mean descent speed (the drained volume per step over the bulk particles per unit height), so a plug flow would be 1 everywhere. {} The colour runs from {} (white) to {} (near black), monotone in lightness; values beyond are drawn at the end (the 1 % fastest cells, near the orifice), and blank cells had no particle.{}",
                crate::compare::report::capitalise(what),
                number::short(grid.size[0]),
                shown.iter().map(|(m, _)| replicas(*m)).collect::<Vec<_>>().join(", "),
                if signed {
                    "Positive v_x is towards larger x: the flow converges on the orifice, so the halves have opposite signs (light left of the orifice, dark right), and mid blue is 0."
                } else if index >= 3 {
                    "A spread is that of one model step's displacement, so it depends on what a step is: read a model's pattern, and compare models' levels only loosely."
                } else {
                    "The thesis's Fig. 8 (bottom) is this map for its spot model."
                },
                number::plain(range.0),
                number::plain(range.1),
                if left_out.is_empty() {
                    String::new()
                } else {
                    format!(" Not drawn: {} (the mean field only, no fluctuations).", left_out.join(", "))
                }
            ),
        ));
    }
}

/// The thesis's Fig. 12: std(v_x) against v_z per cell, with each model's log-log line.
fn temperature_scatter(o: &Outcomes, scatter: &[Scatter], out: &mut Scored) {
    if scatter.is_empty() {
        return;
    }
    let mut series = Vec::new();
    let mut lines = Vec::new();
    for (m, points, line) in scatter {
        series.push(Series {
            label: format!("{} cells", o.names[*m]),
            points: points.clone(),
            style: STYLES[*m % STYLES.len()],
            markers_only: true,
        });
        if let (Some((slope, intercept)), false) = (line, points.is_empty()) {
            let lo = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
            let hi = points.iter().map(|p| p.0).fold(0.0, f64::max);
            lines.push(Series {
                label: format!("{} fit, slope {}", o.names[*m], number::sig(*slope, 3)),
                points: [lo, hi]
                    .iter()
                    .map(|&v| (v, (intercept + slope * v.ln()).exp()))
                    .collect(),
                style: STYLES[*m % STYLES.len()],
                markers_only: false,
            });
        }
    }
    series.extend(lines);
    out.charts.push((
        "temperature_scatter.svg".into(),
        Chart {
            title: "std(v_x) against v_z, one point per cell".into(),
            x_label: "v_z [U]".into(),
            y_label: "std(v_x) [U]".into(),
            series,
            log_x: true,
            log_y: true,
            scatter: true,
        }
        .to_svg(),
    ));
    out.captions.push((
        "temperature_scatter.svg".into(),
        format!(
            "The thesis's Fig. 12 (log-log): std(v_x) against v_z, one point per map cell with enough particle-steps and v_z > 0 (all replicas pooled), with each model's least-squares line in log-log; its slope is `temperature_slope`, the straight-line slope `temperature_linear_slope` (Choi measured about {CHOI_SLOPE}, in a near-uniform region above the orifice, varying v_z by the orifice width: a different measurement, so read it loosely). Both axes are logarithmic: each labelled decade is ten times the one below. The CKM predicts no fluctuations and has no points."
        ),
    ));
}
