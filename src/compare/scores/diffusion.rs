//! Particle diffusion: the lateral variance of the window's particles against distance
//! dropped, `b_p` (half its slope, by the literature's first-passage rule, see
//! [`super::first_passage`]) with a jackknife interval over replicas, `b_p_ratio` (that b_p
//! over the model's b, what the literature rows are read against), and `b_p_cell` (the
//! within-cell regression on drop of fixed-time snapshots, [`diffusion`]), with the diffusion
//! chart.

use super::first_passage::first_passage;
use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::jobs::{DIFFUSION_SNAPSHOTS, JobOutcome};
use crate::compare::stats::jackknife_ci;
use crate::model::Needs;
use crate::probe::Table;
use crate::probe::diffusion::{DiffusionSample, PASSAGE_STEP};
use crate::report::number;
use crate::report::svg::{Chart, STYLES, Series, stacked};
use crate::scene::{DiffusionSpec, Scene};
use std::collections::BTreeMap;

/// The diffusion family.
pub struct Diffusion;

/// How the mean drift is taken out of the lateral displacements, and which drops count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriftRemoval {
    /// Start cells: width in x and height in z (d).
    pub cell: [f64; 2],
    /// Only particles now at or above this height (d) count: near the orifice the flow is
    /// fast and far from diffusive.
    pub above: f64,
    /// Drops (d) the fit of variance against drop uses, from and to.
    pub fit: [f64; 2],
}

/// Fewest particles in a (snapshot, start cell) group for it to give a point.
pub const MIN_GROUP: usize = 6;

/// The drift-free lateral variance of one group of particles that started in one cell:
/// least squares of `dx` on start x and drop (the mean flow's displacement varies with both
/// across a cell; with one of them constant in the group it is left out), and the residual
/// variance on the remaining degrees of freedom. Returns `(mean drop, variance, dof)`.
fn residual_variance(group: &[DiffusionSample]) -> Option<(f64, f64, usize)> {
    let n = group.len();
    if n < MIN_GROUP {
        return None;
    }
    let nf = n as f64;
    let mean = |f: fn(&DiffusionSample) -> f64| group.iter().map(f).sum::<f64>() / nf;
    let (mx, ml, md) = (mean(|p| p.x0), mean(|p| p.drop), mean(|p| p.dx));
    let (mut sxx, mut sxl, mut sll, mut sxd, mut sld, mut sdd) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for p in group {
        let (x, l, d) = (p.x0 - mx, p.drop - ml, p.dx - md);
        sxx += x * x;
        sxl += x * l;
        sll += l * l;
        sxd += x * d;
        sld += l * d;
        sdd += d * d;
    }
    // A regressor with (relatively) no spread in the group cannot be fitted: drop it.
    // (Rounding leaves sums of order 1e-30 where the spread is zero in exact arithmetic.)
    let (use_x, use_l) = (
        sxx > 1e-20 * nf * (1.0 + mx * mx),
        sll > 1e-20 * nf * (1.0 + ml * ml),
    );
    let det = sxx * sll - sxl * sxl;
    let (explained, regressors) = if use_x && use_l && det > 1e-9 * sxx * sll {
        let c1 = (sll * sxd - sxl * sld) / det;
        let c2 = (sxx * sld - sxl * sxd) / det;
        (c1 * sxd + c2 * sld, 2)
    } else if use_x {
        (sxd * sxd / sxx, 1)
    } else if use_l {
        (sld * sld / sll, 1)
    } else {
        (0.0, 0)
    };
    let dof = n - 1 - regressors;
    Some((ml, ((sdd - explained) / dof as f64).max(0.0), dof))
}

