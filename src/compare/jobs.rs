//! The comparison's jobs: every (model, replica) pair run on a rayon pool with only the probes
//! the score families need, each from its own stream (`rng::stream(seed, model, replica)`),
//! started largest first and gathered in job order, so the result depends neither on the
//! number of threads nor on the order the jobs ran in.

use crate::driver::{self, ModelRun};
use crate::error::{Error, Result};
use crate::model::{Model, Needs, ParticleSet};
use crate::models::spot::Packing;
use crate::probe::diffusion::{Diffusion, DiffusionSample, FirstPassages};
use crate::probe::packing::{PackingBox, PackingProbe};
use crate::probe::profile::{StepProfiles, VelocityProfile};
use crate::probe::streamline::Streamlines;
use crate::probe::tracers::Tracers;
use crate::probe::velocity_map::{MapGrid, VelocityMap};
use crate::probe::{Probe, Table};
use crate::scene::{ModelConfig, ProbeSpec, Scene};
use nalgebra::{Point3, Vector3};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Snapshots of the diffusion window per run.
pub const DIFFUSION_SNAPSHOTS: usize = 8;

/// A row of the packing probe's table: quantity, snapshot, drained volume, x (d), z (d), value.
pub type PackingRow = (String, usize, f64, f64, f64, f64);

/// A cell of the velocity map, as the probe's table: x, y, z (d), particle-steps, mean v_x,
/// mean v_z (downward), std v_x, std v_z (d per step; NaN where not predicted).
pub type MapRow = [f64; 8];

/// What one job measured.
#[derive(Debug, Clone)]
pub struct JobOutcome {
    /// Index of the model in the scene.
    pub model: usize,
    /// Replica number, from 0.
    pub replica: usize,
    /// The driver's summary of the run (tables, timings, work, stop reason).
    pub run: ModelRun,
    /// Per requested height (d): flux-normalised bins `(x [d], v_z / Q [1/d])`.
    pub profiles: Vec<(f64, Vec<(f64, f64)>)>,
    /// Per streamline seed: the paths followed from it (shifted to start at the seed).
    pub paths: Vec<Vec<Vec<Point3<f64>>>>,
    /// Final particles: (origin, position) (d) of those never put back on top.
    pub particles: Vec<([f64; 3], [f64; 3])>,
    /// Origins (d) of the particles put back on top at least once (drained): the
    /// streamlines' flow map counts them so that a step stands for most of its particles.
    pub drained_origins: Vec<[f64; 3]>,
    /// Diffusion snapshots of the window's particles.
    pub diffusion: Vec<Vec<DiffusionSample>>,
    /// First passages of the window's particles through the ladder of drops (rung 0 is every
    /// particle at its start): drop is the rung's (d), dx the displacement there (d).
    pub passages: Vec<DiffusionSample>,
    /// A one-run model's (a DEM's) profiles step by step: per step, per profile height, the
    /// summed downward displacement per bin (d, unnormalised; the bins of `profiles`). Empty
    /// for the other models.
    pub profile_steps: Vec<Vec<Vec<f64>>>,
    /// CKM interface tracers at the end: (interface, x [d], z [d]).
    pub interface_points: Vec<(usize, f64, f64)>,
    /// Whether the model moves particles (so has particle diffusion and mixing).
    pub predicts_particles: bool,
    /// Whether the packing fills the slab in y (3D lattice), so interfaces are judged per y column.
    pub slab_columns: bool,
    /// The packing probe's rows.
    pub packing: Vec<PackingRow>,
    /// The velocity map's cells, in the grid's order (empty unless `[compare] velocity_map`).
    pub map: Vec<MapRow>,
    /// Residence: (release height [d], radius [d], drained at exit [V_p], NaN while inside).
    pub residence: Vec<(f64, f64, f64)>,
}

/// Heights (d) and bin width (d) of the scene's velocity-profile probe; none without one.
pub fn heights(scene: &Scene) -> (Vec<f64>, f64) {
    for p in &scene.probes {
        if let ProbeSpec::VelocityProfile { heights, bin } = p {
            return (heights.clone(), *bin);
        }
    }
    (Vec::new(), 1.0)
}

/// The streamline seeds of `[compare]` as points (d); `[x, z]` seeds lie at y = 0.
pub fn streamline_seeds(scene: &Scene) -> Vec<Point3<f64>> {
    scene
        .compare
        .streamline_seeds
        .as_ref()
        .map_or(Vec::new(), |s| {
            s.iter()
                .map(|c| {
                    if c.len() == 2 {
                        Point3::new(c[0], 0.0, c[1])
                    } else {
                        Point3::new(c[0], c[1], c[2])
                    }
                })
                .collect()
        })
}

