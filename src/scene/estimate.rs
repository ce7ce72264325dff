//! The scene's resource estimate: each model's own [`Footprint`] (from its settings) plus the
//! probes' and the comparison's share for that model, checked job by job against the
//! [`Budget`] during validation, before anything is allocated.
//!
//! A job is one (model, replica) run; `run` and `compare` run the same jobs with different
//! probes, so the estimate takes the union of both (an upper bound for either).

use super::{CompareSpec, ModelConfig, ProbeSpec};
use crate::budget::{Budget, Footprint, RunPlan, Term, count};
use crate::error::InvalidField;
use crate::settings::{field, num};
use crate::silo::Silo;

/// Bytes of one row of an output table (a few numbers as strings).
const ROW_BYTES: f64 = 160.0;
/// Followed points per `[compare]` streamline seed for a particle model (a 3 x 3 grid).
const POINTS_PER_SEED: f64 = 9.0;
/// CKM interface tracers per mixing interface (as `compare::jobs`).
const TRACERS_PER_INTERFACE: f64 = 41.0;

/// The run as the models' estimates see it: the target, the cap, and what the probes and the
/// comparison ask of them.
pub(super) fn plan(
    silo: &Silo,
    probes: &[ProbeSpec],
    compare: &CompareSpec,
    drained: f64,
    max_steps: Option<u64>,
) -> RunPlan {
    let mut heights = 0;
    let mut tracers = 0.0;
    let mut every_level = false;
    for p in probes {
        match p {
            ProbeSpec::VelocityProfile { heights: h, .. } => heights += h.len(),
            ProbeSpec::Streamlines { seeds, .. } | ProbeSpec::Tracers { seeds, .. } => {
                tracers += seeds.len() as f64;
                every_level = true;
            }
            // The CKM keeps every level for maps and for residence along its streamlines.
            ProbeSpec::VelocityMap { .. } | ProbeSpec::Residence(_) => every_level = true,
            ProbeSpec::Snapshots { .. } => {}
        }
    }
    if compare.velocity_map.is_some() || compare.residence.is_some() {
        every_level = true;
    }
    if let Some(seeds) = &compare.streamline_seeds {
        tracers += seeds.len() as f64 * POINTS_PER_SEED;
        every_level = true;
    }
    if let Some(layer) = compare.layer_thickness {
        tracers += (silo.height() / layer).floor() * TRACERS_PER_INTERFACE;
        every_level = true;
    }
    RunPlan {
        drained,
        max_steps,
        top: silo.height(),
        heights,
        tracers,
        every_level,
    }
}

/// Particles (an upper bound) a packing of `silo` holds: bulk close packing over its volume.
fn particles(silo: &Silo) -> f64 {
    match silo.thickness() {
        Some(t) => 2f64.sqrt() * silo.width() * t * silo.height(),
        None => 2.0 / 3f64.sqrt() * silo.width() * silo.height(),
    }
}

/// A velocity map's cells of `cell` (d) and its per-particle bookkeeping.
fn map_term(field: String, silo: &Silo, cell: f64, cell_y: Option<f64>) -> Term {
    let ny = match (silo.thickness(), cell_y) {
        (Some(t), Some(c)) => (t / c).round().max(1.0),
        _ => 1.0,
    };
    let cells =
        (silo.width() / cell).round().max(1.0) * (silo.height() / cell).round().max(1.0) * ny;
    Term::new(
        field,
        format!("{} map cells of {} d", count(cells), num(cell)),
        cells * (40.0 + ROW_BYTES) + particles(silo) * 32.0,
    )
}

/// Residence rows: every particle of the release layers, or the CKM's grid.
fn residence_term(field: String, silo: &Silo, spec: &super::ResidenceSpec) -> Term {
    let per_height = particles(silo) / silo.height() * spec.layer
        + (silo.width() / spec.spacing).ceil()
            * (silo.thickness().unwrap_or(1.0) / spec.spacing).ceil();
    let rows = per_height * spec.heights.len() as f64;
    Term::new(
        field,
        format!("{} residence rows", count(rows)),
        rows * (ROW_BYTES + 48.0),
    )
}

