//! The void model's scene settings: the `[[model]] type = "void"` table and its validation
//! into a [`VoidConfig`]. The `regime` names are parsed here for the spot model too, since
//! [`Regime`] is the void model's.

use super::lattice::LatticeKind;
use super::{Regime, VoidConfig, VoidModel};
use crate::error::InvalidField;
use crate::model::Model;
use crate::settings::{ModelSettings, ModelTable, bad, choose, field, unknown};
use crate::silo::Silo;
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
        _silo: &Silo,
        default_name: String,
    ) -> Result<VoidConfig, InvalidField> {
        // The lattice is checked against the silo and orifice when the model is set up.
        let lattice = LatticeKind::parse(&self.lattice).ok_or_else(|| {
            unknown(
                field(path, "lattice"),
                "lattice",
                &self.lattice,
                &["triangular", "fcc111", "fcc001", "bcc001"],
            )
        })?;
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
        })
    }
}

impl ModelSettings for VoidConfig {
    fn name(&self) -> &str {
        &self.name
    }

    /// The lattice's geometric b.
    fn nominal_b(&self) -> f64 {
        self.lattice.b_geometric()
    }

    fn build(&self) -> Box<dyn Model> {
        Box::new(VoidModel::new(self.clone()))
    }
}
