//! Literature values every comparison is read against, with their sources.

use super::{Outcomes, ScoreFamily, Scored};
use crate::model::Needs;
use crate::scene::Scene;

/// Literature reference values: score, variant, value, source.
pub const LITERATURE: [(&str, &str, f64, &str); 3] = [
    (
        "b",
        "",
        1.3,
        "kinematic b of 3 mm glass beads, quasi-2D silo: Choi's experiments, Bazant 2006",
    ),
    ("b_p_ratio", "", 0.0025, "b_p / b from DEM: Bazant 2006"),
    (
        "b_p_ratio",
        "experiment",
        0.0024,
        "b_p / b, Peclet number 321: Choi et al., PRL 2004",
    ),
];

/// The literature family.
pub struct Literature;

impl ScoreFamily for Literature {
    fn names(&self) -> &'static [&'static str] {
        &["b", "b_p_ratio"]
    }

    fn needs(&self, _scene: &Scene) -> Needs {
        Needs::NONE
    }

    fn score(&self, _o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        for (score, variant, value, source) in LITERATURE {
            let model = if variant.is_empty() {
                "literature".into()
            } else {
                format!("literature ({variant})")
            };
            out.push_value(&model, score, None, value, None, source);
        }
        out
    }
}
