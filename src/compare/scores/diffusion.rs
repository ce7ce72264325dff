//! Particle diffusion: the lateral variance of the window's particles against distance
//! dropped, `b_p` (half its slope) with a jackknife interval over replicas, and `b_p_ratio`
//! (b_p over the model's b), with the diffusion chart.

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::jobs::{DIFFUSION_SNAPSHOTS, JobOutcome};
use crate::compare::stats::{fit_line, jackknife_ci};
use crate::model::Needs;
use crate::probe::Table;
use crate::report::svg::{Chart, STYLES, Series};
use crate::scene::{DiffusionSpec, Scene};

/// The diffusion family.
pub struct Diffusion;

/// Lateral diffusion from snapshots of `(drop, dx)` (d) of the window's particles: within each
/// snapshot, particles are binned by drop (1 d bins, at least 10 particles) and each bin gives
/// a point (mean drop, variance of dx about the bin's mean); `b_p` (d) is half the slope of
/// the least-squares line through the points from a drop of `fit_from` on. Returns the points
/// `(drop, variance, count)` and `b_p`. The window should sit where the mean flow is near
/// uniform: converging streamlines bias the lateral steps (a void model's particle then steps
/// inward with probability p != 1/2 and spreads by 4p(1-p) of the uniform rate).
pub fn diffusion(snapshots: &[Vec<(f64, f64)>], fit_from: f64) -> (Vec<(f64, f64, usize)>, f64) {
    let mut points = Vec::new();
    for sample in snapshots {
        // (sum drop, sum dx, sum dx^2, count) per 1 d bin of drop.
        let mut bins: Vec<(f64, f64, f64, usize)> = Vec::new();
        for &(drop, dx) in sample.iter().filter(|s| s.0 >= 0.0) {
            let k = drop.floor() as usize;
            if bins.len() <= k {
                bins.resize(k + 1, (0.0, 0.0, 0.0, 0));
            }
            bins[k].0 += drop;
            bins[k].1 += dx;
            bins[k].2 += dx * dx;
            bins[k].3 += 1;
        }
        for b in bins.iter().filter(|b| b.3 >= 10) {
            let n = b.3 as f64;
            let mean = b.1 / n;
            points.push((b.0 / n, (b.2 / n - mean * mean) * n / (n - 1.0), b.3));
        }
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let fit: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.0 >= fit_from)
        .map(|p| (p.0, p.1))
        .collect();
    let b_p = if fit.len() >= 2 {
        fit_line(&fit).0 / 2.0
    } else {
        f64::NAN
    };
    (points, b_p)
}

/// Whether the orifice spans the whole floor, so the mean flow is uniform and has no b to fit.
fn plug_flow(scene: &Scene) -> bool {
    let (cx, _) = scene.silo.orifice().center();
    let half = scene.silo.orifice().half_x();
    cx - half <= 1e-9 && cx + half >= scene.silo.width() - 1e-9
}

impl ScoreFamily for Diffusion {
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
            &["model", "replica", "drop [d]", "var x [d^2]", "particles"],
        );
        let mut series = Vec::new();
        for m in 0..o.names.len() {
            model(o, m, d, &mut table, &mut series, &mut out);
        }
        out.tables.push(table);
        out.charts.push((
            "diffusion.svg".into(),
            Chart {
                title: "Lateral variance against distance dropped".into(),
                x_label: "drop [d]".into(),
                y_label: "var x [d^2]".into(),
                series,
                log_x: false,
                log_y: false,
            }
            .to_svg(),
        ));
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
        return;
    }
    // Pool the replicas (statistically identical, same starting packing) for the fit; the
    // interval is the jackknife's over replicas.
    let pooled = |skip: Option<usize>| pool(&jobs, skip);
    let (bins, b_p) = diffusion(&pooled(None), d.fit_from);
    for b in &bins {
        table.rows.push(vec![
            name.clone(),
            "all".into(),
            b.0.to_string(),
            b.1.to_string(),
            b.2.to_string(),
        ]);
    }
    series.push(Series {
        label: name.clone(),
        points: bins.iter().map(|b| (b.0, b.1)).collect(),
        style: STYLES[m % STYLES.len()],
        markers_only: true,
    });
    series.push(Series {
        label: format!("{name} fit, b_p = {b_p:.4} d"),
        points: bins
            .iter()
            .filter(|b| b.0 >= d.fit_from)
            .map(|b| (b.0, 2.0 * b_p * b.0))
            .collect(),
        style: STYLES[m % STYLES.len()],
        markers_only: false,
    });
    let ci = (jobs.len() > 1).then(|| {
        let leave_one_out: Vec<f64> = jobs
            .iter()
            .map(|j| diffusion(&pooled(Some(j.replica)), d.fit_from).1)
            .collect();
        jackknife_ci(&leave_one_out)
    });
    let window = format!(
        "d; particles from x in {:?}, z in {:?} d, all replicas pooled; fit of var x = 2 b_p drop + c from a drop of {} d; 95 % jackknife interval",
        d.x, d.z, d.fit_from
    );
    out.push_value(name, "b_p", None, b_p, ci, &window);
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
        &format!("b_p over {which}, {b:.4} d"),
    );
}

/// The snapshots of every replica but `skip`, pooled snapshot by snapshot.
fn pool(jobs: &[&JobOutcome], skip: Option<usize>) -> Vec<Vec<(f64, f64)>> {
    (0..DIFFUSION_SNAPSHOTS)
        .map(|k| {
            jobs.iter()
                .filter(|j| Some(j.replica) != skip)
                .flat_map(|j| j.diffusion[k].iter().copied())
                .collect()
        })
        .collect()
}
