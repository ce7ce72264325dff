//! A DEM simulation replayed as a model: a LAMMPS or LIGGGHTS dump stepped through snapshot
//! by snapshot behind the [`Model`] interface, so that every probe and score reads it as it
//! reads the other models, and `[compare] reference = "dem"` scores them against it.
//!
//! Rules, stated here because results depend on them:
//! - Units: positions become `(p - origin) / diameter` (d), after positions along a periodic
//!   axis of the dump's box are wrapped into the box.
//! - Window: the run starts at the window's first snapshot (`skip` snapshots in, or the first
//!   at or after `from_step`); each step is the next snapshot; the run stops with
//!   [`StopReason::EndOfData`] when the dump ends, which is a short run, not an error.
//! - Clock: a particle of the previous snapshot that is gone, below z = 0, or re-inserted on
//!   top drains one particle, converted with [`crate::model::clock_volume_per_particle`] from
//!   the count and top of the packing in the window's first snapshot (see [`packing_top`]:
//!   particles in free fall above it are not counted), as the other particle models convert
//!   theirs; with `flow_rate`, that many particles per snapshot instead.
//! - Velocities: only the packing moves (particles above its top, [`packing_top`], are falling
//!   onto it and are left out). With `timestep` and a dump holding `vx vy vz`, each particle
//!   moves by its dumped velocity times the time since the previous snapshot, centred on its
//!   position (one [`Move`]; the velocity-profile probe bins them): instantaneous velocities,
//!   as DEM analyses average them. Otherwise each particle's displacement between
//!   consecutive snapshots is its move, skipped across a periodic boundary or a re-insertion,
//!   and for particles outside the packing at either end.
//! - Particles: origins are the positions in the window's first snapshot; see
//!   [`particles`] for returns. Tracers follow the particle nearest each seed there.
//! - Deterministic: one replica; the random stream is not used.

pub mod particles;
pub mod settings;

use crate::dump::{Snapshot, Snapshots};
use crate::error::{Error, InvalidField, Result};
use crate::model::{
    Model, Move, Needs, ParticleSet, Request, StepInfo, StopReason, Tracer, View, WorkCounters,
};
use crate::rng::SimRng;
use crate::settings::field;
use crate::silo::Silo;
use nalgebra::Point3;
use particles::Particles;
use std::path::PathBuf;

/// Where the steady window starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Window {
    /// After this many snapshots.
    Skip(usize),
    /// At the first snapshot whose timestep (integration steps) is at least this.
    FromStep(u64),
}

/// What the scene learnt of the dump when it resolved it against the scene file.
#[derive(Debug, Clone, PartialEq)]
pub struct DumpInfo {
    /// The dump's files, in order.
    pub files: Vec<PathBuf>,
    /// d in dump length units (given, or twice the first snapshot's mean radius).
    pub diameter: f64,
    /// Whether the dump has radii (so the packing measures can be made).
    pub radii: bool,
    /// Whether the first snapshot's box is periodic in y (`pp`), and its length there
    /// (dump length units).
    pub periodic_y: (bool, f64),
}

/// A DEM model's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct DemConfig {
    /// Name in the scene.
    pub name: String,
    /// Field path for errors, e.g. `model[1]`.
    pub field_path: String,
    /// The dump as written in the scene (relative to the scene file).
    pub dump: String,
    /// d in dump length units, if given.
    pub diameter: Option<f64>,
    /// Dump coordinates (dump length units) of the silo's corner at x = y = z = 0.
    pub origin: [f64; 3],
    /// The steady window.
    pub window: Window,
    /// Particles drained per snapshot, replacing the count from the ids.
    pub flow_rate: Option<f64>,
    /// Dump time units per integration step; with it, moves come from dumped velocities.
    pub timestep: Option<f64>,
    /// Filled in by [`DemConfig::resolve`] when the scene is loaded.
    pub data: Option<DumpInfo>,
}

