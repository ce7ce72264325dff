//! Runs a scene: builds each model on the scene's silo with the probes' union of needs, steps
//! it to the drained-volume target, and writes the tables and a manifest.
//!
//! Output goes to `DIR/<scene name>/run/` (`compare` writes `.../compare/`, so neither
//! replaces the other's), staged in a hidden sibling `.run.partial-<pid>` renamed into place
//! only when complete: a failed or interrupted run never leaves a partial result where a
//! complete one is expected, and never replaces an earlier result. Staging folders of
//! processes that no longer exist (killed outright) are cleared by the next run into the
//! same folder; those of an interrupted process it removes itself ([`remove_staging`]).

use crate::error::{Error, Result};
use crate::model::{Model, Needs, Request, StopReason, View, WorkCounters};
use crate::probe::{Probe, Table};
use crate::rng;
use crate::scene::{ModelConfig, Scene};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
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
    /// The probes' files (particle snapshots): paths relative to the model's folder, bytes.
    pub files: Vec<(String, Vec<u8>)>,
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

/// Runs every model of `scene`.
pub fn run_scene(scene: &Scene, seed: u64, mode: impl Into<ProgressMode>) -> Result<Vec<ModelRun>> {
    let mode = mode.into();
    (0..scene.models.len())
        .map(|k| run_model(scene, k, seed, mode))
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

/// Writes the run's tables and manifest to `base/<scene name>/run/`, atomically.
pub fn write_outputs(scene: &Scene, seed: u64, runs: &[ModelRun], base: &Path) -> Result<PathBuf> {
    write_directory(scene, base, "run", |dir| {
        let mut files = Vec::new();
        for table in merged_tables(runs) {
            let file = format!("{}.csv", table.name);
            write_csv(&dir.join(&file), &table)?;
            files.push(file);
        }
        // Probe files go to the model's own folder, so models never share a file name.
        for run in runs {
            for (name, bytes) in &run.files {
                let file = format!("{}/{name}", run.name);
                let path = dir.join(&file);
                if let Some(parent) = path.parent() {
                    std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
                }
                std::fs::write(&path, bytes).map_err(|e| Error::io(&path, e))?;
                files.push(file);
            }
        }
        let path = dir.join("manifest.toml");
        std::fs::write(&path, manifest(scene, seed, runs, &files)).map_err(|e| Error::io(&path, e))
    })
}

/// Staging folders of this process, removed by [`remove_staging`] when it is interrupted.
static STAGING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Removes the staging folders this process is writing, for a signal handler about to exit.
/// It waits for a rename into place that has begun, so a result is either whole or absent.
pub fn remove_staging() {
    let staging = STAGING.lock().unwrap_or_else(|e| e.into_inner());
    for dir in staging.iter() {
        // The writer may still be adding files: a few tries empty the folder for good.
        for _ in 0..10 {
            if std::fs::remove_dir_all(dir).is_ok() || !dir.exists() {
                break;
            }
        }
    }
    // The lock is held until the process exits, so no rename starts after this.
    std::mem::forget(staging);
}

/// Where a run of `scene` writes: `base/<scene name>/<sub>/` (`sub` is `run` or `compare`).
pub fn output_dir(scene: &Scene, base: &Path, sub: &str) -> PathBuf {
    base.join(&scene.name).join(sub)
}

/// Checks, before any work starts, that `base/<scene name>/` can be created and written:
/// its nearest existing ancestor must be a folder this process can create files in. The
/// error names `base` as the user gave it.
pub fn check_writable(scene: &Scene, base: &Path) -> Result<()> {
    let refuse = |problem: String| {
        Error::Invalid(crate::InvalidField::new(
            format!("--out {}", base.display()),
            problem,
        ))
    };
    let target = base.join(&scene.name);
    let mut existing = target.as_path();
    while !existing.exists() {
        match existing.parent() {
            Some(p) if !p.as_os_str().is_empty() => existing = p,
            _ => {
                existing = Path::new(".");
                break;
            }
        }
    }
    if !existing.is_dir() {
        return Err(refuse(format!(
            "{} is not a folder, so the results cannot be written there",
            existing.display()
        )));
    }
    let probe = existing.join(format!(".siloflow-write-check-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(refuse(format!(
            "cannot write in {}: {}",
            existing.display(),
            io_problem(&e)
        ))),
    }
}

/// An I/O error as a short phrase without the "(os error N)" tail.
fn io_problem(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        std::io::ErrorKind::ReadOnlyFilesystem => "read-only file system".into(),
        std::io::ErrorKind::StorageFull => "no space left".into(),
        _ => e.to_string(),
    }
}

