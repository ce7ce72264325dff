//! The run's files: CSV tables and the manifest, written into a hidden staging folder that is
//! renamed into place only when complete; staging folders of this process are removed on a
//! signal ([`remove_staging`]) and those of dead processes by the next run.

use super::{ModelRun, merged_tables};
use crate::error::{Error, Result};
use crate::probe::Table;
use crate::scene::Scene;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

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