/// The DEM dump behind the [`Model`] trait.
pub struct DemModel {
    config: DemConfig,
    snapshots: Option<Snapshots>,
    /// The snapshot read ahead at setup, to know the window holds two.
    pending: Option<Snapshot>,
    particles: Particles,
    tracer_ids: Vec<usize>,
    tracers: Vec<Tracer>,
    moves: Vec<Move>,
    needs: Needs,
    diameter: f64,
    /// Half the periodic box lengths (d), infinite along walled axes.
    wrap: [f64; 3],
    /// A rise (d) beyond which a particle was re-inserted on top.
    rise: f64,
    /// Whether the silo is periodic in y (checked against the dump when the scene is read).
    periodic_y: bool,
    /// Bulk particle volumes one drained particle counts for on the clock.
    volume_per_particle: f64,
    drained: u64,
    steps: u64,
    updates: u64,
    first_step: u64,
    last_step: u64,
    start_count: usize,
    ended: bool,
}

impl DemModel {
    /// A model with `config`; the dump is opened in `setup`.
    pub fn new(config: DemConfig) -> Self {
        Self {
            config,
            snapshots: None,
            pending: None,
            particles: Particles::default(),
            tracer_ids: Vec::new(),
            tracers: Vec::new(),
            moves: Vec::new(),
            needs: Needs::NONE,
            diameter: 1.0,
            wrap: [f64::INFINITY; 3],
            rise: f64::INFINITY,
            periodic_y: false,
            volume_per_particle: 1.0,
            drained: 0,
            steps: 0,
            updates: 0,
            first_step: 0,
            last_step: 0,
            start_count: 0,
            ended: false,
        }
    }

    fn invalid(&self, name: &str, problem: impl Into<String>) -> Error {
        Error::Invalid(InvalidField::new(
            field(&self.config.field_path, name),
            problem,
        ))
    }

    fn data(&self) -> Result<&DumpInfo> {
        self.config.data.as_ref().ok_or_else(|| Error::Model {
            model: self.config.name.clone(),
            message: "the dump was not resolved against a scene file (load the scene first)".into(),
        })
    }

    /// The snapshot's particles in d: wrapped along periodic axes, shifted and scaled.
    fn points(&self, s: &Snapshot) -> Vec<(u64, Point3<f64>)> {
        let o = self.config.origin;
        let d = self.diameter;
        s.id.iter()
            .zip(&s.position)
            .map(|(&id, p)| {
                let q: [f64; 3] = std::array::from_fn(|a| {
                    let [lo, hi] = s.bounds[a];
                    let v = if s.periodic[a] && hi > lo {
                        lo + (p[a] - lo).rem_euclid(hi - lo)
                    } else {
                        p[a]
                    };
                    (v - o[a]) / d
                });
                (id, Point3::from(q))
            })
            .collect()
    }

    /// Takes in snapshot `s`: particles, moves and the drained count.
    fn take(&mut self, s: &Snapshot) -> Result<()> {
        let points = self.points(s);
        self.moves.clear();
        let update = self
            .particles
            .update(
                points.iter().copied(),
                self.wrap,
                self.rise,
                &mut self.moves,
            )
            .map_err(|id| {
                self.invalid(
                    "dump",
                    format!(
                        "id {id} appears twice in the snapshot at timestep {}: ids must be unique",
                        s.timestep
                    ),
                )
            })?;
        if let Some(moves) = self.velocity_moves(s, &points) {
            self.moves = moves;
        }
        // Only the packing moves as a granular flow: particles falling onto its surface (a
        // DEM's refill) are left out of the profiles and maps.
        let heights: Vec<f64> = points.iter().map(|p| p.1.z).filter(|z| *z >= 0.0).collect();
        let top = packing_top(&heights).1;
        self.moves.retain(|m| m.from.z < top && m.to.z < top);
        if !self.needs.contains(Needs::VELOCITY) {
            self.moves.clear();
        }
        self.drained += update.drained;
        self.updates += update.updated;
        self.last_step = s.timestep;
        Ok(())
    }

