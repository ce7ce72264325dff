//! The scene's `[fit]` table: which model is fitted, its parameters with bounds, the
//! objective as weighted scores against the scene's reference, and the optimiser's budget;
//! checked when the scene is loaded, so a bad table is refused in one line before any run.

use super::parameters::{self, Scale};
use crate::compare::report::glossary::{self, Judge};
use crate::error::InvalidField;
use crate::scene::{CompareSpec, ModelConfig};
use crate::settings::{bad, num};
use serde::Deserialize;

/// `[fit]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitSpec {
    /// Name of the model fitted (one of the scene's `[[model]]`s, not the reference).
    pub model: String,
    /// The parameters fitted, `[[fit.parameter]]`.
    #[serde(rename = "parameter")]
    pub parameters: Vec<ParameterSpec>,
    /// The objective's terms, `[[fit.objective]]`: sum of weight x squared residual.
    #[serde(rename = "objective")]
    pub objective: Vec<TermSpec>,
    /// Most evaluations of the objective the search may spend (each: the model's replicas).
    #[serde(default = "default_budget")]
    pub budget: usize,
    /// `auto` (BFGS for a deterministic model, Nelder-Mead for a stochastic one), `bfgs` or
    /// `nelder-mead`.
    #[serde(default = "default_method")]
    pub method: String,
    /// Replicas per evaluation of a stochastic model (the same seeds at every evaluation:
    /// common random numbers); `compare.replicas` by default.
    pub replicas: Option<usize>,
    /// Replicas of the re-run at the optimum with fresh seeds (stochastic models).
    #[serde(default = "default_confirm")]
    pub confirm_replicas: usize,
    /// Bootstrap resamples of the replicas for a stochastic model's parameter intervals (given
    /// with four or more replicas per evaluation).
    #[serde(default = "default_bootstrap")]
    pub bootstrap: usize,
    /// Refits of the design about a stochastic optimum from fresh seeds, whose minima's
    /// spread (with the search's own) gives the intervals (two or more for an interval).
    #[serde(default = "default_refits")]
    pub refits: usize,
    /// Relative step (of each parameter's range on its scale) of the design about a
    /// stochastic optimum, from which the bootstrap's quadratic surface is fitted.
    #[serde(default = "default_design_step")]
    pub design_step: f64,
}

/// `[[fit.parameter]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterSpec {
    /// The key in the model's table (`b`, `radius`, `b_table.b[1]`).
    pub name: String,
    /// Lower bound, in the parameter's unit.
    pub min: f64,
    /// Upper bound, in the parameter's unit.
    pub max: f64,
    /// Start value; the model's own value by default (the bounds' middle on its scale when
    /// the table has none).
    pub start: Option<f64>,
    /// `log` or `linear`; the parameter's natural scale by default.
    pub scale: Option<String>,
}

/// `[[fit.objective]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TermSpec {
    /// A score of `siloflow compare` (`mean_flow_l2`, `data_l2`, `data_chi2`, `b_p_ratio`, ...).
    pub score: String,
    /// Weight of the term (dimensionless, positive).
    #[serde(default = "default_weight")]
    pub weight: f64,
    /// Profile heights (d) of a per-height score; every profile height by default.
    pub heights: Option<Vec<f64>>,
    /// Target value of a score that is not a distance; the reference's own value by default.
    pub target: Option<f64>,
}

fn default_budget() -> usize {
    200
}
fn default_method() -> String {
    "auto".into()
}
fn default_confirm() -> usize {
    8
}
fn default_bootstrap() -> usize {
    200
}
fn default_refits() -> usize {
    4
}
fn default_design_step() -> f64 {
    0.1
}
fn default_weight() -> f64 {
    1.0
}

/// The optimiser.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Quasi-Newton with central-difference gradients: deterministic, smooth objectives.
    Bfgs,
    /// The simplex search: noisy objectives.
    NelderMead,
}

/// Scores that are per height (profile heights).
pub const PER_HEIGHT: [&str; 3] = ["mean_flow_l2", "data_l2", "data_chi2"];

/// How a score enters the objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Residual {
    /// A distance (0 when the model agrees): the residual is the score.
    Distance,
    /// A reduced chi-squared: the residual is its square root.
    ChiSquared,
    /// A value read against a target: the residual is ln(value / target).
    Target,
}

impl Residual {
    /// How score `score` enters the objective; `None` for scores that are not fitted to
    /// (costs, start values, settings' by-products).
    pub fn of(score: &str) -> Option<Residual> {
        if score == "data_chi2" {
            return Some(Residual::ChiSquared);
        }
        match glossary::entry(score)?.judge {
            Judge::Distance => Some(Residual::Distance),
            Judge::NearTarget | Judge::Lower | Judge::Higher => Some(Residual::Target),
            Judge::Detail => None,
        }
    }
}

