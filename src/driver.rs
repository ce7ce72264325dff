//! Runs a scene: builds each model on the scene's silo with the probes' union of needs, steps
//! it to the drained-volume target, and writes the tables and a manifest.
//!
//! Output goes to `DIR/<scene name>/run/` (`compare` writes `.../compare/`, so neither
//! replaces the other's), staged in a hidden sibling `.run.partial-<host>-<pid>-<token>`
//! (marked with its owner) renamed into place only when complete: a failed or interrupted run
//! never leaves a partial result where a complete one is expected, and never replaces an
//! earlier result. Staging entries of processes of this host that provably no longer exist
//! (killed outright) are cleared by the next run into the same folder, and nothing else
//! ([`staging`]); those of an interrupted process it removes itself ([`remove_staging`]).

use crate::error::{Error, Result};
use crate::model::{Model, MoveFilter, Needs, Request, StopReason, View, WorkCounters};
use crate::probe::{Probe, Table};
use crate::rng::{self, SimRng};
use crate::scene::{ModelConfig, Scene, WarmUp};
use std::time::Instant;

mod output;
mod progress;
pub mod staging;
pub use output::{
    check_writable, clear_stale, lock_output, manifest, output_dir, remove_staging, write_csv,
    write_directory, write_file, write_outputs,
};
pub use progress::{Progress, ProgressMode, progress};
pub use staging::OutputLock;

/// Builds the model a configuration describes (each model's settings know how, through the
/// scene's model registry).
pub fn build_model(config: &ModelConfig) -> Box<dyn Model> {
    config.build()
}

/// What one model's run produced.
#[derive(Debug, Clone)]
pub struct ModelRun {
    /// The model's name.
    pub name: String,
    /// Its kind (`ckm`, ...).
    pub kind: String,
    /// How it was set up (method, grid, lattice).
    pub description: String,
    /// The probes' tables.
    pub tables: Vec<Table>,
    /// The probes' files (particle snapshots): paths relative to the model's folder, bytes.
    pub files: Vec<(String, Vec<u8>)>,
    /// Work counters at the end.
    pub work: WorkCounters,
    /// Wall-clock seconds of setup.
    pub setup_seconds: f64,
    /// The warm start: steps taken and volume drained (particle volumes) before the clock
    /// started.
    pub warm_up: (u64, f64),
    /// Wall-clock seconds of the warm start.
    pub warm_up_seconds: f64,
    /// Wall-clock seconds of stepping and observing.
    pub run_seconds: f64,
    /// CPU seconds of the whole job (setup, run, probes) on its thread.
    pub cpu_seconds: f64,
    /// Drained volume reached (particle volumes).
    pub drained: f64,
    /// Why it stopped.
    pub stop: StopReason,
}

/// The union of the probes' requests; each probe's tracer seeds start at the returned offset.
fn union_request(probes: &[Box<dyn Probe>]) -> (Request, Vec<usize>) {
    let mut all = Request {
        tracer_every: u64::MAX,
        moves: MoveFilter::none(),
        ..Request::default()
    };
    let mut offsets = Vec::new();
    for p in probes {
        let r = p.request();
        offsets.push(all.tracer_seeds.len());
        all.needs |= r.needs;
        all.heights.extend(r.heights);
        all.tracer_seeds.extend(r.tracer_seeds);
        all.top_of_interest = all.top_of_interest.max(r.top_of_interest);
        all.tracer_every = all.tracer_every.min(r.tracer_every);
        // Only probes that read moves say which (the others' filters mean nothing).
        if r.needs.contains(Needs::VELOCITY) {
            all.moves.union(&r.moves);
        }
    }
    all.heights.sort_by(f64::total_cmp);
    all.heights.dedup();
    (all, offsets)
}

/// The view a probe sees: only its own tracers, renumbered from 0.
fn probe_view<'a>(
    view: &View<'a>,
    first: usize,
    count: usize,
    scratch: &'a mut Vec<crate::model::Tracer>,
) -> View<'a> {
    scratch.clear();
    scratch.extend(
        view.tracers
            .iter()
            .filter(|t| (first..first + count).contains(&t.seed))
            .map(|t| crate::model::Tracer {
                seed: t.seed - first,
                ..*t
            }),
    );
    View {
        tracers: scratch,
        ..*view
    }
}

/// Runs `model` unobserved by `warm_up` (its transit, or to a drained volume), then starts
/// its clock; returns the steps taken and the volume drained meanwhile (particle volumes).
/// A model that stops during its warm start (jammed, emptied) starts its clock there.
fn warm_start(model: &mut dyn Model, warm_up: WarmUp, rng: &mut SimRng) -> Result<(u64, f64)> {
    let transit = model.transit_steps();
    if transit == 0 {
        return Ok((0, 0.0));
    }
    let mut steps = 0u64;
    let mut drained = 0.0;
    loop {
        let done = match warm_up {
            WarmUp::Transit => steps >= transit,
            WarmUp::Volume(v) => drained >= v,
        };
        if done {
            break;
        }
        let info = model.step(rng)?;
        steps += 1;
        drained = info.drained;
        if info.stop.is_some() {
            // Nothing more can move (jammed, emptied): the clock starts here, and the run's
            // first step reports the same stop; the manifest's warm_up_steps shows it short.
            break;
        }
    }
    if steps > 0 {
        model.start_clock();
    }
    Ok((steps, drained))
}