    /// The moves from `s`'s dumped velocities (see the module's rules), when the dump has them,
    /// `timestep` is given and a previous snapshot fixes the time between the two; `points` are
    /// `s`'s particles in d, already taken in (so every id has its index).
    fn velocity_moves(&self, s: &Snapshot, points: &[(u64, Point3<f64>)]) -> Option<Vec<Move>> {
        let (dt, velocity) = (self.config.timestep?, s.velocity.as_ref()?);
        if self.particles.snapshots() < 2 {
            return None;
        }
        let span = s.timestep.checked_sub(self.last_step)? as f64 * dt / self.diameter;
        Some(
            points
                .iter()
                .zip(velocity)
                .filter(|((_, p), _)| p.z >= 0.0)
                .map(|(&(id, p), v)| {
                    let half = nalgebra::Vector3::from(*v) * (0.5 * span);
                    Move {
                        id: self.particles.index_of(id).expect("taken in") as u32,
                        from: p - half,
                        to: p + half,
                    }
                })
                .collect(),
        )
    }

    /// The drained volume so far (bulk particle volumes).
    fn clock(&self) -> f64 {
        let particles = match self.config.flow_rate {
            Some(q) => q * self.steps as f64,
            None => self.drained as f64,
        };
        particles * self.volume_per_particle
    }

    /// Reads up to the window's first snapshot.
    fn window_start(&mut self, snapshots: &mut Snapshots) -> Result<Snapshot> {
        let mut seen = 0usize;
        let mut last = None;
        for s in snapshots.by_ref() {
            let s = s?;
            let starts = match self.config.window {
                Window::Skip(n) => seen == n,
                Window::FromStep(t) => s.timestep >= t,
            };
            if starts {
                return Ok(s);
            }
            seen += 1;
            last = Some(s.timestep);
        }
        Err(self.invalid(
            "window",
            match self.config.window {
                Window::Skip(n) => format!(
                    "skip = {n} snapshots, but the dump holds {seen}: the window starts past its end"
                ),
                Window::FromStep(t) => format!(
                    "from_step = {t}, but the dump's last timestep is {}: the window starts past its end",
                    last.map_or("none".into(), |l| l.to_string())
                ),
            },
        ))
    }

