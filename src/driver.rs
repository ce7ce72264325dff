//! Runs a scene: builds each model on the scene's silo with the probes' union of needs, steps
//! it to the drained-volume target, and writes the tables and a manifest.
//!
//! Output goes to a temporary sibling directory renamed into place only when complete, so a
//! failed run never leaves a partial result where a complete one is expected, and never
//! replaces an earlier result.

use crate::error::{Error, Result};
use crate::model::{Model, Needs, Request, StopReason, View, WorkCounters};
use crate::probe::{Probe, Table};
use crate::rng;
use crate::scene::{ModelConfig, Scene};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    /// Work counters at the end.
    pub work: WorkCounters,
    /// Wall-clock seconds of setup.
    pub setup_seconds: f64,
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

/// A progress bar for one model's run, or a hidden one.
pub fn progress_bar(scene: &Scene, label: &str, visible: bool) -> ProgressBar {
    let bar = if visible {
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
    bar
}

/// Runs model `index` of `scene` as replica `replica` of `seed`, observed by `probes`, and
/// returns its run and the model in its final state (for observables read at the end).
pub fn run_job(
    scene: &Scene,
    index: usize,
    replica: usize,
    seed: u64,
    mut probes: Vec<Box<dyn Probe>>,
    bar: &ProgressBar,
) -> Result<(ModelRun, Box<dyn Model>)> {
    let cpu = cpu_time::ThreadTime::now();
    let mut model = build_model(&scene.models[index]);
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
        if observing {
            let view = model.view();
            for (k, p) in probes.iter_mut().enumerate() {
                p.observe(&probe_view(&view, offsets[k], counts[k], &mut scratch));
            }
        }
        bar.set_position(info.drained as u64);
        if let Some(reason) = info.stop {
            break reason;
        }
        if info.drained >= scene.drained || scene.max_steps.is_some_and(|m| steps >= m) {
            break StopReason::Target;
        }
    };
    bar.finish_and_clear();
    model.finish();
    let view = model.view();
    let tables = probes
        .iter_mut()
        .enumerate()
        .map(|(k, p)| p.finish(&probe_view(&view, offsets[k], counts[k], &mut scratch)))
        .collect();
    let run = ModelRun {
        name: model.name().to_string(),
        kind: model.kind().to_string(),
        description: model.describe(),
        tables,
        work: model.work(),
        setup_seconds,
        run_seconds: started.elapsed().as_secs_f64(),
        cpu_seconds: cpu.elapsed().as_secs_f64(),
        drained: view.drained,
        stop,
    };
    Ok((run, model))
}

/// Runs model `index` of `scene` with `seed` and the scene's probes; `progress` shows a bar.
pub fn run_model(scene: &Scene, index: usize, seed: u64, progress: bool) -> Result<ModelRun> {
    let name = scene.models[index].name().to_string();
    let bar = progress_bar(scene, &name, progress);
    Ok(run_job(scene, index, 0, seed, scene.probes(), &bar)?.0)
}

/// Runs every model of `scene`.
pub fn run_scene(scene: &Scene, seed: u64, progress: bool) -> Result<Vec<ModelRun>> {
    (0..scene.models.len())
        .map(|k| run_model(scene, k, seed, progress))
        .collect()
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

/// Writes `table` as CSV, header row first.
pub fn write_csv(path: &Path, table: &Table) -> Result<()> {
    let mut w = csv::Writer::from_path(path).map_err(|e| Error::io(path, e.into()))?;
    let io = |e: csv::Error| Error::io(path, e.into());
    w.write_record(&table.header).map_err(io)?;
    for row in &table.rows {
        w.write_record(row).map_err(io)?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}

/// The manifest: program version, seed, the scene as run, timings and work counters.
pub fn manifest(scene: &Scene, seed: u64, runs: &[ModelRun], files: &[String]) -> String {
    let mut doc = toml::Table::new();
    doc.insert(
        "program".into(),
        format!("siloflow {}", env!("CARGO_PKG_VERSION")).into(),
    );
    doc.insert("scene_name".into(), scene.name.clone().into());
    doc.insert("seed".into(), toml::Value::Integer(seed as i64));
    doc.insert(
        "files".into(),
        toml::Value::Array(files.iter().map(|f| f.clone().into()).collect()),
    );
    let models = runs
        .iter()
        .map(|r| {
            let mut m = toml::Table::new();
            m.insert("name".into(), r.name.clone().into());
            m.insert("kind".into(), r.kind.clone().into());
            m.insert("setup".into(), r.description.clone().into());
            m.insert("setup_wall_seconds".into(), r.setup_seconds.into());
            m.insert("run_wall_seconds".into(), r.run_seconds.into());
            m.insert("cpu_seconds".into(), r.cpu_seconds.into());
            m.insert("drained".into(), r.drained.into());
            m.insert("stop".into(), format!("{:?}", r.stop).into());
            let mut work = toml::Table::new();
            for (name, value) in r.work.entries() {
                work.insert(name.into(), toml::Value::Integer(value as i64));
            }
            m.insert("work".into(), work.into());
            toml::Value::Table(m)
        })
        .collect();
    doc.insert("model".into(), toml::Value::Array(models));
    doc.insert("scene".into(), scene.text.clone().into());
    toml::to_string(&doc).expect("a table of plain values serialises")
}

/// Writes the run's tables and manifest to `base/<scene name>/`, atomically.
pub fn write_outputs(scene: &Scene, seed: u64, runs: &[ModelRun], base: &Path) -> Result<PathBuf> {
    write_directory(scene, base, |dir| {
        let mut files = Vec::new();
        for table in merged_tables(runs) {
            let file = format!("{}.csv", table.name);
            write_csv(&dir.join(&file), &table)?;
            files.push(file);
        }
        let path = dir.join("manifest.toml");
        std::fs::write(&path, manifest(scene, seed, runs, &files)).map_err(|e| Error::io(&path, e))
    })
}

/// Creates `base/<scene name>/` atomically: `fill` writes into a temporary sibling directory,
/// which replaces any earlier result only once `fill` has succeeded.
pub fn write_directory(
    scene: &Scene,
    base: &Path,
    fill: impl FnOnce(&Path) -> Result<()>,
) -> Result<PathBuf> {
    let final_dir = base.join(&scene.name);
    let partial = base.join(format!(".{}.partial-{}", scene.name, std::process::id()));
    let result = (|| {
        std::fs::create_dir_all(&partial).map_err(|e| Error::io(&partial, e))?;
        fill(&partial)?;
        let old = base.join(format!(".{}.old-{}", scene.name, std::process::id()));
        if final_dir.exists() {
            std::fs::rename(&final_dir, &old).map_err(|e| Error::io(&final_dir, e))?;
        }
        std::fs::rename(&partial, &final_dir).map_err(|e| Error::io(&final_dir, e))?;
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
        }
        Ok(final_dir.clone())
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&partial);
    }
    result
}

/// Whether any probe of the scene needs `needs`.
pub fn scene_needs(scene: &Scene) -> Needs {
    union_request(&scene.probes()).0.needs
}
