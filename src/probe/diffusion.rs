//! Lateral displacement against distance dropped for the particles that start in a window,
//! sampled at several moments of a run, so that a fit of variance against drop spans many
//! drops even where every particle falls alike (plug flow); and, for the literature's
//! definition (Choi et al. 2004), each particle's lateral displacement at the moment it first
//! reaches each drop of a ladder ([`Passages`]), found on every step.

use super::{Probe, Table};
use crate::model::{MoveFilter, Needs, Request, View};

/// One particle in one snapshot: where it started and how far it has moved (d).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffusionSample {
    /// Start x (d).
    pub x0: f64,
    /// Start z (d).
    pub z0: f64,
    /// Distance dropped, start z minus current z (d).
    pub drop: f64,
    /// Lateral displacement, current x minus start x (d).
    pub dx: f64,
}

/// Snapshots of the window's particles: start position, drop and lateral displacement.
#[derive(Debug, Clone)]
pub struct Diffusion {
    x: [f64; 2],
    z: [f64; 2],
    target: f64,
    snapshots: usize,
    ids: Vec<usize>,
    taken: usize,
    /// Per snapshot: the window's particles still in the packing and never put back on top.
    pub samples: Vec<Vec<DiffusionSample>>,
}

/// Spacing (d) of the ladder of drops at which first passages are recorded.
pub const PASSAGE_STEP: f64 = 0.5;

/// First passages of particles through a ladder of drops `k PASSAGE_STEP`, k = 0, 1, ...:
/// for each particle, its lateral displacement at the moment its drop first reaches each rung,
/// interpolated linearly between the two observations around that moment (a particle that
/// rises and falls again is not counted twice). Rung 0 is every particle at its start, so a
/// score knows how many particles each start cell had.
#[derive(Debug, Clone)]
pub struct Passages {
    /// Rungs are recorded only while the particle is at or above this height (d).
    above: f64,
    /// ... and only up to this drop (d).
    max_drop: f64,
    /// Per particle: start x, start z (d), previous (drop, dx) (d), next rung, whether done.
    state: Vec<PassageState>,
    /// The passages found: drop is the rung's (d), dx the interpolated displacement (d).
    pub found: Vec<DiffusionSample>,
}

#[derive(Debug, Clone, Copy)]
struct PassageState {
    x0: f64,
    z0: f64,
    last: (f64, f64),
    next: usize,
    done: bool,
}

impl Passages {
    /// Passages at drops up to `max_drop` (d) of particles while at or above `above` (d).
    pub fn new(above: f64, max_drop: f64) -> Self {
        Self {
            above,
            max_drop,
            state: Vec::new(),
            found: Vec::new(),
        }
    }

    /// Starts a particle at `(x0, z0)` (d): its rung 0.
    pub fn start(&mut self, x0: f64, z0: f64) {
        self.state.push(PassageState {
            x0,
            z0,
            last: (0.0, 0.0),
            next: 1,
            done: z0 < self.above,
        });
        self.found.push(DiffusionSample {
            x0,
            z0,
            drop: 0.0,
            dx: 0.0,
        });
    }

    /// Particle `k` (in start order) is now at `(x, z)` (d), or has left (`None`: drained or
    /// put back on top), which ends its passages.
    pub fn observe(&mut self, k: usize, now: Option<(f64, f64)>) {
        let s = &mut self.state[k];
        if s.done {
            return;
        }
        let Some((x, z)) = now else {
            s.done = true;
            return;
        };
        let (drop, dx) = (s.z0 - z, x - s.x0);
        loop {
            let rung = s.next as f64 * PASSAGE_STEP;
            if rung > self.max_drop || s.z0 - rung < self.above {
                s.done = true;
                break;
            }
            if drop < rung {
                break;
            }
            // The path between the two observations taken as straight: the crossing's dx.
            let (d0, x0) = s.last;
            let f = if drop > d0 {
                ((rung - d0) / (drop - d0)).clamp(0.0, 1.0)
            } else {
                1.0
            };
            self.found.push(DiffusionSample {
                x0: s.x0,
                z0: s.z0,
                drop: rung,
                dx: x0 + f * (dx - x0),
            });
            s.next += 1;
        }
        s.last = (drop, dx);
    }
}