    /// Refuses a first window snapshot whose packing does not fit `silo`.
    fn check_fit(&self, silo: &Silo, s: &Snapshot) -> Result<()> {
        // A centre may touch a wall but not cross it; the slack only absorbs rounding.
        const SLACK: f64 = 1e-6;
        let limits = [
            ("x", Some(silo.width()), "width"),
            ("y", silo.thickness(), "thickness"),
            ("z", Some(silo.height()), "height"),
        ];
        let points = self.points(s);
        let inside: Vec<&(u64, Point3<f64>)> = points.iter().filter(|(_, p)| p.z >= 0.0).collect();
        if inside.is_empty() {
            return Err(self.invalid(
                "origin",
                format!(
                    "the window's first snapshot (timestep {}) has no particle above the floor z = 0: check origin and diameter",
                    s.timestep
                ),
            ));
        }
        for (id, p) in inside {
            for (a, &(axis, limit, what)) in limits.iter().enumerate() {
                let Some(limit) = limit else { continue };
                if p[a] < -SLACK || p[a] > limit + SLACK {
                    return Err(self.invalid(
                        "origin",
                        format!(
                            "the window's first snapshot (timestep {}) has particle {id} at {axis} = {:.4} d, outside the silo's {what} (0 to {limit} d): check origin, diameter and [silo]",
                            s.timestep, p[a]
                        ),
                    ));
                }
            }
            // Walls other than the bounding box's: the centre on or inside them.
            let wall = silo.nearest_wall(p.x, p.y, p.z);
            if !silo.is_box() && wall.distance < -SLACK {
                return Err(self.invalid(
                    "origin",
                    format!(
                        "the window's first snapshot (timestep {}) has particle {id} at ({:.4}, {:.4}, {:.4}) d, {:.4} d outside the {}'s walls: check origin, diameter and [silo]",
                        s.timestep,
                        p.x,
                        p.y,
                        p.z,
                        -wall.distance,
                        silo.shape_name()
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// The packing among particle heights `z` (d, all at or above the floor): its particle count
/// and its top (its highest centre plus a radius). Particles falling onto the free surface
/// (a DEM's refill) are not in it: slabs 1 d high are counted from the floor, and the packing
/// ends at the first slab above the median height that holds under half the median count of
/// the slabs below the median (the bulk); without such a slab every particle is in it.
pub fn packing_top(z: &[f64]) -> (usize, f64) {
    if z.is_empty() {
        return (0, 0.5);
    }
    let mut sorted = z.to_vec();
    sorted.sort_by(f64::total_cmp);
    // The non-empty slabs and their counts, never a table as high as the highest particle:
    // one particle far above the silo (z = 1e13 d) must cost nothing.
    let mut slabs: Vec<(f64, usize)> = Vec::new();
    for &h in &sorted {
        let slab = h.floor();
        match slabs.last_mut() {
            Some((s, c)) if *s == slab => *c += 1,
            _ => slabs.push((slab, 1)),
        }
    }
    let median = sorted[sorted.len() / 2];
    let below = median.floor();
    // The bulk: the median count of slabs 0 to below - 1 (at least slab 0), empty ones 0.
    let width = below.max(1.0);
    let mut counts: Vec<usize> = slabs
        .iter()
        .filter(|(s, _)| *s < width)
        .map(|&(_, c)| c)
        .collect();
    counts.sort_unstable();
    let zeros = width - counts.len() as f64;
    let middle = (width / 2.0).floor();
    let bulk = if middle < zeros {
        0
    } else {
        counts[(middle - zeros) as usize]
    };
    // The first slab above the median holding under half the bulk: an empty one (a gap in
    // the non-empty slabs) or a thin one. A bulk of 0 makes no slab thin.
    let mut cut = None;
    if bulk > 0 {
        let mut expected = below + 1.0;
        for &(slab, c) in slabs.iter().filter(|(s, _)| *s > below) {
            if slab != expected {
                cut = Some(expected);
                break;
            }
            if 2 * c < bulk {
                cut = Some(slab);
                break;
            }
            expected = slab + 1.0;
        }
    }
    let n = cut.map_or(sorted.len(), |cut| sorted.partition_point(|&h| h < cut));
    (n, sorted[n - 1].max(0.0) + 0.5)
}

impl Model for DemModel {
    fn name(&self) -> &str {
        &self.config.name
    }

    fn kind(&self) -> &'static str {
        "dem"
    }

    fn provides(&self) -> Needs {
        let particles = Needs::VELOCITY
            | Needs::TEMPERATURE
            | Needs::MAP
            | Needs::TRACERS
            | Needs::PATHS
            | Needs::DIFFUSION
            | Needs::LAYERS;
        match &self.config.data {
            Some(d) if d.radii => particles | Needs::PACKING,
            _ => particles,
        }
    }

    fn setup(&mut self, silo: &Silo, request: &Request, _rng: &mut SimRng) -> Result<()> {
        let data = self.data()?.clone();
        self.diameter = data.diameter;
        let mut snapshots = Snapshots::new(data.files);
        let first = self.window_start(&mut snapshots)?;
        self.check_fit(silo, &first)?;
        let second = match snapshots.next().transpose()? {
            Some(s) => s,
            None => {
                return Err(self.invalid(
                    "window",
                    format!(
                        "the window holds one snapshot (timestep {}): velocities and the clock need two",
                        first.timestep
                    ),
                ));
            }
        };
        self.wrap = std::array::from_fn(|a| {
            let [lo, hi] = first.bounds[a];
            if first.periodic[a] {
                0.5 * (hi - lo) / self.diameter
            } else {
                f64::INFINITY
            }
        });
        self.rise = 0.5 * silo.height();
        self.periodic_y = silo.periodic_y();
        self.needs = request.needs;
        self.take(&first)?;
        self.first_step = first.timestep;
        let p = &self.particles;
        let present: Vec<usize> = (0..p.count())
            .filter(|&k| p.position(k).is_some())
            .collect();
        let heights: Vec<f64> = present
            .iter()
            .filter_map(|&k| p.position(k))
            .map(|q| q.z)
            .collect();
        let (count, top) = packing_top(&heights);
        self.start_count = count;
        self.volume_per_particle = crate::model::clock_volume_per_particle(silo, count, top);
        self.tracer_ids = request
            .tracer_seeds
            .iter()
            .map(|seed| {
                let k = crate::model::nearest(
                    present.len(),
                    |i| p.position(present[i]).expect("present"),
                    seed,
                )
                .expect("the fit check found particles");
                present[k]
            })
            .collect();
        self.tracers = self
            .tracer_ids
            .iter()
            .enumerate()
            .map(|(seed, &k)| Tracer {
                seed,
                position: p.origin(k),
                drained: false,
            })
            .collect();
        self.moves.clear();
        self.pending = Some(second);
        self.snapshots = Some(snapshots);
        Ok(())
    }

    fn step(&mut self, _rng: &mut SimRng) -> Result<StepInfo> {
        let next = match self.pending.take() {
            Some(s) => Some(s),
            None => match self.snapshots.as_mut() {
                Some(s) => s.next().transpose()?,
                None => {
                    return Err(Error::Model {
                        model: self.config.name.clone(),
                        message: "step called before setup".into(),
                    });
                }
            },
        };
        let Some(snapshot) = next else {
            self.ended = true;
            self.moves.clear();
            return Ok(StepInfo {
                drained: self.clock(),
                stop: Some(StopReason::EndOfData),
            });
        };
        self.take(&snapshot)?;
        self.steps += 1;
        for (tracer, &k) in self.tracers.iter_mut().zip(&self.tracer_ids) {
            match self.particles.position(k) {
                Some(p) if self.particles.returns(k) == 0 => tracer.position = p,
                _ => tracer.drained = true,
            }
        }
        Ok(StepInfo {
            drained: self.clock(),
            stop: None,
        })
    }

    fn view(&self) -> View<'_> {
        View {
            drained: self.clock(),
            field: None,
            tracers: &self.tracers,
            moves: &self.moves,
            totals: None,
            particles: Some(&self.particles),
            step_duration: 1.0,
            move_cell: [0.0; 2],
        }
    }

    fn work(&self) -> WorkCounters {
        WorkCounters {
            steps: self.steps,
            particle_updates: self.updates,
            ..WorkCounters::default()
        }
    }

    fn describe(&self) -> String {
        let clock = match self.config.flow_rate {
            Some(q) => format!("{q} particles drained per snapshot (flow_rate)"),
            None => "drained particles counted by id".into(),
        };
        format!(
            "DEM dump {:?}: {} snapshots replayed from timestep {} to {}{}, d = {} dump length units, {} particles in the first window snapshot, {clock}, a drained particle is {:.4} bulk particle volumes on the clock",
            self.config.dump,
            self.steps,
            self.first_step,
            self.last_step,
            if self.ended { " (the dump's end)" } else { "" },
            self.diameter,
            self.start_count,
            self.volume_per_particle
        ) + if self.periodic_y {
            ", periodic in y as the silo"
        } else {
            ""
        }
    }
}

#[cfg(test)]
mod tests {
    use super::packing_top;

    #[test]
    fn the_packing_top_leaves_out_particles_falling_onto_it() {
        // 40 particles a slab from z = 0 to 30 d, then 3 falling between 35 and 45 d.
        let mut z: Vec<f64> = (0..30 * 40)
            .map(|k| (k / 40) as f64 + 0.025 * (k % 40) as f64)
            .collect();
        let packed = z.clone();
        z.extend([35.2, 40.7, 44.9]);
        let top = packed.iter().copied().fold(0.0, f64::max) + 0.5;
        assert_eq!(packing_top(&z), (packed.len(), top));
        // A packing alone is all of it; so is one particle.
        assert_eq!(packing_top(&packed), (packed.len(), top));
        assert_eq!(packing_top(&[2.0]), (1, 2.5));
        // One particle far above: out of the packing, at no cost (the slab table this
        // replaced was as high as the particle: 1e13 slabs, or an overflow at 1e300).
        for far in [1e13, 1e300, f64::MAX] {
            let mut z = packed.clone();
            z.push(far);
            assert_eq!(packing_top(&z), (packed.len(), top), "{far}");
        }
    }
}
