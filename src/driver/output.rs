//! The run's files: CSV tables and the manifest, written into a hidden staging entry that is
//! renamed into place only when complete; staging entries of this process are removed on a
//! signal ([`remove_staging`]) and those of provably dead processes of this host by the next
//! run ([`staging`] says which entries count as siloflow's and when their owner is gone).

use super::staging::{self, OutputLock, Role};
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
            m.insert(
                "warm_up_steps".into(),
                toml::Value::Integer(r.warm_up.0 as i64),
            );
            m.insert("warm_up_drained".into(), r.warm_up.1.into());
            m.insert("warm_up_wall_seconds".into(), r.warm_up_seconds.into());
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

/// Staging entries of this process, removed by [`remove_staging`] when it is interrupted.
static STAGING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Removes the staging entries this process is writing and lets its locks go, for a signal
/// handler about to exit. It waits for a rename into place that has begun, so a result is
/// either whole or absent.
pub fn remove_staging() {
    let staging = STAGING.lock().unwrap_or_else(|e| e.into_inner());
    for dir in staging.iter() {
        // The writer may still be adding files: a few tries empty the folder for good.
        for _ in 0..10 {
            staging::remove_entry(dir);
            if std::fs::symlink_metadata(dir).is_err() {
                break;
            }
        }
    }
    staging::release_all_for_exit();
    // The lock is held until the process exits, so no rename starts after this.
    std::mem::forget(staging);
}

/// Locks the result `base/<scene name>/<sub>/` for this process until the guard is dropped
/// (see [`staging::lock`]): a second siloflow writing the same result is refused in one line
/// before it does any work. Take it once the scene is validated and before the work starts.
pub fn lock_output(scene: &Scene, base: &Path, sub: &str) -> Result<OutputLock> {
    staging::lock(&base.join(&scene.name), sub)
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

/// Clears what provably dead processes of this host left in `dir` (see [`staging`]);
/// nothing without a valid marker is touched.
pub fn clear_stale(dir: &Path) {
    staging::clear_stale(dir);
}

/// Registers `dir` for [`remove_staging`] (or, with `keep` false, forgets it).
fn register(dir: &Path, keep: bool) {
    let mut staging = STAGING.lock().unwrap_or_else(|e| e.into_inner());
    staging.retain(|p| p != dir);
    if keep {
        staging.push(dir.to_path_buf());
    }
}

/// Creates `base/<scene name>/<sub>/` atomically: `fill` writes into `<sub>/` inside a
/// hidden staging entry (see [`staging`]), which replaces any earlier result only once `fill`
/// has succeeded; the earlier result is moved aside into an entry of its own first and put
/// back if the last rename fails. The result is locked meanwhile (unless this process holds
/// the lock already) and stale entries of dead processes cleared first; errors name the
/// result's folder, not the staging one.
pub fn write_directory(
    scene: &Scene,
    base: &Path,
    sub: &str,
    fill: impl FnOnce(&Path) -> Result<()>,
) -> Result<PathBuf> {
    let parent = base.join(&scene.name);
    let final_dir = parent.join(sub);
    let named = |e: Error| match e {
        Error::Io { source, .. } => Error::io(&final_dir, source),
        other => other,
    };
    let _lock = staging::lock(&parent, sub)?;
    clear_stale(&parent);
    let entry = staging::create_entry(&parent, sub, Role::Partial).map_err(named)?;
    register(&entry, true);
    let result = (|| {
        let inner = entry.join(sub);
        std::fs::create_dir(&inner).map_err(|e| Error::io(&inner, e))?;
        fill(&inner)?;
        // Under the lock: an interrupt waits for both renames, so the result is whole.
        let staging = STAGING.lock().unwrap_or_else(|e| e.into_inner());
        // Something else removed from the staging entry (its marker gone) means the result
        // cannot be trusted whole: it replaces nothing.
        if !entry.join(staging::MARKER).is_file() {
            return Err(Error::io(
                &final_dir,
                std::io::Error::other(
                    "its staging folder was changed by another process while being written; the earlier result is untouched",
                ),
            ));
        }
        let aside = if std::fs::symlink_metadata(&final_dir).is_ok() {
            let aside = staging::create_entry(&parent, sub, Role::Old)?;
            std::fs::rename(&final_dir, aside.join(sub)).map_err(|e| Error::io(&final_dir, e))?;
            Some(aside)
        } else {
            None
        };
        if let Err(e) = std::fs::rename(&inner, &final_dir) {
            // Never lose the earlier result to a failed rename: put it back.
            if let Some(aside) = &aside {
                let _ = std::fs::rename(aside.join(sub), &final_dir);
                staging::remove_entry(aside);
            }
            return Err(Error::io(&final_dir, e));
        }
        drop(staging);
        if let Some(aside) = aside {
            staging::remove_entry(&aside);
        }
        Ok(final_dir.clone())
    })()
    .map_err(named);
    staging::remove_entry(&entry);
    register(&entry, false);
    result
}

/// Writes `bytes` to `dir/name` atomically: staged in a hidden entry of `dir` (a folder with
/// its marker, see [`staging`]) as `name` and renamed over any earlier `dir/name` only once
/// written and synced. Only that one file changes.
pub fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf> {
    let target = dir.join(name);
    let _lock = staging::lock(dir, name)?;
    clear_stale(dir);
    let entry = staging::create_entry(dir, name, Role::Partial)?;
    register(&entry, true);
    let result = (|| {
        let staged = entry.join(name);
        let mut file = std::fs::File::create(&staged).map_err(|e| Error::io(&target, e))?;
        std::io::Write::write_all(&mut file, bytes).map_err(|e| Error::io(&target, e))?;
        file.sync_all().map_err(|e| Error::io(&target, e))?;
        // Under the lock: an interrupt waits for the rename, so the file is whole or absent.
        let _staging = STAGING.lock().unwrap_or_else(|e| e.into_inner());
        std::fs::rename(&staged, &target).map_err(|e| Error::io(&target, e))?;
        Ok(target.clone())
    })();
    staging::remove_entry(&entry);
    register(&entry, false);
    result
}