impl Diffusion {
    /// Particles starting with x in `x` and z in `z` (d), sampled `snapshots` times at equal
    /// steps of drained volume up to `target` (particle volumes).
    pub fn new(x: [f64; 2], z: [f64; 2], target: f64, snapshots: usize) -> Self {
        Self {
            x,
            z,
            target,
            snapshots: snapshots.max(1),
            ids: Vec::new(),
            taken: 0,
            samples: Vec::new(),
        }
    }

    fn take(&mut self, view: &View<'_>) {
        let Some(p) = view.particles else { return };
        let sample = self
            .ids
            .iter()
            .filter(|&&id| p.returns(id) == 0)
            .filter_map(|&id| {
                let (o, now) = (p.origin(id), p.position(id)?);
                Some(DiffusionSample {
                    x0: o.x,
                    z0: o.z,
                    drop: o.z - now.z,
                    dx: now.x - o.x,
                })
            })
            .collect();
        self.samples.push(sample);
        self.taken += 1;
    }
}

impl Probe for Diffusion {
    fn request(&self) -> Request {
        Request {
            needs: Needs::DIFFUSION,
            tracer_every: u64::MAX,
            moves: MoveFilter::default(),
            top_of_interest: self.z[1],
            ..Request::default()
        }
    }

    fn start(&mut self, view: &View<'_>) {
        if let Some(p) = view.particles {
            self.ids = (0..p.count())
                .filter(|&id| {
                    let o = p.origin(id);
                    (self.x[0]..self.x[1]).contains(&o.x) && (self.z[0]..self.z[1]).contains(&o.z)
                })
                .collect();
        }
    }

    fn observe(&mut self, view: &View<'_>) {
        // Snapshots at target * k / snapshots for k = 1 .. snapshots - 1; the last at the end.
        if self.taken + 1 < self.snapshots
            && view.drained >= self.target * (self.taken + 1) as f64 / self.snapshots as f64
        {
            self.take(view);
        }
    }

    fn finish(&mut self, view: &View<'_>) -> Table {
        self.take(view);
        let mut table = Table::new(
            "diffusion_samples",
            &["snapshot", "x0 [d]", "z0 [d]", "drop [d]", "dx [d]"],
        );
        for (k, s) in self.samples.iter().enumerate() {
            for p in s {
                table.push(&[k as f64, p.x0, p.z0, p.drop, p.dx]);
            }
        }
        table
    }
}

/// The first-passage probe: the window's particles (start x in `x`, z in `z`, d) followed on
/// every step through the ladder of [`Passages`].
#[derive(Debug, Clone)]
pub struct FirstPassages {
    x: [f64; 2],
    z: [f64; 2],
    ids: Vec<usize>,
    passages: Passages,
}

impl FirstPassages {
    /// Particles starting with x in `x` and z in `z` (d), their passages recorded while at or
    /// above `above` (d) and up to a drop of `max_drop` (d).
    pub fn new(x: [f64; 2], z: [f64; 2], above: f64, max_drop: f64) -> Self {
        Self {
            x,
            z,
            ids: Vec::new(),
            passages: Passages::new(above, max_drop),
        }
    }

    fn follow(&mut self, view: &View<'_>) {
        let Some(p) = view.particles else { return };
        for (k, &id) in self.ids.iter().enumerate() {
            let now = p
                .position(id)
                .filter(|_| p.returns(id) == 0)
                .map(|q| (q.x, q.z));
            self.passages.observe(k, now);
        }
    }
}

impl Probe for FirstPassages {
    fn request(&self) -> Request {
        Request {
            needs: Needs::DIFFUSION,
            tracer_every: u64::MAX,
            moves: MoveFilter::default(),
            top_of_interest: self.z[1],
            ..Request::default()
        }
    }

    fn start(&mut self, view: &View<'_>) {
        if let Some(p) = view.particles {
            for id in 0..p.count() {
                let o = p.origin(id);
                if (self.x[0]..self.x[1]).contains(&o.x) && (self.z[0]..self.z[1]).contains(&o.z) {
                    self.ids.push(id);
                    self.passages.start(o.x, o.z);
                }
            }
        }
    }

    fn observe(&mut self, view: &View<'_>) {
        self.follow(view);
    }

    fn finish(&mut self, view: &View<'_>) -> Table {
        self.follow(view);
        let mut table = Table::new(
            "diffusion_passages",
            &["x0 [d]", "z0 [d]", "drop [d]", "dx [d]"],
        );
        for p in &self.passages.found {
            table.push(&[p.x0, p.z0, p.drop, p.dx]);
        }
        table
    }
}
