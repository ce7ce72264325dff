//! The void model's scene settings: the `[[model]] type = "void"` table and its validation
//! into a [`VoidConfig`]. The `regime` names are parsed here for the spot model too, since
//! [`Regime`] is the void model's.

use super::lattice::LatticeKind;
use super::{Regime, VoidConfig, VoidModel};
use crate::budget::{Footprint, RunPlan, Term, count};
use crate::error::InvalidField;
use crate::model::Model;
use crate::settings::{ModelSettings, ModelTable, bad, choose, field, num, positive_as, unknown};
use crate::silo::{Section, Silo};
use serde::Deserialize;

/// `[[model]] type = "void"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoidSpec {
    /// Name in outputs; defaults to the type, numbered if repeated.
    pub name: Option<String>,
    /// `triangular` (2D), `fcc111`, `fcc001` or `bcc001` (3D).
    pub lattice: String,
    /// `steady` (drained particles return on top) or `draining`.
    #[serde(default = "default_regime")]
    pub regime: String,
    /// One void enters every `kappa` steps.
    #[serde(default = "default_kappa")]
    pub kappa: u64,
    /// Nearest-neighbour distance of the lattice (d): sites as cells of this size, so that
    /// the model's b (0.144 d x spacing on the triangular lattice) can be chosen or fitted.
    /// At most [`MAX_SPACING_FRACTION`] of the silo's width and height (and thickness, for a
    /// 3D lattice).
    #[serde(default = "default_spacing")]
    pub spacing: f64,
}

fn default_spacing() -> f64 {
    1.0
}

/// The largest lattice spacing as a fraction of the silo's width, height and (3D lattices)
/// thickness: at least four sites across every direction the lattice fills, so that the
/// lattice has an interior and a profile to speak of.
pub const MAX_SPACING_FRACTION: f64 = 0.25;

/// `spacing` (d) if it is a positive finite length at most [`MAX_SPACING_FRACTION`] of every
/// extent of `silo` that `kind` fills, else the error for `field`.
pub(crate) fn check_spacing(
    field: String,
    spacing: f64,
    kind: LatticeKind,
    silo: &Silo,
) -> Result<f64, InvalidField> {
    positive_as(field.clone(), spacing, "a positive finite length in d")?;
    let mut extents = vec![("width", silo.width()), ("height", silo.height())];
    if let (true, Some(t)) = (kind.is_3d(), silo.thickness()) {
        extents.push(("thickness", t));
    }
    for (name, extent) in extents {
        if spacing > MAX_SPACING_FRACTION * extent {
            return Err(bad(
                field,
                format!(
                    "{} d is more than a quarter of the silo's {name} of {} d (a lattice needs at least 4 sites across)",
                    num(spacing),
                    num(extent)
                ),
            ));
        }
    }
    Ok(spacing)
}

/// The `regime` of a void or spot table that gives none: `steady`, so that a run's profiles
/// do not depend on how far the silo has emptied.
pub(crate) fn default_regime() -> String {
    "steady".into()
}

fn default_kappa() -> u64 {
    1
}

/// The [`Regime`] named `name` (`steady` or `draining`), or the error for `field`.
pub(crate) fn parse_regime(field: String, name: &str) -> Result<Regime, InvalidField> {
    choose(
        field,
        "regime",
        name,
        &[("steady", Regime::Steady), ("draining", Regime::Draining)],
    )
}

impl ModelTable for VoidSpec {
    type Config = VoidConfig;

    fn validate(
        &self,
        path: &str,
        silo: &Silo,
        default_name: String,
    ) -> Result<VoidConfig, InvalidField> {
        // The orifice is checked against the lattice's sites when the model is set up.
        let lattice = LatticeKind::parse(&self.lattice).ok_or_else(|| {
            unknown(
                field(path, "lattice"),
                "lattice",
                &self.lattice,
                &["triangular", "fcc111", "fcc001", "bcc001"],
            )
        })?;
        if !lattice.is_3d() && matches!(silo.section(0.0), Section::Disc { .. }) {
            return Err(bad(
                field(path, "lattice"),
                format!(
                    "{} fills a slab's mid-plane; a {} needs a 3D lattice (fcc111, fcc001, bcc001)",
                    lattice.name(),
                    silo.shape_name()
                ),
            ));
        }
        let spacing = check_spacing(field(path, "spacing"), self.spacing, lattice, silo)?;
        lattice_size(lattice, &silo.in_units_of(spacing), path)?;
        if let (Some(t), true) = (silo.period_y(), lattice.is_3d()) {
            // Whole periods of the lattice as built: in units of its spacing.
            super::lattice::check_whole_periods(lattice, t / spacing, path)?;
        }
        let regime = parse_regime(field(path, "regime"), &self.regime)?;
        if self.kappa == 0 {
            return Err(bad(
                field(path, "kappa"),
                "must be at least 1 (one void every kappa steps)",
            ));
        }
        Ok(VoidConfig {
            name: self.name.clone().unwrap_or(default_name),
            field_path: path.to_string(),
            lattice,
            regime,
            kappa: self.kappa,
            spacing,
        })
    }
}

/// Bytes per lattice site while the lattice is built and run: position, occupant, particle,
/// returns, up-edges (CSR and the edge list it is built from), and the particle's share of
/// the comparison's (origin, position) list.
pub(crate) const SITE_BYTES: f64 = 160.0;