impl FitSpec {
    /// The method for a fit of a model of kind `kind`.
    pub fn method(&self, kind: &str) -> Method {
        match self.method.as_str() {
            "bfgs" => Method::Bfgs,
            "nelder-mead" => Method::NelderMead,
            _ if deterministic(kind) => Method::Bfgs,
            _ => Method::NelderMead,
        }
    }

    /// Checks the table against the scene's models, comparison and profile heights (d).
    pub fn validate(
        &self,
        models: &[ModelConfig],
        compare: &CompareSpec,
        heights: &[f64],
    ) -> Result<(), InvalidField> {
        let names: Vec<&str> = models.iter().map(|m| m.name()).collect();
        let Some(fitted) = models.iter().find(|m| m.name() == self.model) else {
            return Err(bad(
                "fit.model",
                format!(
                    "{:?} is not a model of the scene (its models: {})",
                    self.model,
                    names.join(", ")
                ),
            ));
        };
        let kind = fitted.kind();
        if compare.reference.as_deref() == Some(self.model.as_str()) {
            return Err(bad(
                "fit.model",
                format!(
                    "{:?} is the comparison's reference: a model cannot be fitted to itself",
                    self.model
                ),
            ));
        }
        if compare.reference.is_none() && compare.reference_data.is_none() {
            return Err(bad(
                "fit",
                "nothing to fit to: give [compare] reference (a model, e.g. a DEM dump) or reference_data",
            ));
        }
        if !["auto", "bfgs", "nelder-mead"].contains(&self.method.as_str()) {
            return Err(bad(
                "fit.method",
                format!(
                    "unknown method {:?}: auto, bfgs or nelder-mead",
                    self.method
                ),
            ));
        }
        if self.method == "bfgs" && !deterministic(kind) {
            return Err(bad(
                "fit.method",
                format!(
                    "bfgs needs a deterministic objective; the {kind} model is stochastic: use nelder-mead"
                ),
            ));
        }
        self.check_parameters(kind)?;
        self.check_objective(compare, heights)?;
        let n = self.parameters.len();
        if self.budget < 2 * n + 2 || self.budget > 100_000 {
            return Err(bad(
                "fit.budget",
                format!(
                    "must lie in [{}, 100000] evaluations for {n} parameters (got {})",
                    2 * n + 2,
                    self.budget
                ),
            ));
        }
        if self.replicas.is_some_and(|r| !(1..=1000).contains(&r)) {
            return Err(bad("fit.replicas", "must lie in [1, 1000]"));
        }
        if !deterministic(kind) {
            if !(2..=1000).contains(&self.confirm_replicas) {
                return Err(bad(
                    "fit.confirm_replicas",
                    format!(
                        "must lie in [2, 1000] (got {}): the optimum's interval needs two",
                        self.confirm_replicas
                    ),
                ));
            }
            if self.bootstrap > 10_000 {
                return Err(bad("fit.bootstrap", "must lie in [0, 10000] resamples"));
            }
            if self.refits > 100 {
                return Err(bad(
                    "fit.refits",
                    format!("must lie in [0, 100] refits (got {})", self.refits),
                ));
            }
        }
        if !(self.design_step > 0.0 && self.design_step <= 0.25) {
            return Err(bad(
                "fit.design_step",
                format!(
                    "must lie in (0, 0.25] of each range (got {})",
                    num(self.design_step)
                ),
            ));
        }
        Ok(())
    }

