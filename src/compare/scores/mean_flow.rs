//! Mean flow: each model's replica-mean flux-normalised v_z(x) at every profile height, its
//! relative L2 distance from the reference model (`mean_flow_l2`) and from reference data
//! (`data_l2`), and where the data give standard errors the reduced chi-squared of the model
//! against them (`data_chi2`), with the profile charts.

use super::{Outcomes, ScoreFamily, Scored};
use crate::compare::reference_noise::{
    DRAWS, NoisyReference, block_bootstrap, block_length, distance_to_noisy,
};
use crate::compare::stats::{mean_ci, profile_distance_estimate};
use crate::model::Needs;
use crate::probe::Table;
use crate::report::svg::{Chart, STYLES, Series};
use crate::scene::Scene;

/// The mean-flow family.
pub struct MeanFlow;

impl ScoreFamily for MeanFlow {
    fn names(&self) -> &'static [&'static str] {
        &["mean_flow_l2", "data_l2", "data_chi2"]
    }

    fn needs(&self, scene: &Scene) -> Needs {
        super::velocity_if_profiled(scene)
    }

    fn score(&self, o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        let mut table = Table::new(
            "profiles",
            &[
                "model",
                "height [d]",
                "x [d]",
                "v_z / Q [1/d]",
                "ci95 [1/d]",
            ],
        );
        for k in 0..o.heights.len() {
            let chart = height(o, k, &mut table, &mut out);
            out.captions
                .push((chart.0.clone(), caption(o, o.heights[k])));
            out.charts.push(chart);
        }
        out.tables.push(table);
        out
    }
}

/// The rows, scores and chart of height index `k`.
fn height(o: &Outcomes, k: usize, table: &mut Table, out: &mut Scored) -> (String, String) {
    let h = o.heights[k];
    let mut series = Vec::new();
    for (m, name) in o.names.iter().enumerate() {
        let mean = o.mean_profile(m, k);
        let jobs = o.of(m);
        for (i, bin) in mean.iter().enumerate() {
            let (_, ci) = mean_ci(
                &jobs
                    .iter()
                    .map(|j| j.profiles[k].1[i].1)
                    .collect::<Vec<_>>(),
            );
            table.rows.push(vec![
                name.clone(),
                h.to_string(),
                bin.0.to_string(),
                bin.1.to_string(),
                ci.map_or(String::new(), |c| c.to_string()),
            ]);
        }
        let replicas: Vec<&[(f64, f64)]> =
            jobs.iter().map(|j| j.profiles[k].1.as_slice()).collect();
        if let Some(r) = o.reference_of(m) {
            let jobs_r = o.of(r);
            let reference: Vec<&[(f64, f64)]> =
                jobs_r.iter().map(|j| j.profiles[k].1.as_slice()).collect();
            let (estimate, note) = match one_run(&jobs_r, k) {
                Some(noisy) => (
                    distance_to_noisy(&replicas, &noisy),
                    format!(
                        "relative L2 of the expected v_z / Q from {}'s, replica noise and the reference's own noise subtracted; the interval holds both (the reference's from a circular block bootstrap over its {} steps, blocks of {}, {} draws)",
                        o.names[r], noisy.steps, noisy.block, DRAWS
                    ),
                ),
                None => (
                    profile_distance_estimate(&replicas, &reference),
                    format!(
                        "relative L2 of the expected v_z / Q from {}'s, replica noise subtracted",
                        o.names[r]
                    ),
                ),
            };
            out.push_estimate(name, "mean_flow_l2", Some(h), estimate, &note);
        }
        if let Some(reference) = o.data.and_then(|d| d.profile_on(h, &mean)) {
            out.push_estimate(
                name,
                "data_l2",
                Some(h),
                profile_distance_estimate(&replicas, &[reference.bins.as_slice()]),
                &format!(
                    "relative L2 of the expected v_z / Q from the reference data ({}), replica noise subtracted",
                    reference.matched.describe()
                ),
            );
            if let Some(se) = &reference.se {
                let (value, note) = chi_squared(&replicas, &reference.bins, se);
                out.push_value(
                    name,
                    "data_chi2",
                    Some(h),
                    value,
                    None,
                    &format!("{note} ({})", reference.matched.describe()),
                );
            }
        }
        series.push(Series {
            label: name.clone(),
            points: mean,
            style: series_style(m),
            markers_only: false,
        });
    }
    if let Some(reference) = o.data.and_then(|d| d.profile_on(h, &series[0].points)) {
        let reference = reference.bins;
        for bin in &reference {
            table.rows.push(vec![
                "data".into(),
                h.to_string(),
                bin.0.to_string(),
                bin.1.to_string(),
                String::new(),
            ]);
        }
        series.push(Series {
            label: "reference data".into(),
            points: reference,
            // The style after the models', so the data look like none of them.
            style: series_style(o.names.len()),
            markers_only: true,
        });
    }
    (
        format!("profile_{h}.svg"),
        Chart {
            title: format!("Flux-normalised v_z at z = {h} d"),
            x_label: "x [d]".into(),
            y_label: "v_z / Q [1/d]".into(),
            series,
            log_x: false,
            log_y: false,
            scatter: false,
        }
        .to_svg(),
    )
}

