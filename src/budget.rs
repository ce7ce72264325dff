//! What a run may cost, and what a scene is estimated to cost, so that a scene too large for
//! the machine is refused during validation, before anything is allocated, instead of
//! aborting on an allocation or running for years.
//!
//! Each model's settings estimate their own [`Footprint`] (steps, memory, elementary
//! updates) from the silo and the run's [`RunPlan`]; the scene adds its probes' share and
//! checks the total of each job against the [`Budget`]. The estimates are deliberately rough
//! upper bounds: their job is to tell a scene that runs from one that cannot, not to predict
//! timings.

use crate::error::InvalidField;
use crate::settings::bad;

/// Memory assumed when the machine's cannot be read (bytes): 4 GiB.
pub const FALLBACK_MEMORY: f64 = 4.0 * GIB;
/// The default step limit per model: a billion steps.
pub const DEFAULT_STEPS: f64 = 1e9;
/// The default limit of elementary updates per job (grid points, particle and void moves):
/// about three hours at 1e8 updates per second.
pub const DEFAULT_WORK: f64 = 1e12;

const GIB: f64 = 1024.0 * 1024.0 * 1024.0;

/// The limits a scene's estimate is held to.
#[derive(Debug, Clone, PartialEq)]
pub struct Budget {
    /// Largest estimated memory of one job (bytes).
    pub memory: f64,
    /// Where the memory limit comes from and how to change it, for the refusal message.
    pub memory_source: String,
    /// Largest estimated number of steps of one model.
    pub steps: f64,
    /// Largest estimated number of elementary updates of one job.
    pub work: f64,
}

impl Default for Budget {
    /// Half the machine's memory (from `/proc/meminfo`, else half of [`FALLBACK_MEMORY`]),
    /// [`DEFAULT_STEPS`] and [`DEFAULT_WORK`].
    fn default() -> Self {
        let (memory, memory_source) = match machine_memory() {
            Some(total) => (
                total / 2.0,
                "half the machine's memory; raise it with --max-memory".to_string(),
            ),
            None => (
                FALLBACK_MEMORY / 2.0,
                "half of an assumed 4 GiB machine; raise it with --max-memory".to_string(),
            ),
        };
        Self {
            memory,
            memory_source,
            steps: DEFAULT_STEPS,
            work: DEFAULT_WORK,
        }
    }
}

impl Budget {
    /// A budget that refuses nothing, for commands that run no job themselves (`merge`,
    /// `slurm`): the machines that run the jobs hold the scene to their own limits.
    pub fn unlimited() -> Self {
        Self {
            memory: f64::INFINITY,
            memory_source: "no job runs here".into(),
            steps: f64::INFINITY,
            work: f64::INFINITY,
        }
    }
}

/// The machine's total memory (bytes), from `MemTotal` in `/proc/meminfo`.
pub fn machine_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    (kib > 0.0).then_some(kib * 1024.0)
}

/// Parses a memory size: a number of bytes, optionally with a binary suffix `K`, `M`, `G` or
/// `T` (also `KiB`, `MB`, ...): `512M`, `16G`, `2.5GiB`, `1e9`.
pub fn parse_memory(text: &str) -> Result<f64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| c.is_ascii_alphabetic() && c != 'e' && c != 'E')
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let scale = match unit.to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => 1024.0 * 1024.0,
        "g" | "gb" | "gib" => GIB,
        "t" | "tb" | "tib" => 1024.0 * GIB,
        _ => {
            return Err(format!(
                "{text:?} is not a size (use e.g. 512M, 16G or bytes)"
            ));
        }
    };
    match number.trim().parse::<f64>() {
        Ok(n) if n.is_finite() && n > 0.0 => Ok(n * scale),
        _ => Err(format!(
            "{text:?} is not a positive size (use e.g. 512M, 16G or bytes)"
        )),
    }
}

/// A size in bytes as a short human-readable figure: `512 B`, `3.4 MiB`, `84 TiB`.
pub fn bytes(n: f64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = n;
    let mut k = 0;
    while v >= 1024.0 && k + 1 < units.len() {
        v /= 1024.0;
        k += 1;
    }
    if v >= 1024.0 {
        return format!("{n:.1e} B");
    }
    if k == 0 || v >= 100.0 {
        format!("{v:.0} {}", units[k])
    } else {
        format!("{v:.1} {}", units[k])
    }
}

/// A count as a short figure: exact below a million, else `1.2e12`.
pub fn count(n: f64) -> String {
    if n < 1e6 {
        format!("{}", n.ceil())
    } else {
        format!("{n:.1e}")
    }
}

/// One share of an estimate: which field drives it, what it is, and how much (bytes or
/// updates).
#[derive(Debug, Clone, PartialEq)]
pub struct Term {
    /// Dotted path of the field that drives this share (`model[0].radius`, `silo`).
    pub field: String,
    /// What it is, with its count: "8.0e12 cells of the spot cell list".
    pub what: String,
    /// Bytes (memory terms) or elementary updates (work terms).
    pub amount: f64,
}

impl Term {
    /// A share `amount` of `what`, driven by `field`.
    pub fn new(field: impl Into<String>, what: impl Into<String>, amount: f64) -> Self {
        Self {
            field: field.into(),
            what: what.into(),
            amount,
        }
    }
}

