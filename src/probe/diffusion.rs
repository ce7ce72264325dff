//! Lateral displacement against distance dropped for the particles that start in a window,
//! sampled at several moments of a run, so that a fit of variance against drop spans many
//! drops even where every particle falls alike (plug flow).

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