/// The most sites (particles) a model can number: ids are `u32`, `u32::MAX` marks "none".
pub(crate) const MAX_SITES: f64 = u32::MAX as f64 - 1.0;

/// An upper bound on the sites of `kind` filling `silo` and its layers, from the same
/// geometry as [`super::lattice::Lattice::build`] but without building anything; the errors
/// it would give for a silo too small or of the wrong dimension, and one for more sites than
/// `u32` ids number. `path` is the model's table (`model[k]`).
pub(crate) fn lattice_size(
    kind: LatticeKind,
    silo: &Silo,
    path: &str,
) -> Result<(f64, f64), InvalidField> {
    if kind.is_3d() && !silo.is_3d() {
        return Err(bad(
            format!("{path}.lattice"),
            format!(
                "{} is a 3D lattice but the silo is 2D (give silo.thickness)",
                kind.name()
            ),
        ));
    }
    let (w, t) = (silo.width(), silo.thickness().unwrap_or(1.0));
    let layers = ((silo.height() - 1.0) / kind.layer_spacing()).floor() + 1.0;
    if layers < 1.0 || w < 1.0 || (kind.is_3d() && t < 1.0) {
        return Err(bad(
            "silo",
            "too small for one particle site (width, thickness and height must be at least 1 d)",
        ));
    }
    let per_layer = match kind {
        LatticeKind::Triangular => (w - 1.0).floor() + 2.0,
        LatticeKind::Fcc111 => {
            ((w - 1.0).floor() + 2.0) * (((t - 1.0) / (3f64.sqrt() / 2.0)).floor() + 2.0)
        }
        LatticeKind::Fcc001 => ((w - 1.0).floor() + 2.0) * ((t - 1.0).floor() + 2.0),
        LatticeKind::Bcc001 => {
            let a = 2.0 / 3f64.sqrt();
            (((w - 1.0) / a).floor() + 2.0) * (((t - 1.0) / a).floor() + 2.0)
        }
    };
    let sites = layers * per_layer;
    if sites > MAX_SITES {
        return Err(bad(
            "silo",
            format!(
                "the {} lattice would have about {} sites, more than the {} a model can number",
                kind.name(),
                count(sites),
                count(MAX_SITES)
            ),
        ));
    }
    Ok((sites, layers))
}

/// Particle volumes one site stands for: 1, or for a 2D lattice in a 3D slab the slab's
/// column behind it (as [`super::VoidModel`] counts the drained volume).
pub(crate) fn volume_per_site(kind: LatticeKind, silo: &Silo) -> f64 {
    match (kind.is_3d(), silo.thickness()) {
        (false, Some(t)) => t * kind.layer_spacing() * 2f64.sqrt(),
        _ => 1.0,
    }
}

/// A draining packing cannot drain more than it holds: `fill` (particle volumes).
pub(crate) fn check_fill(
    who: &str,
    plan: &RunPlan,
    draining: bool,
    fill: f64,
) -> Result<(), InvalidField> {
    if draining && plan.drained > fill {
        return Err(bad(
            "run.drained",
            format!(
                "{} V_p is more than {who} holds: a draining silo drains at most its fill, about {} V_p",
                crate::settings::num(plan.drained),
                count(fill)
            ),
        ));
    }
    Ok(())
}

impl ModelSettings for VoidConfig {
    fn name(&self) -> &str {
        &self.name
    }

    /// The lattice's geometric b, scaled by its spacing.
    fn nominal_b(&self) -> f64 {
        self.lattice.b_geometric() * self.spacing
    }

    fn build(&self) -> Box<dyn Model> {
        Box::new(VoidModel::new(self.clone()))
    }

    /// The lattice; every void in flight moves each step (one enters every kappa steps and
    /// rises a layer a step).
    fn footprint(&self, silo: &Silo, plan: &RunPlan) -> Result<Footprint, InvalidField> {
        // The sites of the unit lattice in the silo measured in spacings; each stands for
        // spacing^2 (2D lattice) or spacing^3 (3D) of the unit lattice's volume.
        let (sites, layers) = lattice_size(
            self.lattice,
            &silo.in_units_of(self.spacing),
            &self.field_path,
        )?;
        let dims = if self.lattice.is_3d() { 3 } else { 2 };
        let per_site = volume_per_site(self.lattice, silo) * self.spacing.powi(dims);
        let who = format!("the void model {:?}", self.name);
        check_fill(
            &who,
            plan,
            self.regime == Regime::Draining,
            sites * per_site,
        )?;
        let kappa = self.kappa as f64;
        let steps = plan.steps_at(per_site / kappa);
        Ok(Footprint {
            steps,
            steps_why: format!(
                "{} V_p at one void of {per_site:.3} V_p every {} steps (kappa)",
                crate::settings::num(plan.drained),
                self.kappa
            ),
            memory: vec![Term::new(
                "silo",
                format!("{} lattice sites", count(sites)),
                sites * SITE_BYTES,
            )],
            work: vec![
                Term::new(
                    "silo",
                    format!("building {} lattice sites", count(sites)),
                    sites * 20.0,
                ),
                Term::new(
                    "run.drained",
                    format!("{} steps with voids in flight", count(steps)),
                    steps * (1.0 + (layers / kappa).min(layers)),
                ),
            ],
        })
    }
}