/// The (model, replica) jobs in order: the CKM once, stochastic models `replicas` times.
pub fn job_list(scene: &Scene) -> Vec<(usize, usize)> {
    (0..scene.models.len())
        .flat_map(|m| {
            let n = match scene.models[m].kind() {
                "ckm" | "dem" => 1,
                _ => scene
                    .compare
                    .model_replicas
                    .get(scene.models[m].name())
                    .copied()
                    .unwrap_or(scene.compare.replicas),
            };
            (0..n).map(move |r| (m, r))
        })
        .collect()
}

/// Runs every job of `scene` on `threads` threads (0: all cores), with
/// the probes `needs` asks for.
pub fn run_all(
    scene: &Scene,
    seed: u64,
    threads: usize,
    progress: driver::ProgressMode,
    needs: Needs,
) -> Result<Vec<JobOutcome>> {
    let all: Vec<usize> = (0..job_list(scene).len()).collect();
    run_jobs(scene, seed, threads, progress, needs, &all)
}

/// Runs the jobs of `scene` at `indices` of [`job_list`] (a shard's, or all of them) on
/// `threads` threads (0: all cores; threads beyond one per job serve only a spot model's
/// striped schedule, `schedule = "stripes"`), returned in the order of `indices`.
/// A job's outcome depends only on the scene, the seed and its index, never on which other
/// jobs run beside it, nor on when it starts.
///
/// Jobs start largest first by their model's estimated work ([`start_order`]), each thread
/// taking the next as soon as it is free. Split by position instead, as a parallel iterator
/// splits its range, a scene's last model started only once a thread was done with an
/// earlier one: the relaxed packing comparison's relaxed job (two thirds of its work) began
/// after the unrelaxed one had finished, and then ran on alone.
pub fn run_jobs(
    scene: &Scene,
    seed: u64,
    threads: usize,
    progress: driver::ProgressMode,
    needs: Needs,
    indices: &[usize],
) -> Result<Vec<JobOutcome>> {
    let jobs = job_list(scene);
    let (data_first, order): (Vec<usize>, Vec<usize>) = start_order(scene, &jobs, indices)
        .into_iter()
        .partition(|&slot| scene.models[jobs[indices[slot]].0].kind() == "dem");
    let slots: Vec<Mutex<Option<Result<JobOutcome>>>> =
        indices.iter().map(|_| Mutex::new(None)).collect();
    // Models that read data (a DEM dump) run first, one after another, before any other job
    // starts: they take seconds, and a dump that does not fit the silo then fails the
    // comparison at once instead of after the other models' minutes (a funnel's dump above
    // the scene's height was found 6 min 43 s into a run).
    for &slot in &data_first {
        let (m, r) = jobs[indices[slot]];
        let outcome = run_one(scene, m, r, seed, progress, needs)?;
        *slots[slot].lock().expect("no job panics holding its slot") = Some(Ok(outcome));
    }
    let next = AtomicUsize::new(0);
    // The lowest position in `indices` of a job that failed: jobs after it are skipped, those
    // before it all run, so the error reported is the first in job order whatever the thread
    // count. A panicking job stops the queue (`StopOnPanic`) before the pool passes it on.
    let first_failed = AtomicUsize::new(usize::MAX);
    let panicked = AtomicBool::new(false);
    pool(threads)?.broadcast(|_| {
        let _guard = StopOnPanic(&panicked);
        while !panicked.load(Ordering::Relaxed) {
            let Some(&slot) = order.get(next.fetch_add(1, Ordering::Relaxed)) else {
                break;
            };
            if slot > first_failed.load(Ordering::Relaxed) {
                continue;
            }
            let (m, r) = jobs[indices[slot]];
            let outcome = run_one(scene, m, r, seed, progress, needs);
            if outcome.is_err() {
                first_failed.fetch_min(slot, Ordering::Relaxed);
            }
            *slots[slot].lock().expect("no job panics holding its slot") = Some(outcome);
        }
    });
    let mut done = Vec::with_capacity(indices.len());
    for slot in slots {
        match slot.into_inner().expect("no job panics holding its slot") {
            Some(Ok(outcome)) => done.push(outcome),
            Some(Err(e)) => return Err(e),
            None => {}
        }
    }
    assert_eq!(done.len(), indices.len(), "every job ran, as none failed");
    Ok(done)
}