/// Lateral diffusion as DEM analysts measure it, from snapshots of the window's particles:
/// within each snapshot, particles are grouped by start cell (`removal.cell`), and each
/// group's mean displacement (linear in start x and drop, see `residual_variance`) is removed,
/// so the converging mean flow is not counted as diffusion. Each group of at least
/// `MIN_GROUP` particles now above `removal.above` gives a point (mean drop, residual
/// variance, degrees of freedom); `b_p` (d) is half the slope of the line through the points
/// with drops in `removal.fit`, weighted by their degrees of freedom. Returns the points and
/// `b_p`.
pub fn diffusion(
    snapshots: &[Vec<DiffusionSample>],
    removal: &DriftRemoval,
) -> (Vec<(f64, f64, usize)>, f64) {
    let mut points = Vec::new();
    for sample in snapshots {
        let mut groups: BTreeMap<(i64, i64), Vec<DiffusionSample>> = BTreeMap::new();
        for p in sample
            .iter()
            .filter(|p| p.drop >= 0.0 && p.z0 - p.drop >= removal.above)
        {
            let key = (
                (p.x0 / removal.cell[0]).floor() as i64,
                (p.z0 / removal.cell[1]).floor() as i64,
            );
            groups.entry(key).or_default().push(*p);
        }
        points.extend(groups.values().filter_map(|g| residual_variance(g)));
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let fit: Vec<(f64, f64, f64)> = points
        .iter()
        .filter(|p| (removal.fit[0]..=removal.fit[1]).contains(&p.0))
        .map(|p| (p.0, p.1, p.2 as f64))
        .collect();
    let b_p = if fit.len() >= 2 {
        weighted_slope(&fit) / 2.0
    } else {
        f64::NAN
    };
    (points, b_p)
}

/// Slope of the weighted least-squares line through `(x, y, weight)` points; NaN when the
/// xs do not spread.
pub(super) fn weighted_slope(points: &[(f64, f64, f64)]) -> f64 {
    let w: f64 = points.iter().map(|p| p.2).sum();
    let mx = points.iter().map(|p| p.2 * p.0).sum::<f64>() / w;
    let my = points.iter().map(|p| p.2 * p.1).sum::<f64>() / w;
    let sxx: f64 = points.iter().map(|p| p.2 * (p.0 - mx).powi(2)).sum();
    if sxx > 0.0 {
        points
            .iter()
            .map(|p| p.2 * (p.0 - mx) * (p.1 - my))
            .sum::<f64>()
            / sxx
    } else {
        f64::NAN
    }
}

/// Whether the orifice spans the whole floor, so the mean flow is uniform and has no b to fit.
fn plug_flow(scene: &Scene) -> bool {
    let (cx, _) = scene.silo.orifice().center();
    let half = scene.silo.orifice().half_x();
    cx - half <= 1e-9 && cx + half >= scene.silo.width() - 1e-9
}

impl ScoreFamily for Diffusion {
    fn names(&self) -> &'static [&'static str] {
        &["b_p", "b_p_ratio", "b_p_cell"]
    }

    fn needs(&self, scene: &Scene) -> Needs {
        if scene.compare.diffusion.is_some() {
            Needs::DIFFUSION
        } else {
            Needs::NONE
        }
    }

    fn score(&self, o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        let Some(d) = &o.scene.compare.diffusion else {
            return out;
        };
        let mut table = Table::new(
            "diffusion",
            &[
                "model",
                "rule",
                "drop [d]",
                "drift-free var x [d^2]",
                "degrees of freedom",
            ],
        );
        // One panel per particle model, each on its own axis: the models' variances differ by
        // orders of magnitude (the thesis scene's spot reaches 0.15 d^2 where the void reaches
        // 6), and on one axis the smaller would lie flat on it.
        let mut panels = Vec::new();
        for m in 0..o.names.len() {
            let mut series = Vec::new();
            model(o, m, d, &mut table, &mut series, &mut out);
            if !series.is_empty() {
                panels.push(Chart {
                    title: format!("{}: lateral variance against distance dropped", o.names[m]),
                    x_label: "drop [d]".into(),
                    y_label: "drift-free var x [d^2]".into(),
                    series,
                    log_x: false,
                    log_y: false,
                    scatter: false,
                });
            }
        }
        out.tables.push(table);
        if !panels.is_empty() {
            out.charts.push((
                "diffusion.svg".into(),
                stacked(
                    "Lateral diffusion: one panel per particle model, each on its own scale",
                    &panels,
                ),
            ));
            out.captions.push((
                "diffusion.svg".into(),
                format!(
                    "Drift-free lateral variance of the particles that started in the window (x {} to {} d, z {} to {} d) against the distance they have dropped, all replicas of each model pooled. Series labelled first passage: the literature's b_p (each particle's displacement when it first reaches each drop, its start cell's mean removed; one marker per drop). Series labelled cell rule: b_p_cell (start-cell groups of fixed-time snapshots, dx regressed on start x and drop; one marker per group). Lines have the fitted slope 2 b_p (drawn through the origin, the fit's intercept left out; drops from {} d{} fitted). Each model has its own panel and y scale, so compare the slopes by their b_p values, not by how steep they look. The CKM is absent: a continuum has no particles to diffuse.",
                    number::plain(d.x[0]),
                    number::plain(d.x[1]),
                    number::plain(d.z[0]),
                    number::plain(d.z[1]),
                    number::plain(d.fit_from),
                    d.fit_to
                        .map_or(String::new(), |t| format!(" to {} d", number::plain(t)))
                ),
            ));
        }
        out
    }
}