    fn check_parameters(&self, kind: &str) -> Result<(), InvalidField> {
        if self.parameters.is_empty() {
            return Err(bad("fit.parameter", "give at least one [[fit.parameter]]"));
        }
        if self.parameters.len() > 8 {
            return Err(bad(
                "fit.parameter",
                format!(
                    "at most 8 parameters are fitted at once (got {})",
                    self.parameters.len()
                ),
            ));
        }
        for (k, p) in self.parameters.iter().enumerate() {
            let at = |f: &str| format!("fit.parameter[{k}].{f}");
            let Some((entry, _)) = parameters::lookup(kind, &p.name) else {
                return Err(bad(
                    at("name"),
                    format!(
                        "{:?} is not a fittable parameter of the {kind} model (those are: {})",
                        p.name,
                        parameters::names_for(kind)
                    ),
                ));
            };
            if self.parameters[..k].iter().any(|q| q.name == p.name) {
                return Err(bad(at("name"), format!("{:?} is fitted twice", p.name)));
            }
            let scale = match &p.scale {
                None => entry.scale,
                Some(s) => Scale::parse(s).ok_or_else(|| {
                    bad(at("scale"), format!("unknown scale {s:?}: log or linear"))
                })?,
            };
            if !(p.min.is_finite() && p.max.is_finite() && p.min < p.max) {
                return Err(bad(
                    at("max"),
                    format!(
                        "the bounds must be finite with min < max (got [{}, {}])",
                        num(p.min),
                        num(p.max)
                    ),
                ));
            }
            if scale == Scale::Log && p.min <= 0.0 {
                return Err(bad(
                    at("min"),
                    format!(
                        "a log-scale parameter needs positive bounds (got min = {}): give scale = \"linear\"",
                        num(p.min)
                    ),
                ));
            }
            if let Some(s) = p.start
                && !(s >= p.min && s <= p.max)
            {
                return Err(bad(
                    at("start"),
                    format!(
                        "{} lies outside the bounds [{}, {}]",
                        num(s),
                        num(p.min),
                        num(p.max)
                    ),
                ));
            }
        }
        Ok(())
    }

    fn check_objective(&self, compare: &CompareSpec, heights: &[f64]) -> Result<(), InvalidField> {
        if self.objective.is_empty() {
            return Err(bad(
                "fit.objective",
                "give at least one [[fit.objective]] term",
            ));
        }
        for (k, t) in self.objective.iter().enumerate() {
            let at = |f: &str| format!("fit.objective[{k}].{f}");
            let Some(residual) = Residual::of(&t.score) else {
                let fittable: Vec<&str> = crate::scene::SCORE_NAMES
                    .iter()
                    .copied()
                    .filter(|s| Residual::of(s).is_some())
                    .collect();
                return Err(bad(
                    at("score"),
                    format!(
                        "{:?} cannot be fitted to: the scores that can are {}",
                        t.score,
                        fittable.join(", ")
                    ),
                ));
            };
            if !(t.weight.is_finite() && t.weight > 0.0) {
                return Err(bad(
                    at("weight"),
                    format!("must be positive and finite (got {})", num(t.weight)),
                ));
            }
            let per_height = PER_HEIGHT.contains(&t.score.as_str());
            if per_height && heights.is_empty() {
                return Err(bad(
                    at("score"),
                    format!(
                        "{} is scored at profile heights, and the scene has no velocity_profile probe",
                        t.score
                    ),
                ));
            }
            if t.score.starts_with("data_") && compare.reference_data.is_none() {
                return Err(bad(
                    at("score"),
                    format!("{} needs [compare] reference_data", t.score),
                ));
            }
            if t.score == "mean_flow_l2" && compare.reference.is_none() {
                return Err(bad(
                    at("score"),
                    "mean_flow_l2 needs [compare] reference (the model fitted to)",
                ));
            }
            match (&t.heights, per_height) {
                (Some(_), false) => {
                    return Err(bad(
                        at("heights"),
                        format!("{} is not scored per height", t.score),
                    ));
                }
                (Some(hs), true) => {
                    if hs.is_empty() {
                        return Err(bad(
                            at("heights"),
                            "give at least one height, or none for all",
                        ));
                    }
                    if let Some(h) = hs
                        .iter()
                        .find(|&&h| !heights.iter().any(|&p| (p - h).abs() < 1e-9))
                    {
                        return Err(bad(
                            at("heights"),
                            format!(
                                "{} d is not a profile height of the scene ({} d)",
                                num(*h),
                                heights
                                    .iter()
                                    .map(|&h| num(h))
                                    .collect::<Vec<_>>()
                                    .join(", ")
                            ),
                        ));
                    }
                }
                _ => {}
            }
            match (t.target, residual) {
                (Some(_), Residual::Distance | Residual::ChiSquared) => {
                    return Err(bad(
                        at("target"),
                        format!(
                            "{} is a distance (its target is 0): give no target",
                            t.score
                        ),
                    ));
                }
                (Some(v), Residual::Target) if !(v.is_finite() && v > 0.0) => {
                    return Err(bad(
                        at("target"),
                        format!(
                            "must be positive (the residual is ln(value / target)); got {}",
                            num(v)
                        ),
                    ));
                }
                _ => {}
            }
        }
        Ok(())
    }
}

/// Whether a model kind gives the same result at every run (no replicas, no noise).
pub fn deterministic(kind: &str) -> bool {
    matches!(kind, "ckm" | "dem")
}