/// Sets its flag when the thread unwinds through it: a job's panic stops the other threads
/// taking new jobs.
struct StopOnPanic<'a>(&'a AtomicBool);

impl Drop for StopOnPanic<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.store(true, Ordering::Relaxed);
        }
    }
}

/// The order in which the jobs at `indices` of `jobs` start, as positions in `indices`: by
/// their model's estimated work (the scene's footprints, elementary updates), largest first,
/// ties (the replicas of one model) in the order of `indices`.
pub fn start_order(scene: &Scene, jobs: &[(usize, usize)], indices: &[usize]) -> Vec<usize> {
    let work = |slot: usize| {
        scene
            .footprints
            .get(jobs[indices[slot]].0)
            .map_or(0.0, |f| f.updates())
    };
    let mut order: Vec<usize> = (0..indices.len()).collect();
    order.sort_by(|&a, &b| work(b).total_cmp(&work(a)));
    order
}

/// A pool of `threads` threads (0: one per core) for the comparison's jobs and scores.
pub fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = if threads == 0 { cores } else { threads };
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| Error::Model {
            model: "compare".into(),
            message: e.to_string(),
        })
}

/// Interface k lies between layers k and k + 1, at z = (k + 1) layer, as in
/// `scores::mixing::interfaces`: 41 CKM tracers across the width on each.
fn interface_seeds(scene: &Scene) -> Vec<(usize, Point3<f64>)> {
    let Some(layer) = scene.compare.layer_thickness else {
        return Vec::new();
    };
    let (w, y) = (
        scene.silo.width(),
        scene.silo.thickness().map_or(0.0, |t| t / 2.0),
    );
    let n = (scene.silo.height() / layer).floor() as usize;
    (0..n.saturating_sub(1))
        .flat_map(|k| {
            (0..=40).map(move |i| {
                (
                    k,
                    Point3::new(0.5 + (w - 1.0) * i as f64 / 40.0, y, (k + 1) as f64 * layer),
                )
            })
        })
        .collect()
}

/// The probes of one job and how to read their tracers back.
struct ProbePlan {
    probes: Vec<Box<dyn Probe>>,
    /// Streamline seeds (d).
    seeds: Vec<Point3<f64>>,
    /// Number of followed points (the seeds, or none).
    tracked: usize,
    /// CKM interface tracers: (interface, start point).
    interfaces: Vec<(usize, Point3<f64>)>,
    /// Index of the first interface tracer among the job's tracers.
    interface_offset: usize,
}

/// Whether model `model` of the scene packs discs: a triangular lattice in a slab is a packing
/// of discs, measured as one.
fn packs_discs(config: &ModelConfig) -> bool {
    match config {
        ModelConfig::Spot(c) => matches!(c.packing, Packing::Lattice(k) if !k.is_3d()),
        ModelConfig::Void(c) => !c.lattice.is_3d(),
        ModelConfig::Ckm(_) | ModelConfig::Dem(_) => false,
    }
}

/// Whether the packing fills the slab in y, so interfaces are judged per y column.
fn fills_slab(scene: &Scene, config: &ModelConfig) -> bool {
    match config {
        ModelConfig::Spot(c) => match c.packing {
            Packing::Lattice(kind) => kind.is_3d(),
            Packing::Random => scene.silo.is_3d(),
        },
        ModelConfig::Void(c) => c.lattice.is_3d(),
        ModelConfig::Ckm(_) => false,
        ModelConfig::Dem(_) => scene.silo.is_3d(),
    }
}