/// Model `m`'s rows, series and scores.
fn model(
    o: &Outcomes,
    m: usize,
    d: &DiffusionSpec,
    table: &mut Table,
    series: &mut Vec<Series>,
    out: &mut Scored,
) {
    let name = &o.names[m];
    let jobs = o.of(m);
    if !jobs[0].predicts_particles {
        out.push_value(
            name,
            "b_p",
            None,
            f64::NAN,
            None,
            "not predicted (no particle diffusion in a continuum model)",
        );
        out.push_value(name, "b_p_ratio", None, f64::NAN, None, "not predicted");
        out.push_value(name, "b_p_cell", None, f64::NAN, None, "not predicted");
        return;
    }
    // Pool the replicas (statistically identical, same starting packing) for the fit; the
    // interval is the jackknife's over replicas.
    let removal = drift_removal(d);
    let leave_out = |rule: &dyn Fn(Option<usize>) -> f64| {
        (jobs.len() > 1).then(|| {
            let leave_one_out: Vec<f64> = jobs.iter().map(|j| rule(Some(j.replica))).collect();
            jackknife_ci(&leave_one_out)
        })
    };
    let passages = |skip: Option<usize>| -> Vec<DiffusionSample> {
        jobs.iter()
            .filter(|j| Some(j.replica) != skip)
            .flat_map(|j| j.passages.iter().copied())
            .collect()
    };
    let (levels, b_p) = first_passage(&passages(None), &removal);
    let ci = leave_out(&|skip| first_passage(&passages(skip), &removal).1);
    let (bins, b_p_cell) = diffusion(&pool(&jobs, None), &removal);
    let ci_cell = leave_out(&|skip| diffusion(&pool(&jobs, skip), &removal).1);
    for (rule, points, slope) in [("first passage", &levels, b_p), ("cell", &bins, b_p_cell)] {
        for b in points {
            table.rows.push(vec![
                name.clone(),
                rule.into(),
                b.0.to_string(),
                b.1.to_string(),
                b.2.to_string(),
            ]);
        }
        let style = STYLES[(2 * m + usize::from(rule == "cell")) % STYLES.len()];
        series.push(Series {
            label: format!("{name} {rule}"),
            points: points.iter().map(|b| (b.0, b.1)).collect(),
            style,
            markers_only: true,
        });
        series.push(Series {
            label: format!("{name} {rule} fit, b_p = {} d", number::sig(slope, 3)),
            points: points
                .iter()
                .filter(|b| (removal.fit[0]..=removal.fit[1]).contains(&b.0))
                .map(|b| (b.0, 2.0 * slope * b.0))
                .collect(),
            style,
            markers_only: false,
        });
    }
    let fit = format!(
        "fit of var x = 2 b_p drop + c for drops from {} d{}; 95 % jackknife interval over replicas (Student t)",
        removal.fit[0],
        d.fit_to.map_or(String::new(), |to| format!(" to {to} d"))
    );
    out.push_value(
        name,
        "b_p",
        None,
        b_p,
        ci,
        &format!(
            "d; first passage (Choi et al. 2004): particles from x in {:?}, z in {:?} d, all replicas pooled; each particle's dx when it first reaches each drop (every {PASSAGE_STEP} d), the mean of its {} x {} d start cell removed, cells holding at least {} % of their particles, passages above z = {} d; {fit}",
            d.x,
            d.z,
            removal.cell[0],
            removal.cell[1],
            super::first_passage::COMPLETE * 100.0,
            removal.above,
        ),
    );
    out.push_value(
        name,
        "b_p_cell",
        None,
        b_p_cell,
        ci_cell,
        &format!(
            "d; cell rule: particles from x in {:?}, z in {:?} d, all replicas pooled, {DIFFUSION_SNAPSHOTS} fixed-time snapshots; drift removed per {} x {} d start cell (linear in start x and drop), particles above z = {} d; {fit}",
            d.x, d.z, removal.cell[0], removal.cell[1], removal.above,
        ),
    );
    // b from the mean flow where it can be fitted; in plug flow (no profile to fit) the
    // model's own parameter.
    let fitted = super::b_fit::overall(o, m);
    let (b, which) =
        if fitted.is_finite() && fitted > 0.0 && o.heights.len() >= 2 && !plug_flow(o.scene) {
            (fitted, "the model's b fitted from its mean flow")
        } else {
            (
                o.scene.models[m].nominal_b(),
                "the model's nominal b (its parameter: no converging flow to fit)",
            )
        };
    out.push_value(
        name,
        "b_p_ratio",
        None,
        b_p / b,
        ci.map(|c| c / b),
        &format!("first-passage b_p over {which}, {b:.4} d"),
    );
}

/// The drift removal a scene's `[compare.diffusion]` asks for.
pub fn drift_removal(d: &DiffusionSpec) -> DriftRemoval {
    DriftRemoval {
        cell: d.cell,
        above: d.above,
        fit: [d.fit_from, d.fit_to.unwrap_or(f64::INFINITY)],
    }
}

/// The snapshots of every replica but `skip`, pooled snapshot by snapshot.
fn pool(jobs: &[&JobOutcome], skip: Option<usize>) -> Vec<Vec<DiffusionSample>> {
    (0..DIFFUSION_SNAPSHOTS)
        .map(|k| {
            jobs.iter()
                .filter(|j| Some(j.replica) != skip)
                .flat_map(|j| j.diffusion[k].iter().copied())
                .collect()
        })
        .collect()
}