/// The style of chart series `index`: the list's, wrapping after its last.
fn series_style(index: usize) -> crate::report::svg::Style {
    STYLES[index % STYLES.len()]
}

/// The block bootstrap of a one-run reference (a DEM: one job that kept its profiles step
/// by step) at height index `k`; `None` for a reference with replicas or without steps.
fn one_run(jobs: &[&crate::compare::jobs::JobOutcome], k: usize) -> Option<NoisyReference> {
    let [job] = jobs else { return None };
    if job.profile_steps.len() < 2 {
        return None;
    }
    let bins = &job.profiles.get(k)?.1;
    let width = bins.get(1).map_or(1.0, |b| b.0) - bins.first()?.0;
    let steps: Vec<&[f64]> = job
        .profile_steps
        .iter()
        .filter_map(|s| s.get(k).map(|b| b.as_slice()))
        .collect();
    // A fixed stream per height: the same comparison gives the same intervals.
    Some(block_bootstrap(
        &steps,
        width,
        block_length(steps.len()),
        DRAWS,
        0x5eed_0000 + k as u64,
    ))
}

/// The reduced chi-squared of the replica-mean profile of `replicas` against the data `bins`
/// with standard errors `se` (both per bin, flux-normalised): `sum (m - d)^2 / (se_d^2 +
/// se_m^2) / (n - 1)` over the n bins where the data give a positive error, `se_m` the
/// standard error of the replica mean (zero with one replica), n - 1 degrees of freedom
/// because both profiles are normalised to unit flux (one linear constraint); and its note
/// with chi^2, n and the p-value (the bins taken as independent; at an interpolated height the
/// interpolation's own error is not in the budget).
fn chi_squared(replicas: &[&[(f64, f64)]], bins: &[(f64, f64)], se: &[f64]) -> (f64, String) {
    let n = replicas.len() as f64;
    let (mut chi2, mut dof) = (0.0, 0usize);
    for (i, (&(_, d), &e)) in bins.iter().zip(se).enumerate() {
        let values: Vec<f64> = replicas.iter().map(|r| r[i].1).collect();
        let mean = values.iter().sum::<f64>() / n;
        let model_var = if values.len() > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0) / n
        } else {
            0.0
        };
        if e.is_finite() && e > 0.0 {
            chi2 += (mean - d).powi(2) / (e * e + model_var);
            dof += 1;
        }
    }
    // Unit flux on both sides ties the bins by one constraint.
    let dof = dof.saturating_sub(1);
    if dof == 0 {
        return (
            f64::NAN,
            "reduced chi-squared: fewer than two bins where the data give a positive error".into(),
        );
    }
    let p = statrs::distribution::ChiSquared::new(dof as f64)
        .map(|c| statrs::distribution::ContinuousCDF::sf(&c, chi2))
        .unwrap_or(f64::NAN);
    (
        chi2 / dof as f64,
        format!(
            "reduced chi-squared of the expected v_z / Q against the data's standard errors and the replica mean's: chi^2 = {chi2:.4} on {dof} degrees of freedom (bins less one for the flux), p = {p:.3e}"
        ),
    )
}