fn plan_probes(scene: &Scene, model: usize, needs: Needs) -> ProbePlan {
    let mut probes: Vec<Box<dyn Probe>> = Vec::new();
    let (hs, bin) = heights(scene);
    if needs.contains(Needs::VELOCITY) && !hs.is_empty() {
        probes.push(Box::new(VelocityProfile::new(
            hs,
            scene.silo.width(),
            scene.silo.thickness(),
            bin,
        )));
        // A DEM is one run: its steps, kept apart, give the reference's own noise.
        if scene.models[model].kind() == "dem" {
            probes.push(Box::new(StepProfiles::new(
                heights(scene).0,
                scene.silo.width(),
                scene.silo.thickness(),
                bin,
            )));
        }
    }
    let is_ckm = scene.models[model].kind() == "ckm";
    let seeds = streamline_seeds(scene);
    // Only the CKM follows its seeds' streamlines: a model that moves particles is followed
    // through its flow map (every particle's origin and end, kept anyway), which reaches far
    // further down than a few tracers do in one run (`scores::flow_map`). Its probe has no
    // seeds but still asks for paths, so the model moves and keeps every particle as before.
    let tracked = if needs.contains(Needs::PATHS) && !seeds.is_empty() {
        let followed = if is_ckm { seeds.clone() } else { Vec::new() };
        probes.push(Box::new(Streamlines::new(followed.clone(), 1.0, 0.5)));
        followed.len()
    } else {
        0
    };
    let interfaces = if is_ckm && needs.contains(Needs::LAYERS) {
        interface_seeds(scene)
    } else {
        Vec::new()
    };
    if !interfaces.is_empty() {
        probes.push(Box::new(Tracers::new(
            interfaces.iter().map(|s| s.1).collect(),
            u64::MAX,
        )));
    }
    if let (true, Some(d), false) = (
        needs.contains(Needs::DIFFUSION),
        &scene.compare.diffusion,
        is_ckm,
    ) {
        probes.push(Box::new(Diffusion::new(
            d.x,
            d.z,
            scene.drained,
            DIFFUSION_SNAPSHOTS,
        )));
        probes.push(Box::new(FirstPassages::new(
            d.x,
            d.z,
            d.above,
            d.fit_to.unwrap_or(f64::INFINITY),
        )));
    }
    if let (true, Some(p), false) = (
        needs.contains(Needs::PACKING),
        &scene.compare.packing,
        is_ckm,
    ) {
        let discs = packs_discs(&scene.models[model]);
        probes.push(Box::new(PackingProbe::new(
            PackingBox {
                width: scene.silo.width(),
                thickness: if discs { None } else { scene.silo.thickness() },
            },
            scene.drained,
            p.snapshots,
            p.bin,
        )));
    }
    if let (true, Some(m)) = (needs.contains(Needs::MAP), &scene.compare.velocity_map) {
        probes.push(Box::new(VelocityMap::new(
            &scene.silo,
            MapGrid::new(&scene.silo, m.cell, m.cell_y),
            m.every,
        )));
    }
    if let (true, Some(r)) = (needs.contains(Needs::TRACERS), &scene.compare.residence) {
        probes.push(Box::new(r.probe(&scene.silo)));
    }
    ProbePlan {
        probes,
        seeds,
        tracked,
        interfaces,
        interface_offset: tracked,
    }
}

fn run_one(
    scene: &Scene,
    model: usize,
    replica: usize,
    seed: u64,
    progress: driver::ProgressMode,
    needs: Needs,
) -> Result<JobOutcome> {
    let mut plan = plan_probes(scene, model, needs);
    let label = if scene.models[model].kind() != "ckm" {
        format!("{}#{replica}", scene.models[model].name())
    } else {
        scene.models[model].name().to_string()
    };
    let bar = driver::progress(scene, &label, progress);
    let probes = std::mem::take(&mut plan.probes);
    let (run, final_model): (ModelRun, Box<dyn Model>) =
        driver::run_job(scene, model, replica, seed, probes, &bar)?;
    let table = |name: &str| run.tables.iter().find(|t| t.name == name);
    let profiles = table("profiles").map_or(Vec::new(), parse_profiles);
    let all_paths = table("streamlines").map_or(Vec::new(), |t| parse_paths(t, plan.tracked));
    let paths = group_paths(&plan, &all_paths);
    let diffusion =
        table("diffusion_samples").map_or(vec![Vec::new(); DIFFUSION_SNAPSHOTS], parse_diffusion);
    let passages = table("diffusion_passages").map_or(Vec::new(), parse_passages);
    let profile_steps =
        table("profile_steps").map_or(Vec::new(), |t| parse_profile_steps(t, &profiles));
    let packing = table("packing").map_or(Vec::new(), parse_packing);
    let rows = |name: &str| {
        table(name).map_or(Vec::new(), |t| {
            t.rows.iter().map(|r| numbers(r)).collect::<Vec<_>>()
        })
    };
    let map = rows("velocity_map")
        .into_iter()
        .map(|v| std::array::from_fn(|k| v[k]))
        .collect();
    let residence = rows("residence")
        .into_iter()
        .map(|v| (v[0], v[4], v[5]))
        .collect();
    let view = final_model.view();
    let particles = view.particles.map_or(Vec::new(), |p: &dyn ParticleSet| {
        (0..p.count())
            .filter(|&id| p.returns(id) == 0)
            .filter_map(|id| {
                p.position(id)
                    .map(|now| (p.origin(id).coords.into(), now.coords.into()))
            })
            .collect()
    });
    let drained_origins = view.particles.map_or(Vec::new(), |p: &dyn ParticleSet| {
        (0..p.count())
            .filter(|&id| p.returns(id) > 0)
            .map(|id| p.origin(id).coords.into())
            .collect()
    });
    let interface_points = view
        .tracers
        .iter()
        .filter(|t| t.seed >= plan.interface_offset && !t.drained)
        .map(|t| {
            (
                plan.interfaces[t.seed - plan.interface_offset].0,
                t.position.x,
                t.position.z,
            )
        })
        .collect();
    Ok(JobOutcome {
        model,
        replica,
        predicts_particles: view.particles.is_some(),
        slab_columns: fills_slab(scene, &scene.models[model]),
        packing,
        run,
        profiles,
        paths,
        particles,
        drained_origins,
        diffusion,
        passages,
        profile_steps,
        interface_points,
        map,
        residence,
    })
}

