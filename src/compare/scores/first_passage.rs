//! `b_p` by the literature's definition (Choi et al., PRL 92, 174301, 2004; Choi, Kudrolli and
//! Bazant 2005): the lateral variance of particle displacement against the drop at which each
//! particle *first reaches* that drop, the mean displacement of the particles that started in
//! the same cell removed, and b_p half the slope of variance against drop.
//!
//! Why a second rule beside the within-cell regression of [`super::diffusion::diffusion`]:
//! sampled at fixed times, particles of one cell have dropped different distances, and a
//! regression of dx on drop takes out with the mean flow whatever part of the diffusion
//! correlates with the drop; at a rung of first passage every particle of a group has dropped
//! the same distance, so only the start-cell mean is removed and nothing else.

use super::diffusion::{DriftRemoval, MIN_GROUP};
use crate::probe::diffusion::{DiffusionSample, PASSAGE_STEP};
use std::collections::BTreeMap;

/// A (start cell, rung) group counts only when it holds at least this share of the cell's
/// particles that could reach the rung (started high enough to pass it above
/// `DriftRemoval::above`): a rung that only the cell's fastest particles have reached by the
/// end of the run would sample them alone, and their lateral spread need not be the cell's.
pub const COMPLETE: f64 = 0.9;

/// The first-passage diffusion of `passages` (every particle's rung 0, its start, and its
/// rungs; several replicas' particles may be pooled): per rung above 0, the pooled variance of
/// dx about each start cell's (`removal.cell`) mean over the groups that count (at least
/// [`MIN_GROUP`] particles and [`COMPLETE`] of the cell's), as `(drop [d], variance [d^2],
/// degrees of freedom)`; and `b_p` (d), half the slope of the line through the points with
/// drops in `removal.fit`, weighted by their degrees of freedom (NaN with fewer than two).
pub fn first_passage(
    passages: &[DiffusionSample],
    removal: &DriftRemoval,
) -> (Vec<(f64, f64, usize)>, f64) {
    let cell = |p: &DiffusionSample| {
        (
            (p.x0 / removal.cell[0]).floor() as i64,
            (p.z0 / removal.cell[1]).floor() as i64,
        )
    };
    // Each cell's start heights (rung 0), to count who could reach a rung.
    let mut starts: BTreeMap<(i64, i64), Vec<f64>> = BTreeMap::new();
    // (rung, cell) -> the dx of its passages.
    let mut groups: BTreeMap<(i64, (i64, i64)), Vec<f64>> = BTreeMap::new();
    for p in passages {
        let rung = (p.drop / PASSAGE_STEP).round() as i64;
        if rung == 0 {
            starts.entry(cell(p)).or_default().push(p.z0);
        } else if p.z0 - p.drop >= removal.above {
            groups.entry((rung, cell(p))).or_default().push(p.dx);
        }
    }
    for z0 in starts.values_mut() {
        z0.sort_by(f64::total_cmp);
    }
    // Per rung: (sum of squares about the cell means, degrees of freedom).
    let mut levels: BTreeMap<i64, (f64, usize)> = BTreeMap::new();
    for (&(rung, c), dx) in &groups {
        let drop = rung as f64 * PASSAGE_STEP;
        let could = starts.get(&c).map_or(0, |z0| {
            z0.len() - z0.partition_point(|&z| z < removal.above + drop)
        });
        let n = dx.len();
        if n < MIN_GROUP || (n as f64) < COMPLETE * could as f64 {
            continue;
        }
        let mean = dx.iter().sum::<f64>() / n as f64;
        let level = levels.entry(rung).or_insert((0.0, 0));
        level.0 += dx.iter().map(|x| (x - mean).powi(2)).sum::<f64>();
        level.1 += n - 1;
    }
    let points: Vec<(f64, f64, usize)> = levels
        .iter()
        .map(|(&rung, &(ss, dof))| (rung as f64 * PASSAGE_STEP, ss / dof as f64, dof))
        .collect();
    let fit: Vec<(f64, f64, f64)> = points
        .iter()
        .filter(|p| (removal.fit[0]..=removal.fit[1]).contains(&p.0))
        .map(|p| (p.0, p.1, p.2 as f64))
        .collect();
    let b_p = if fit.len() >= 2 {
        super::diffusion::weighted_slope(&fit) / 2.0
    } else {
        f64::NAN
    };
    (points, b_p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::probe::diffusion::Passages;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    use rand_xoshiro::Xoshiro256PlusPlus;
    use statrs::distribution::{ContinuousCDF, StudentsT};

    /// Cells 1 d wide and 2 d high; every drop from 1 d fitted.
    const REMOVAL: DriftRemoval = DriftRemoval {
        cell: [1.0, 2.0],
        above: 0.0,
        fit: [1.0, f64::INFINITY],
    };

    /// One synthetic run: 20 x 4 start cells of 12 particles each (x 10-30 d, z 40-48 d),
    /// each particle falling at its own speed (0.05 d per step times 1 +- 0.2 uniform), with a
    /// lateral mean drift per unit drop that differs from cell to cell (a converging flow,
    /// `-0.05 (cell centre - 20)`) and lateral Brownian steps of variance `2 b_p` per unit of
    /// drop. Returns the first passages (every step observed) and 8 fixed-time snapshots of
    /// (x0, z0, drop, dx) for the cell rule.
    fn run(b_p: f64, seed: u64) -> (Vec<DiffusionSample>, Vec<Vec<DiffusionSample>>) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut passages = Passages::new(0.0, 12.0);
        let mut particles = Vec::new();
        for i in 0..20 {
            for k in 0..4 {
                for _ in 0..12 {
                    let x0 = 10.0 + i as f64 + rng.random::<f64>();
                    let z0 = 40.0 + 2.0 * k as f64 + 2.0 * rng.random::<f64>();
                    let speed = 0.05 * (0.8 + 0.4 * rng.random::<f64>());
                    let drift = -0.05 * (10.5 + i as f64 - 20.0);
                    passages.start(x0, z0);
                    particles.push((x0, z0, speed, drift, x0, z0));
                }
            }
        }
        let mut snapshots = Vec::new();
        for step in 1..=240 {
            for (k, p) in particles.iter_mut().enumerate() {
                let fall = p.2;
                let noise: f64 = rng.sample(StandardNormal);
                p.4 += p.3 * fall + (2.0 * b_p * fall).sqrt() * noise;
                p.5 -= fall;
                passages.observe(k, Some((p.4, p.5)));
            }
            if step % 30 == 0 {
                snapshots.push(
                    particles
                        .iter()
                        .map(|p| DiffusionSample {
                            x0: p.0,
                            z0: p.1,
                            drop: p.1 - p.5,
                            dx: p.4 - p.0,
                        })
                        .collect(),
                );
            }
        }
        (passages.found, snapshots)
    }

    /// `runs` independent runs of b_p by both rules.
    fn estimates(b_p: f64, runs: u64) -> (Vec<f64>, Vec<f64>) {
        (0..runs)
            .map(|seed| {
                let (passages, snapshots) = run(b_p, 1000 + seed);
                (
                    first_passage(&passages, &REMOVAL).1,
                    super::super::diffusion::diffusion(&snapshots, &REMOVAL).1,
                )
            })
            .unzip()
    }

    /// The t statistic of `values` against `truth`.
    fn t_of(values: &[f64], truth: f64) -> f64 {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean - truth) / (var / n).sqrt()
    }

    #[test]
    fn both_rules_recover_a_planted_b_p_under_a_cell_by_cell_drift() {
        // b_p = 0.0025 b at b = 1.3 d, the literature's level.
        let known = 0.0025 * 1.3;
        let runs = 24;
        let (passage, cell) = estimates(known, runs);
        // Each run's estimate is a smooth function of 960 particles' displacements, so near
        // normal; the runs are independent, so the mean over them against the truth is a
        // Student t with runs - 1 dof. A false failure (the rule unbiased) is rarer than 1e-6
        // at the two-sided quantile 1 - 5e-7; a bias of 5 % would be seen at about 20 t units.
        let limit = StudentsT::new(0.0, 1.0, runs as f64 - 1.0)
            .unwrap()
            .inverse_cdf(1.0 - 5e-7);
        for (rule, values) in [("first passage", &passage), ("cell", &cell)] {
            let t = t_of(values, known);
            let mean = values.iter().sum::<f64>() / values.len() as f64;
            eprintln!("{rule}: mean b_p {mean:.6} against {known:.6}, t = {t:.2}");
            assert!(t.abs() < limit, "{rule}: t = {t} (limit {limit})");
            // And precise: the mean within 3 % of the truth (its standard error is about
            // 0.6 % for first passage), so an unbiased but useless rule fails too.
            assert!((mean - known).abs() < 0.03 * known, "{rule}: {mean}");
        }
    }

    #[test]
    fn pure_advection_gives_zero_by_both_rules() {
        // No lateral noise: the drift is removed exactly, whatever the speeds.
        let (passage, cell) = estimates(0.0, 2);
        for b_p in passage.iter().chain(&cell) {
            assert!(b_p.abs() < 1e-12, "b_p {b_p}");
        }
    }

    #[test]
    fn a_rung_only_the_fastest_reached_is_left_out() {
        // One cell of 10 particles, all passing 0.5 d, only 5 passing 1 d: that rung is
        // under COMPLETE of the cell and gives no point.
        let mut found = Vec::new();
        for k in 0..10 {
            let (x0, z0) = (0.5, 10.0 + 0.1 * k as f64);
            found.push(DiffusionSample {
                x0,
                z0,
                drop: 0.0,
                dx: 0.0,
            });
            found.push(DiffusionSample {
                x0,
                z0,
                drop: 0.5,
                dx: 0.01 * k as f64,
            });
            if k < 5 {
                found.push(DiffusionSample {
                    x0,
                    z0,
                    drop: 1.0,
                    dx: 0.0,
                });
            }
        }
        let removal = DriftRemoval {
            cell: [1.0, 2.0],
            above: 0.0,
            fit: [0.0, f64::INFINITY],
        };
        let (points, b_p) = first_passage(&found, &removal);
        assert_eq!(points.len(), 1);
        assert!(b_p.is_nan());
        // The variance of 0, 0.01, ..., 0.09 about its mean, on 9 dof.
        let var = (0..10)
            .map(|k| (0.01 * k as f64 - 0.045).powi(2))
            .sum::<f64>()
            / 9.0;
        assert!((points[0].1 - var).abs() < 1e-15);
    }
}