/// The caption of the profile chart at height `h` (d).
fn caption(o: &Outcomes, h: f64) -> String {
    let replicas: Vec<String> = (0..o.names.len())
        .map(|m| {
            let n = o.of(m).len();
            format!(
                "{} {n} {}",
                o.names[m],
                if n == 1 { "run" } else { "replicas" }
            )
        })
        .collect();
    format!(
        "The downward velocity v_z across the silo at z = {} d, divided by the flux Q so every model's curve has unit area, averaged over each model's replicas ({}){}. A narrower, taller peak means a smaller b; `mean_flow_l2` is the debiased distance between these expected curves. Particle models' curves are noisy bin by bin; the noise is what the debiasing subtracts.",
        crate::report::number::short(h),
        replicas.join(", "),
        if o.data.is_some() {
            "; markers without a line are the reference data"
        } else {
            ""
        }
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compare::jobs::JobOutcome;

    /// Four bins: the replicas' mean 2, 2, 2, 5 with the mean's variance 1, 0, 1, 0 (two
    /// replicas 1 | 3, 2 | 2, 3 | 1, 5 | 5: sample variance over 2); the data 1, 2, 4, 3 with
    /// errors 1, 2, 0 and infinity. Only the first two bins count (a zero or infinite error
    /// is no error bar): chi^2 = 1 / (1 + 1) + 0 / 4 = 0.5 on 2 - 1 = 1 degree of freedom,
    /// p = P(chi^2_1 > 0.5) = 0.4795.
    #[test]
    fn chi_squared_counts_the_bins_with_errors_and_the_replica_means_own() {
        let a = [(0.5, 1.0), (1.5, 2.0), (2.5, 3.0), (3.5, 5.0)];
        let b = [(0.5, 3.0), (1.5, 2.0), (2.5, 1.0), (3.5, 5.0)];
        let data = [(0.5, 1.0), (1.5, 2.0), (2.5, 4.0), (3.5, 3.0)];
        let se = [1.0, 2.0, 0.0, f64::INFINITY];
        let (value, note) = chi_squared(&[&a, &b], &data, &se);
        assert!((value - 0.5).abs() < 1e-12, "{value}");
        assert!(
            note.contains("chi^2 = 0.5000 on 1 degrees") && note.contains("p = 4.795e-1"),
            "{note}"
        );
        // One replica (the second): no variance of the mean; chi^2 = (3 - 1)^2 / 1 + 0 = 4
        // on 1.
        let (one, _) = chi_squared(&[&b], &data, &se);
        assert!((one - 4.0).abs() < 1e-12, "{one}");
        // Three replicas (1, 3, 2 in the first bin): the mean's variance is the sample
        // variance 1 over 3, so chi^2 = 1 / (1 + 1/3) = 0.75 (two replicas cannot tell
        // dividing by n - 1 = 1 from multiplying by it).
        let c = [(0.5, 2.0), (1.5, 2.0), (2.5, 9.0), (3.5, 1.0)];
        let (three, _) = chi_squared(&[&a, &b, &c], &data, &se);
        assert!((three - 0.75).abs() < 1e-12, "{three}");
        // A single bin with an error leaves no degree of freedom.
        let (none, note) = chi_squared(&[&a, &b], &data, &[1.0, 0.0, 0.0, 0.0]);
        assert!(
            none.is_nan() && note.contains("fewer than two bins"),
            "{none} {note}"
        );
    }

    /// A one-run job with `steps` steps of summed displacements on four bins 0.5 d wide.
    fn one_job(steps: usize) -> JobOutcome {
        let bins: Vec<(f64, f64)> = (0..4).map(|i| (0.25 + 0.5 * i as f64, 0.5)).collect();
        JobOutcome {
            model: 0,
            replica: 0,
            run: crate::driver::ModelRun {
                name: "dem".into(),
                kind: "dem".into(),
                description: String::new(),
                tables: Vec::new(),
                files: Vec::new(),
                work: Default::default(),
                setup_seconds: 0.0,
                warm_up: (0, 0.0),
                warm_up_seconds: 0.0,
                run_seconds: 0.0,
                cpu_seconds: 0.0,
                drained: 1.0,
                stop: crate::model::StopReason::Target,
            },
            profiles: vec![(5.0, bins)],
            paths: Vec::new(),
            particles: Vec::new(),
            drained_origins: Vec::new(),
            diffusion: Vec::new(),
            passages: Vec::new(),
            profile_steps: (0..steps)
                .map(|s| vec![vec![1.0, 2.0 + s as f64, 3.0, 1.0]])
                .collect(),
            interface_points: Vec::new(),
            predicts_particles: true,
            slab_columns: false,
            packing: Vec::new(),
            map: Vec::new(),
            residence: Vec::new(),
        }
    }

    /// A one-run reference with steps is bootstrapped over them, its profile of unit flux on
    /// its own bins' width (0.5 d here: the flux of the summed steps is their sum times 0.5);
    /// replicas, or fewer than two steps, are none.
    #[test]
    fn a_one_run_reference_is_bootstrapped_over_its_steps_on_its_bins_width() {
        let job = one_job(9);
        let noisy = one_run(&[&job], 0).expect("one run with steps");
        assert_eq!((noisy.steps, noisy.block), (9, 3));
        let flux: f64 = noisy.full.iter().sum::<f64>() * 0.5;
        assert!((flux - 1.0).abs() < 1e-12, "{flux}");
        assert!(one_run(&[&one_job(2)], 0).is_some());
        assert!(one_run(&[&one_job(1)], 0).is_none());
        assert!(one_run(&[&job, &job], 0).is_none());
        assert!(one_run(&[&job], 1).is_none());
    }

    #[test]
    fn series_styles_wrap_after_the_last() {
        assert_eq!(series_style(STYLES.len() + 1), STYLES[1]);
        assert_eq!(series_style(2), STYLES[2]);
    }
}