/// Paths grouped by seed: the seed's followed points, each shifted to start at the seed.
fn group_paths(plan: &ProbePlan, all_paths: &[Vec<Point3<f64>>]) -> Vec<Vec<Vec<Point3<f64>>>> {
    (0..plan.seeds.len())
        .map(|s| {
            all_paths
                .get(s)
                .into_iter()
                .map(|p| {
                    let shift = p
                        .first()
                        .map_or(Vector3::zeros(), |start| plan.seeds[s] - start);
                    p.iter().map(|q| q + shift).collect()
                })
                .collect()
        })
        .collect()
}

fn numbers(row: &[String]) -> Vec<f64> {
    row.iter().map(|c| c.parse().unwrap_or(f64::NAN)).collect()
}

fn parse_profiles(table: &Table) -> Vec<(f64, Vec<(f64, f64)>)> {
    let mut out: Vec<(f64, Vec<(f64, f64)>)> = Vec::new();
    for row in &table.rows {
        let v = numbers(row);
        match out.iter_mut().find(|(h, _)| *h == v[0]) {
            Some((_, bins)) => bins.push((v[1], v[2])),
            None => out.push((v[0], vec![(v[1], v[2])])),
        }
    }
    out
}

fn parse_paths(table: &Table, tracked: usize) -> Vec<Vec<Point3<f64>>> {
    let mut paths = vec![Vec::new(); tracked];
    for row in &table.rows {
        let v = numbers(row);
        paths[v[0] as usize].push(Point3::new(v[1], v[2], v[3]));
    }
    paths
}

fn parse_diffusion(table: &Table) -> Vec<Vec<DiffusionSample>> {
    let mut diffusion = vec![Vec::new(); DIFFUSION_SNAPSHOTS];
    for row in &table.rows {
        let v = numbers(row);
        if let Some(snapshot) = diffusion.get_mut(v[0] as usize) {
            snapshot.push(DiffusionSample {
                x0: v[1],
                z0: v[2],
                drop: v[3],
                dx: v[4],
            });
        }
    }
    diffusion
}

/// The rows of `profile_steps` by step, height and bin of `profiles`.
fn parse_profile_steps(table: &Table, profiles: &[(f64, Vec<(f64, f64)>)]) -> Vec<Vec<Vec<f64>>> {
    let mut steps: Vec<Vec<Vec<f64>>> = Vec::new();
    let empty: Vec<Vec<f64>> = profiles.iter().map(|p| vec![0.0; p.1.len()]).collect();
    for row in &table.rows {
        let v = numbers(row);
        let step = v[0] as usize;
        while steps.len() <= step {
            steps.push(empty.clone());
        }
        let Some(k) = profiles.iter().position(|p| p.0 == v[1]) else {
            continue;
        };
        let width = profiles[k].1.get(1).map_or(1.0, |b| b.0) - profiles[k].1[0].0;
        let i = ((v[2] - profiles[k].1[0].0) / width).round() as usize;
        if let Some(bin) = steps[step][k].get_mut(i) {
            *bin = v[3];
        }
    }
    steps
}

fn parse_passages(table: &Table) -> Vec<DiffusionSample> {
    table
        .rows
        .iter()
        .map(|row| {
            let v = numbers(row);
            DiffusionSample {
                x0: v[0],
                z0: v[1],
                drop: v[2],
                dx: v[3],
            }
        })
        .collect()
}

fn parse_packing(table: &Table) -> Vec<PackingRow> {
    table
        .rows
        .iter()
        .map(|r| {
            let v = |k: usize| r[k].parse().unwrap_or(f64::NAN);
            (
                r[0].clone(),
                r[1].parse().unwrap_or(0),
                v(2),
                v(3),
                v(4),
                v(5),
            )
        })
        .collect()
}
