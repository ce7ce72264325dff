//! What scene settings validation shares, below both [`crate::scene`] and the models'
//! `settings` modules: the one-line field error, field paths, common checks, and the two
//! traits through which the scene validates, names and builds a model without knowing it.
//!
//! It sits here rather than in `scene` so that a model's settings can use it without
//! importing `crate::scene`: models never import upward (scene, driver, CLI, writers).

use crate::budget::{Footprint, RunPlan};
use crate::error::InvalidField;
use crate::model::Model;
use crate::silo::Silo;

/// An error for `field` with the explanation `problem` (shorthand for [`InvalidField::new`],
/// which every check here and in the settings modules returns).
pub fn bad(field: impl Into<String>, problem: impl Into<String>) -> InvalidField {
    InvalidField::new(field, problem)
}

/// The dotted path of key `name` in the table at `path`, e.g. `model[2].radius`.
pub fn field(path: &str, name: &str) -> String {
    format!("{path}.{name}")
}

/// `x` as a short figure for messages: as Rust writes it, but in exponent form (`1e300`,
/// `1e-12`) when that would be a long run of zeros.
pub fn num(x: f64) -> String {
    if x != 0.0 && x.is_finite() && (x.abs() >= 1e9 || x.abs() < 1e-4) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// `value` if it is finite and positive, else the error "must be positive (got value)".
pub fn positive(field: impl Into<String>, value: f64) -> Result<f64, InvalidField> {
    positive_as(field, value, "positive")
}

/// `value` if it is finite and positive, else "must be `what` (got value)", where `what`
/// says what kind of positive quantity is meant (`"a positive length in d"`).
pub fn positive_as(field: impl Into<String>, value: f64, what: &str) -> Result<f64, InvalidField> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(bad(field, format!("must be {what} (got {})", num(value))))
    }
}

/// The error for a `what` named `value` that is none of `options`:
/// "unknown what "value": use a, b or c".
pub fn unknown(
    field: impl Into<String>,
    what: &str,
    value: &str,
    options: &[&str],
) -> InvalidField {
    let list = match options {
        [] => String::new(),
        [only] => only.to_string(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    };
    bad(field, format!("unknown {what} {value:?}: use {list}"))
}

/// The value paired with the name `value` in `options` (scene name, value), or the
/// [`unknown`] error listing the names in their order.
pub fn choose<T: Copy>(
    field: impl Into<String>,
    what: &str,
    value: &str,
    options: &[(&str, T)],
) -> Result<T, InvalidField> {
    match options.iter().find(|(name, _)| *name == value) {
        Some((_, choice)) => Ok(*choice),
        None => {
            let names: Vec<&str> = options.iter().map(|(name, _)| *name).collect();
            Err(unknown(field, what, value, &names))
        }
    }
}

/// A model's `[[model]]` table as parsed (its serde struct), which validation turns into the
/// model's configuration. Each model implements it in its own `settings` module; the scene's
/// model registry calls it.
pub trait ModelTable {
    /// The validated configuration the model is built from.
    type Config: ModelSettings;

    /// Checks the table against `silo` and turns it into the model's configuration. `path`
    /// is the table's field path (`model[k]`), which prefixes every error and is kept in the
    /// configuration for errors found later; `default_name` is used when the table gives none.
    fn validate(
        &self,
        path: &str,
        silo: &Silo,
        default_name: String,
    ) -> Result<Self::Config, InvalidField>;
}

/// What the scene, the driver and the comparison ask of every model's validated
/// configuration, so that none of them needs to know the models.
pub trait ModelSettings {
    /// The model's name in the scene and in outputs.
    fn name(&self) -> &str;

    /// The diffusion length b the model is built with (d), the reference its measured b is
    /// compared with.
    fn nominal_b(&self) -> f64;

    /// The model this configuration describes, ready for `setup`.
    fn build(&self) -> Box<dyn Model>;

    /// What one run of the model on `silo` is estimated to cost (steps, memory, updates),
    /// from the configuration alone, before anything is allocated; or the error for a
    /// configuration that cannot run at all at that size (more sites than its indices count,
    /// a draining target beyond the fill).
    fn footprint(&self, silo: &Silo, plan: &RunPlan) -> Result<Footprint, InvalidField>;

    /// Whether one run of the model uses more than one thread when it has them (the spot
    /// model's striped schedule), so that threads beyond one per job are not idle.
    fn threaded(&self) -> bool {
        false
    }
}

/// `value` if it is finite and lies in `[low, high]`, else "must lie in [low, high] `unit`
/// (got value)": the range check of a length or count that must be sane against the silo.
pub fn within(
    field: impl Into<String>,
    value: f64,
    (low, high): (f64, f64),
    unit: &str,
) -> Result<f64, InvalidField> {
    if value.is_finite() && value >= low && value <= high {
        Ok(value)
    } else {
        Err(bad(
            field,
            format!(
                "must lie in [{}, {}]{unit} (got {})",
                num(low),
                num(high),
                num(value)
            ),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_lists_the_options_as_a_sentence() {
        let e = unknown(
            "model[0].walls",
            "walls",
            "x",
            &["truncate", "incompressible"],
        );
        assert_eq!(
            e.to_string(),
            "model[0].walls: unknown walls \"x\": use truncate or incompressible"
        );
        let e = unknown("m.f", "relaxation", "", &["off", "every", "random"]);
        assert_eq!(
            e.problem,
            "unknown relaxation \"\": use off, every or random"
        );
        assert_eq!(
            unknown("f", "mode", "q", &["3d"]).problem,
            "unknown mode \"q\": use 3d"
        );
    }

    #[test]
    fn choose_finds_the_named_value_or_lists_the_names() {
        let options = [("a", 1), ("b", 2), ("c", 3)];
        assert_eq!(choose("f", "letter", "b", &options), Ok(2));
        assert_eq!(
            choose("f", "letter", "d", &options).unwrap_err().problem,
            "unknown letter \"d\": use a, b or c"
        );
    }

    #[test]
    fn positive_refuses_zero_negative_and_non_finite() {
        assert_eq!(positive("f", 0.5), Ok(0.5));
        for bad_value in [0.0, -0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(positive("f", bad_value).is_err(), "{bad_value}");
        }
        assert_eq!(
            positive_as("run.drained", -1.0, "a positive volume")
                .unwrap_err()
                .to_string(),
            "run.drained: must be a positive volume (got -1)"
        );
    }
}