/// Whether process `pid` still exists (read from `/proc`; where there is no `/proc`, every
/// process is taken to exist, so nothing is removed by mistake).
fn process_exists(pid: u32) -> bool {
    if !Path::new("/proc/self").exists() {
        return true;
    }
    Path::new("/proc").join(pid.to_string()).exists()
}

/// Clears what dead processes left in `dir`: staging folders `.<x>.partial-<pid>` are
/// removed; an earlier result moved aside as `.<x>.old-<pid>` goes back to `<x>` if nothing
/// replaced it (the process died between the two renames), else it is removed.
pub fn clear_stale(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix('.') else {
            continue;
        };
        for marker in [".partial-", ".old-"] {
            let Some((sub, pid)) = rest.rsplit_once(marker) else {
                continue;
            };
            let Ok(pid) = pid.parse::<u32>() else {
                continue;
            };
            if pid == std::process::id() || process_exists(pid) {
                continue;
            }
            let path = entry.path();
            let original = dir.join(sub);
            if marker == ".old-" && !original.exists() {
                let _ = std::fs::rename(&path, &original);
            } else {
                let _ = std::fs::remove_dir_all(&path);
            }
        }
    }
}

/// Creates `base/<scene name>/<sub>/` atomically: `fill` writes into a hidden staging sibling,
/// which replaces any earlier result only once `fill` has succeeded. Stale staging folders of
/// dead processes are cleared first; errors name the result's folder, not the staging one.
pub fn write_directory(
    scene: &Scene,
    base: &Path,
    sub: &str,
    fill: impl FnOnce(&Path) -> Result<()>,
) -> Result<PathBuf> {
    let parent = base.join(&scene.name);
    let final_dir = parent.join(sub);
    let pid = std::process::id();
    let partial = parent.join(format!(".{sub}.partial-{pid}"));
    let old = parent.join(format!(".{sub}.old-{pid}"));
    let named = |e: Error| match e {
        Error::Io { source, .. } => Error::io(&final_dir, source),
        other => other,
    };
    // The layout before results had subfolders staged beside the scene's folder.
    clear_stale(base);
    std::fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
    clear_stale(&parent);
    STAGING
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(partial.clone());
    let result = (|| {
        std::fs::create_dir_all(&partial).map_err(|e| Error::io(&partial, e))?;
        fill(&partial)?;
        // Under the lock: an interrupt waits for both renames, so the result is whole.
        let mut staging = STAGING.lock().unwrap_or_else(|e| e.into_inner());
        if final_dir.exists() {
            std::fs::rename(&final_dir, &old).map_err(|e| Error::io(&final_dir, e))?;
        }
        std::fs::rename(&partial, &final_dir).map_err(|e| Error::io(&final_dir, e))?;
        staging.retain(|p| p != &partial);
        drop(staging);
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
        }
        Ok(final_dir.clone())
    })()
    .map_err(named);
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&partial);
        STAGING
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|p| p != &partial);
        // Leave no empty scene folder behind a first run that failed.
        let _ = std::fs::remove_dir(&parent);
    }
    result
}

/// Writes `bytes` to `dir/name` atomically: staged as `dir/.name.partial-<pid>/name` (a
/// folder, so the signal handler and [`clear_stale`] treat it like any staging) and renamed
/// over any earlier `dir/name` only once written and synced. Only that one file changes.
pub fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf> {
    let target = dir.join(name);
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    clear_stale(dir);
    let partial = dir.join(format!(".{name}.partial-{}", std::process::id()));
    STAGING
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(partial.clone());
    let result = (|| {
        std::fs::create_dir_all(&partial).map_err(|e| Error::io(&partial, e))?;
        let staged = partial.join(name);
        let mut file = std::fs::File::create(&staged).map_err(|e| Error::io(&target, e))?;
        std::io::Write::write_all(&mut file, bytes).map_err(|e| Error::io(&target, e))?;
        file.sync_all().map_err(|e| Error::io(&target, e))?;
        // Under the lock: an interrupt waits for the rename, so the file is whole or absent.
        let mut staging = STAGING.lock().unwrap_or_else(|e| e.into_inner());
        std::fs::rename(&staged, &target).map_err(|e| Error::io(&target, e))?;
        staging.retain(|p| p != &partial);
        Ok(target.clone())
    })();
    let _ = std::fs::remove_dir_all(&partial);
    STAGING
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .retain(|p| p != &partial);
    result
}

/// Whether any probe of the scene needs `needs`.
pub fn scene_needs(scene: &Scene) -> Needs {
    union_request(&scene.probes()).0.needs
}