/// Runs model `index` of `scene` as replica `replica` of `seed`, observed by `probes`, and
/// returns its run and the model in its final state (for observables read at the end).
pub fn run_job(
    scene: &Scene,
    index: usize,
    replica: usize,
    seed: u64,
    mut probes: Vec<Box<dyn Probe>>,
    bar: &Progress,
) -> Result<(ModelRun, Box<dyn Model>)> {
    let cpu = cpu_time::ThreadTime::now();
    let mut model = build_model(&scene.models[index]);
    for p in probes.iter_mut() {
        p.fit(model.provides());
    }
    let (request, offsets) = union_request(&probes);
    let counts: Vec<usize> = probes
        .iter()
        .map(|p| p.request().tracer_seeds.len())
        .collect();
    let missing = request.needs & !model.provides();
    if !missing.is_empty() {
        return Err(Error::Model {
            model: model.name().to_string(),
            message: format!("cannot provide {}", missing.names().join(", ")),
        });
    }
    let mut rng = rng::stream(seed, index, replica);
    let started = Instant::now();
    model
        .setup(&scene.silo, &request, &mut rng)
        .map_err(|e| scene.attribute(e))?;
    let setup_seconds = started.elapsed().as_secs_f64();
    let started = Instant::now();
    let warm_up = warm_start(model.as_mut(), scene.warm_up, &mut rng)?;
    let warm_up_seconds = started.elapsed().as_secs_f64();
    let mut scratch = Vec::new();
    let started = Instant::now();
    {
        let view = model.view();
        for (k, p) in probes.iter_mut().enumerate() {
            p.start(&probe_view(&view, offsets[k], counts[k], &mut scratch));
        }
    }
    let observing = !request.needs.is_empty();
    let mut steps = 0u64;
    let stop = loop {
        let info = model.step(&mut rng)?;
        steps += 1;
        // A replayed model that found its data at an end moved nothing: not a step to observe
        // (a velocity map would count every particle as still in it).
        if observing && info.stop != Some(StopReason::EndOfData) {
            let view = model.view();
            for (k, p) in probes.iter_mut().enumerate() {
                p.observe(&probe_view(&view, offsets[k], counts[k], &mut scratch));
            }
        }
        bar.update(info.drained, steps);
        if let Some(reason) = info.stop {
            break reason;
        }
        if info.drained >= scene.drained {
            break StopReason::Target;
        }
        if scene.max_steps.is_some_and(|m| steps >= m) {
            break StopReason::MaxSteps;
        }
    };
    bar.finish();
    model.finish();
    let view = model.view();
    let tables = probes
        .iter_mut()
        .enumerate()
        .map(|(k, p)| p.finish(&probe_view(&view, offsets[k], counts[k], &mut scratch)))
        .collect();
    let files = probes.iter_mut().flat_map(|p| p.files()).collect();
    let run = ModelRun {
        name: model.name().to_string(),
        kind: model.kind().to_string(),
        description: model.describe(),
        tables,
        files,
        work: model.work(),
        setup_seconds,
        warm_up,
        warm_up_seconds,
        run_seconds: started.elapsed().as_secs_f64(),
        cpu_seconds: cpu.elapsed().as_secs_f64(),
        drained: view.drained,
        stop,
    };
    Ok((run, model))
}

/// Runs model `index` of `scene` with `seed` and the scene's probes, reporting progress in
/// `mode` (`true`: a bar, `false`: nothing).
pub fn run_model(
    scene: &Scene,
    index: usize,
    seed: u64,
    mode: impl Into<ProgressMode>,
) -> Result<ModelRun> {
    let name = scene.models[index].name().to_string();
    let bar = progress(scene, &name, mode);
    Ok(run_job(scene, index, 0, seed, scene.probes(), &bar)?.0)
}

/// Runs every model of `scene`, returned in the scene's order. Models that read data (a DEM
/// dump) run first: they take seconds, and a dump that does not fit the silo then fails the
/// run before the other models' minutes (as in a comparison, `compare::jobs::run_jobs`).
pub fn run_scene(scene: &Scene, seed: u64, mode: impl Into<ProgressMode>) -> Result<Vec<ModelRun>> {
    let mode = mode.into();
    let (data, rest): (Vec<usize>, Vec<usize>) =
        (0..scene.models.len()).partition(|&k| scene.models[k].kind() == "dem");
    let mut runs: Vec<Option<ModelRun>> = (0..scene.models.len()).map(|_| None).collect();
    for k in data.into_iter().chain(rest) {
        runs[k] = Some(run_model(scene, k, seed, mode)?);
    }
    Ok(runs
        .into_iter()
        .map(|r| r.expect("every model ran"))
        .collect())
}

/// Merges the models' tables by name, with a leading `model` column.
pub fn merged_tables(runs: &[ModelRun]) -> Vec<Table> {
    let mut merged: Vec<Table> = Vec::new();
    for run in runs {
        for t in &run.tables {
            let t = t.clone().with_leading_column("model", &run.name);
            match merged.iter_mut().find(|m| m.name == t.name) {
                Some(m) => m.rows.extend(t.rows),
                None => merged.push(t),
            }
        }
    }
    merged
}

/// Whether any probe of the scene needs `needs`.
pub fn scene_needs(scene: &Scene) -> Needs {
    union_request(&scene.probes()).0.needs
}
