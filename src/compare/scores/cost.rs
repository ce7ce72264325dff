//! Cost: CPU seconds of every model over all its replicas, with replica 0's work counters.

use super::{Outcomes, ScoreFamily, Scored};
use crate::model::Needs;
use crate::scene::Scene;

/// The cost family.
pub struct Cost;

impl ScoreFamily for Cost {
    fn names(&self) -> &'static [&'static str] {
        &["cpu_seconds"]
    }

    fn needs(&self, _scene: &Scene) -> Needs {
        Needs::NONE
    }

    fn score(&self, o: &Outcomes) -> Scored {
        let mut out = Scored::default();
        for (m, name) in o.names.iter().enumerate() {
            let jobs = o.of(m);
            let cpu: f64 = jobs.iter().map(|j| j.run.cpu_seconds).sum();
            let work = jobs.iter().fold(String::new(), |acc, j| {
                let w: Vec<String> = j
                    .run
                    .work
                    .entries()
                    .iter()
                    .filter(|e| e.1 > 0)
                    .map(|e| format!("{} {}", e.0, e.1))
                    .collect();
                if acc.is_empty() { w.join(", ") } else { acc }
            });
            out.push_value(
                name,
                "cpu_seconds",
                None,
                cpu,
                None,
                &format!("all {} replica(s); replica 0: {work}", jobs.len()),
            );
        }
        out
    }
}
