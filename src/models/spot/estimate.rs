//! The spot model's resource estimate: what one run costs in steps, memory and updates,
//! from its configuration alone, before anything is allocated.

use super::{Packing, Relaxation, SpotConfig, SpotWalk};
use crate::budget::{Footprint, RunPlan, Term, count};
use crate::error::InvalidField;
use crate::models::void::Regime;
use crate::models::void::settings::{MAX_SITES, SITE_BYTES, check_fill, lattice_size};
use crate::settings::{bad, field, num};
use crate::silo::Silo;

/// The packing (lattice sites or a random fill), the cell list one influence range wide,
/// and the spots in flight moving the particles in their range each step. (About 120 lines:
/// one flat list of memory and work terms, each a few lines, clearer together than apart.)
pub(super) fn footprint(
    config: &SpotConfig,
    silo: &Silo,
    plan: &RunPlan,
) -> Result<Footprint, InvalidField> {
    let path = &config.field_path;
    let (w, t, h) = (silo.width(), silo.thickness().unwrap_or(0.0), silo.height());
    let (particles, layers, lattice_bytes) = match config.packing {
        Packing::Lattice(kind) => {
            let (sites, layers) = lattice_size(kind, silo, path)?;
            (sites, layers, SITE_BYTES)
        }
        Packing::Random => {
            // relax::random_fill's count: solid fraction 0.56 of spheres (0.80 of discs).
            let (fraction, volume, particle) = if silo.is_3d() {
                (0.56, w * t * h, std::f64::consts::PI / 6.0)
            } else {
                (0.80, w * h, std::f64::consts::PI / 4.0)
            };
            let volume = if silo.is_box() {
                volume
            } else {
                silo.volume_below(h)
            };
            (fraction * volume / particle, h, 0.0)
        }
    };
    if particles > MAX_SITES {
        return Err(bad(
            "silo",
            format!(
                "the packing would hold about {} particles, more than the {} a model can number",
                count(particles),
                count(MAX_SITES)
            ),
        ));
    }
    let who = format!("the spot model {:?}", config.name);
    check_fill(
        &who,
        plan,
        config.regime == Regime::Draining && !config.frozen,
        particles,
    )?;
    let kappa = config.kappa as f64;
    let (transit, range) = (
        match config.walk {
            SpotWalk::Free(walk) => (h / walk.dz).ceil(),
            SpotWalk::Lattice => layers,
        },
        config.influence.extent(config.radius),
    );
    // One spot every kappa steps drains alpha particle volumes on average; the first
    // drains only once it has entered.
    let steps =
        plan.steps_at(config.alpha / kappa) + if plan.max_steps.is_some() { 0.0 } else { kappa };
    // The cell list: cells one range wide (at least 1e-3 d) over the box and a layer.
    let target = range.max(1e-3);
    let cells: f64 = [w, t.max(1.0), h + 1.0]
        .iter()
        .map(|e| (e / target).floor().max(1.0))
        .product();
    let range_field = field(path, config.influence.extent_key());
    let in_range = (2f64.sqrt() * 4.0 / 3.0 * std::f64::consts::PI * range.powi(3)).max(1.0) + 27.0;
    let relax = match config.relax.when {
        Relaxation::Off => 1.0,
        Relaxation::Every => 10.0,
        Relaxation::OneIn(k) => 1.0 + 10.0 / k as f64,
    };
    let in_flight = (transit / kappa).min(transit) + 1.0;
    let mut work = vec![Term::new(
        "run.drained",
        format!(
            "{} steps with {} spots in flight",
            count(steps),
            count(in_flight)
        ),
        steps * in_flight * in_range * relax,
    )];
    if config.packing == Packing::Random {
        work.push(Term::new(
            "silo",
            format!("the random fill of {} particles", count(particles)),
            particles * 5e4,
        ));
    }
    Ok(Footprint {
        steps,
        steps_why: format!(
            "{} V_p at one spot of {} V_p every {} steps (alpha, kappa)",
            num(plan.drained),
            num(config.alpha),
            config.kappa
        ),
        memory: vec![
            Term::new(
                "silo",
                format!("{} particles", count(particles)),
                particles * (200.0 + lattice_bytes),
            ),
            Term::new(
                range_field,
                format!(
                    "{} cells of the cell list, one influence range ({} d) wide",
                    count(cells),
                    num(range)
                ),
                cells * 24.0,
            ),
            Term::new(
                field(path, "dz"),
                format!("{} spots in flight", count(in_flight)),
                in_flight * 128.0,
            ),
        ],
        work,
    })
}
