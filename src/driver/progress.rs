//! How a run reports its progress on standard error: a redrawn bar per model on a terminal,
//! a plain line every 10 % in logs and CI, or nothing.

use crate::scene::Scene;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// How a run reports its progress on standard error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProgressMode {
    /// Nothing.
    None,
    /// A plain line per model every 10 % (for logs, batch jobs and CI).
    Plain,
    /// A redrawn bar per model (for a terminal).
    Bar,
}

impl ProgressMode {
    /// A bar when standard error is a terminal, else plain lines.
    pub fn for_stderr() -> Self {
        if std::io::stderr().is_terminal() {
            ProgressMode::Bar
        } else {
            ProgressMode::Plain
        }
    }
}

/// `true` is a bar, `false` nothing (as the library's callers have always asked).
impl From<bool> for ProgressMode {
    fn from(visible: bool) -> Self {
        if visible {
            ProgressMode::Bar
        } else {
            ProgressMode::None
        }
    }
}

/// One model's progress: a bar, plain lines every 10 % of the target, or nothing.
pub struct Progress {
    bar: ProgressBar,
    /// Plain lines: the label, the target (V_p), the step cap, and the last tenth printed.
    plain: Option<(String, f64, Option<u64>, AtomicU64)>,
    started: Instant,
}

impl Progress {
    /// Reports that `drained` (V_p) is drained after `steps` steps.
    pub fn update(&self, drained: f64, steps: u64) {
        self.bar.set_position(drained as u64);
        if let Some((label, target, cap, printed)) = &self.plain {
            let mut fraction = drained / target;
            if let Some(cap) = cap {
                fraction = fraction.max(steps as f64 / *cap as f64);
            }
            let tenth = ((fraction * 10.0).floor() as u64).min(10);
            if tenth > printed.load(Ordering::Relaxed) {
                printed.store(tenth, Ordering::Relaxed);
                eprintln!(
                    "{label}: {:>3} % ({drained} of {target} V_p drained, {steps} steps, {:.1} s)",
                    tenth * 10,
                    self.started.elapsed().as_secs_f64()
                );
            }
        }
    }

    /// Clears the bar at the end of the run.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// The progress report of one model's run labelled `label`, in `mode`.
pub fn progress(scene: &Scene, label: &str, mode: impl Into<ProgressMode>) -> Progress {
    let mode = mode.into();
    let bar = if mode == ProgressMode::Bar {
        ProgressBar::with_draw_target(
            Some(scene.drained.ceil() as u64),
            ProgressDrawTarget::stderr(),
        )
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} V_p drained ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(label.to_string());
    Progress {
        bar,
        plain: (mode == ProgressMode::Plain).then(|| {
            (
                label.to_string(),
                scene.drained,
                scene.max_steps,
                AtomicU64::new(0),
            )
        }),
        started: Instant::now(),
    }
}