/// What one job of a model is estimated to cost.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Footprint {
    /// Model steps to the drained target (or the step cap).
    pub steps: f64,
    /// How the steps follow from the target: "1 V_p per step".
    pub steps_why: String,
    /// Memory shares (bytes).
    pub memory: Vec<Term>,
    /// Work shares (elementary updates).
    pub work: Vec<Term>,
}

impl Footprint {
    /// Estimated peak memory (bytes).
    pub fn bytes(&self) -> f64 {
        self.memory.iter().map(|t| t.amount).sum()
    }

    /// Estimated elementary updates.
    pub fn updates(&self) -> f64 {
        self.work.iter().map(|t| t.amount).sum()
    }

    /// The first limit of `budget` this footprint of the model called `who` breaks, as the
    /// one-line error naming the field that drives it: steps, then memory, then work.
    pub fn check(&self, who: &str, budget: &Budget, capped: bool) -> Result<(), InvalidField> {
        if over(self.steps, budget.steps) {
            let (field, how) = if capped {
                ("run.max_steps", "lower run.max_steps".to_string())
            } else {
                ("run.drained", "cap them with run.max_steps".to_string())
            };
            return Err(bad(
                field,
                format!(
                    "{who} needs about {} steps ({}), over the limit of {} steps per model ({how}, or raise the limit with --max-steps)",
                    count(self.steps),
                    self.steps_why,
                    count(budget.steps)
                ),
            ));
        }
        let largest = |terms: &[Term]| {
            terms
                .iter()
                .max_by(|a, b| a.amount.total_cmp(&b.amount))
                .cloned()
        };
        let memory = self.bytes();
        if over(memory, budget.memory)
            && let Some(t) = largest(&self.memory)
        {
            return Err(bad(
                t.field,
                format!(
                    "{who} needs about {} of memory (mostly {}), over the limit of {} ({})",
                    bytes(memory),
                    t.what,
                    bytes(budget.memory),
                    budget.memory_source
                ),
            ));
        }
        let work = self.updates();
        if over(work, budget.work)
            && let Some(t) = largest(&self.work)
        {
            return Err(bad(
                t.field,
                format!(
                    "{who} needs about {} updates (mostly {}), over the limit of {} (raise it with --max-work)",
                    count(work),
                    t.what,
                    count(budget.work)
                ),
            ));
        }
        Ok(())
    }
}

/// Whether `value` exceeds `limit`; a NaN estimate (from values no check caught) counts as
/// over, so it is refused rather than run.
fn over(value: f64, limit: f64) -> bool {
    value.is_nan() || value > limit
}

/// What a model's estimate needs to know of the run beyond its own table and the silo.
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    /// Drained-volume target (particle volumes).
    pub drained: f64,
    /// The scene's step cap per model.
    pub max_steps: Option<u64>,
    /// Highest height any probe or score looks at (d), at most the silo's height.
    pub top: f64,
    /// Requested profile heights.
    pub heights: usize,
    /// Tracers (seed points) the model may be asked to follow.
    pub tracers: f64,
    /// Whether tracers or paths are asked for (the CKM then keeps every grid level).
    pub every_level: bool,
}

impl RunPlan {
    /// Steps to drain the target at `per_step` particle volumes a step, within the cap.
    pub fn steps_at(&self, per_step: f64) -> f64 {
        let steps = (self.drained / per_step).ceil();
        match self.max_steps {
            Some(cap) => steps.min(cap as f64),
            None => steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_print() {
        assert_eq!(parse_memory("512M"), Ok(512.0 * 1024.0 * 1024.0));
        assert_eq!(parse_memory("2GiB"), Ok(2.0 * GIB));
        assert_eq!(parse_memory("1e9"), Ok(1e9));
        for wrong in ["", "-1G", "0", "12X", "NaN", "inf"] {
            assert!(parse_memory(wrong).is_err(), "{wrong}");
        }
        assert_eq!(bytes(512.0), "512 B");
        assert_eq!(bytes(3.5 * 1024.0 * 1024.0), "3.5 MiB");
        assert_eq!(bytes(84.0 * 1024.0 * GIB), "84.0 TiB");
        assert_eq!(count(12.0), "12");
        assert_eq!(count(1.25e12), "1.2e12");
    }

    #[test]
    fn the_largest_share_names_the_field() {
        let budget = Budget {
            memory: 1000.0,
            memory_source: "test".into(),
            steps: 100.0,
            work: 1e6,
        };
        let mut f = Footprint {
            steps: 10.0,
            steps_why: "1 V_p per step".into(),
            memory: vec![
                Term::new("silo", "sites", 400.0),
                Term::new("m.radius", "cells", 700.0),
            ],
            work: vec![Term::new("run.drained", "moves", 10.0)],
        };
        let e = f.check("the model", &budget, false).unwrap_err();
        assert_eq!(e.field, "m.radius");
        assert!(
            e.problem.contains("1.1 KiB") && e.problem.contains("limit of 1000 B"),
            "{e}"
        );
        f.memory.pop();
        assert!(f.check("the model", &budget, false).is_ok());
        f.steps = f64::NAN;
        assert_eq!(
            f.check("m", &budget, false).unwrap_err().field,
            "run.drained"
        );
        f.steps = 1e3;
        assert_eq!(
            f.check("m", &budget, true).unwrap_err().field,
            "run.max_steps"
        );
        f.steps = 1.0;
        f.work[0].amount = 2e6;
        assert_eq!(
            f.check("m", &budget, false).unwrap_err().field,
            "run.drained"
        );
    }
}