/// The probes' and the comparison's share of one job that takes `steps` steps.
fn observers(
    silo: &Silo,
    probes: &[ProbeSpec],
    compare: &CompareSpec,
    plan: &RunPlan,
    steps: f64,
) -> Vec<Term> {
    let (w, h) = (silo.width(), silo.height());
    let mut terms = Vec::new();
    for (k, p) in probes.iter().enumerate() {
        let path = format!("probe[{k}]");
        match p {
            ProbeSpec::VelocityProfile { heights, bin } => {
                let bins = (w / bin).round().max(1.0) * heights.len() as f64;
                terms.push(Term::new(
                    field(&path, "bin"),
                    format!("{} profile bins of {} d", count(bins), num(*bin)),
                    bins * (16.0 + ROW_BYTES),
                ));
            }
            ProbeSpec::Tracers { seeds, every } => {
                let rows = seeds.len() as f64 * (steps / (*every).max(1) as f64 + 2.0);
                terms.push(Term::new(
                    field(&path, "every"),
                    format!("{} tracer rows (one every {every} steps)", count(rows)),
                    rows * ROW_BYTES,
                ));
            }
            ProbeSpec::Streamlines { seeds, spacing, .. } => {
                // The CKM's points every `spacing`; a particle's at most one per step.
                let points =
                    seeds.len() as f64 * (h / spacing).ceil().max(steps.min(1e5 + plan.drained));
                terms.push(Term::new(
                    field(&path, "spacing"),
                    format!("{} streamline points", count(points)),
                    points * ROW_BYTES,
                ));
            }
            ProbeSpec::VelocityMap { cell, cell_y, .. } => {
                terms.push(map_term(field(&path, "cell"), silo, *cell, *cell_y));
            }
            ProbeSpec::Residence(spec) => {
                terms.push(residence_term(field(&path, "heights"), silo, spec));
            }
            ProbeSpec::Snapshots { .. } => {
                if let Some((key, n)) = p.snapshots(steps, plan.drained) {
                    // A dump line and a VTK entry of about 100 bytes each per particle.
                    terms.push(Term::new(
                        field(&path, key),
                        format!("{} snapshots of every particle", count(n)),
                        n * particles(silo) * 200.0,
                    ));
                }
            }
        }
    }
    if let Some(m) = &compare.velocity_map {
        terms.push(map_term(
            "compare.velocity_map.cell".into(),
            silo,
            m.cell,
            m.cell_y,
        ));
    }
    if let Some(r) = &compare.residence {
        terms.push(residence_term("compare.residence.heights".into(), silo, r));
    }
    if let Some(layer) = compare.layer_thickness {
        // The mixing score's particle lists per layer and 1 d column, and the interfaces.
        let layers = (h / layer).floor().max(1.0);
        let columns = w.ceil() * silo.thickness().map_or(1.0, |t| t.ceil().max(1.0));
        terms.push(Term::new(
            "compare.layer_thickness",
            format!("{} layers of {} d", count(layers), num(layer)),
            layers * (columns * 24.0 + TRACERS_PER_INTERFACE * ROW_BYTES),
        ));
    }
    if let Some(p) = &compare.packing {
        let cells = (w / p.bin).round().max(1.0) * (h / p.bin).ceil().max(1.0);
        terms.push(Term::new(
            "compare.packing.bin",
            format!(
                "{} map cells of {} d at {} snapshots",
                count(cells),
                p.bin,
                p.snapshots + 1
            ),
            cells * (p.snapshots as f64 + 1.0) * ROW_BYTES,
        ));
    }
    terms
}

/// Every job's footprint (model by model), or the first limit of `budget` one breaks.
pub(super) fn check(
    models: &[ModelConfig],
    silo: &Silo,
    probes: &[ProbeSpec],
    compare: &CompareSpec,
    plan: &RunPlan,
    budget: &Budget,
) -> Result<Vec<Footprint>, InvalidField> {
    let mut all = Vec::new();
    for (k, m) in models.iter().enumerate() {
        let mut fp = m.footprint(silo, plan)?;
        fp.memory
            .extend(observers(silo, probes, compare, plan, fp.steps));
        let who = format!("model[{k}] ({} {:?})", m.kind(), m.name());
        fp.check(&who, budget, plan.max_steps.is_some())?;
        all.push(fp);
    }
    Ok(all)
}
