//! Staging entries that carry their owner, and a lock per result.
//!
//! Every hidden entry siloflow makes beside a result is a folder named
//! `.<target>.<role>-<host>-<pid>-<token>` (`role` is `partial` for a result being written,
//! `old` for an earlier result moved aside while the new one is renamed in; `token` is 16
//! random hex digits, fresh for each entry) holding a marker file [`MARKER`] that names the
//! process which made it: host name, boot id, PID namespace, pid, the process's start time
//! (field 22 of `/proc/<pid>/stat`, so a pid reused by another process is not taken for the
//! owner) and the token. A later run removes such an entry (or, for an `old` one whose result
//! is missing, puts it back) only when the marker is valid, matches the entry's name, was
//! written on this host in this boot and this PID namespace, and its process is provably gone:
//! no such pid, or one with another start time. An entry without a marker (a user's own
//! `.X.partial-1`, or one left by a siloflow before markers), with a marker of another host,
//! another boot or another PID namespace (a container, a cluster node sharing the file
//! system), or of a live process is never touched: losing a user's file is worse than leaving
//! a hidden folder behind.
//!
//! A result is also locked while a process works towards it: `.<target>.lock` beside it, held
//! with an exclusive `flock` (std's `File::try_lock`) and removed when released, so a second
//! run into the same result refuses in one line instead of interleaving with the first.

use crate::error::{Error, InvalidField, Result};
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// The marker file inside every staging entry.
pub const MARKER: &str = ".siloflow-owner";

/// The first line of a marker (its format version).
const MARKER_HEAD: &str = "siloflow staging marker 1";

/// Markers are a few hundred bytes; a larger file is not one of ours and is not read whole.
const MARKER_MAX: u64 = 4096;

/// The process that made a staging entry or holds a lock.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Owner {
    /// The host name (`/proc/sys/kernel/hostname`), empty where it cannot be read.
    pub host: String,
    /// The kernel's boot id (`/proc/sys/kernel/random/boot_id`): a pid means nothing across
    /// a reboot or on another machine of the same name.
    pub boot: String,
    /// The PID namespace (`readlink /proc/self/ns/pid`): a pid means nothing in another one.
    pub pid_namespace: String,
    /// The process id, in that namespace.
    pub pid: u32,
    /// The process's start time, clock ticks after boot (field 22 of `/proc/<pid>/stat`).
    pub start: u64,
}

/// What a staging entry is: a result being written, or an earlier one moved aside.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// `.<target>.partial-...`: the new result, renamed into place when complete.
    Partial,
    /// `.<target>.old-...`: the earlier result, removed once the new one is in place.
    Old,
}

impl Role {
    fn word(self) -> &'static str {
        match self {
            Role::Partial => "partial",
            Role::Old => "old",
        }
    }
}

/// A marker read back: who, for which result and role, with which token.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Marker {
    owner: Owner,
    role: String,
    target: String,
    token: String,
}

/// A file of `/proc` as trimmed text, empty when unreadable.
fn proc_text(path: &str) -> String {
    std::fs::read_to_string(path)
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// The start time (field 22 of `/proc/<pid>/stat`) of process `pid`, or none if there is no
/// such process. The command name (field 2) may hold spaces and parentheses, so the fields
/// are counted after its last `)`.
pub fn start_time(pid: &str) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after = &stat[stat.rfind(')')? + 1..];
    // After the name come field 3 (state) onwards: field 22 is the 20th of them.
    after.split_whitespace().nth(19)?.parse().ok()
}

impl Owner {
    /// This process (read once).
    pub fn this_process() -> &'static Owner {
        static OWNER: OnceLock<Owner> = OnceLock::new();
        OWNER.get_or_init(|| Owner {
            host: proc_text("/proc/sys/kernel/hostname"),
            boot: proc_text("/proc/sys/kernel/random/boot_id"),
            pid_namespace: std::fs::read_link("/proc/self/ns/pid")
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            pid: std::process::id(),
            start: start_time("self").unwrap_or(0),
        })
    }

    /// Whether this owner is provably gone, as seen from `here` (this process): written on
    /// the same host, boot and PID namespace (all known), and its pid is absent or now
    /// another process (another start time). Anything else, including a marker from another
    /// machine or container, counts as alive.
    fn provably_gone(&self, here: &Owner) -> bool {
        let known =
            !here.host.is_empty() && !here.boot.is_empty() && !here.pid_namespace.is_empty();
        if !known
            || self.host != here.host
            || self.boot != here.boot
            || self.pid_namespace != here.pid_namespace
        {
            return false;
        }
        if self.pid == here.pid {
            return self.start != here.start;
        }
        match start_time(&self.pid.to_string()) {
            // Absent is proof only where other users' processes are visible (no `hidepid`):
            // pid 1, the namespace's init, always exists.
            None => start_time("1").is_some(),
            Some(start) => start != self.start,
        }
    }

    /// The host name as it may appear in a file name: ASCII letters, digits, `.`, `_` and
    /// `-` kept, anything else `_`, at most 64 characters.
    fn host_in_name(&self) -> String {
        let host: String = self
            .host
            .chars()
            .take(64)
            .map(|c| {
                if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        if host.is_empty() { "host".into() } else { host }
    }
}

impl Marker {
    fn text(&self) -> String {
        let o = &self.owner;
        format!(
            "{MARKER_HEAD}\nrole = {}\ntarget = {}\nhost = {}\nboot = {}\npid_namespace = {}\npid = {}\nstart = {}\ntoken = {}\n",
            self.role, self.target, o.host, o.boot, o.pid_namespace, o.pid, o.start, self.token
        )
    }

    /// Reads a marker's text: every key exactly once, nothing else.
    fn parse(text: &str) -> Option<Marker> {
        let mut lines = text.lines();
        if lines.next()? != MARKER_HEAD {
            return None;
        }
        let mut fields = std::collections::BTreeMap::new();
        for line in lines {
            let (key, value) = line.split_once(" = ")?;
            if fields.insert(key, value).is_some() {
                return None;
            }
        }
        let keys = [
            "role",
            "target",
            "host",
            "boot",
            "pid_namespace",
            "pid",
            "start",
            "token",
        ];
        if fields.len() != keys.len() {
            return None;
        }
        let token = fields.get("token")?.to_string();
        if token.len() != 16 || !token.chars().all(|c| c.is_ascii_hexdigit()) {
            return None;
        }
        Some(Marker {
            owner: Owner {
                host: fields.get("host")?.to_string(),
                boot: fields.get("boot")?.to_string(),
                pid_namespace: fields.get("pid_namespace")?.to_string(),
                pid: fields.get("pid")?.parse().ok()?,
                start: fields.get("start")?.parse().ok()?,
            },
            role: fields.get("role")?.to_string(),
            target: fields.get("target")?.to_string(),
            token,
        })
    }

    /// The entry name this marker belongs in.
    fn entry_name(&self) -> String {
        format!(
            ".{}.{}-{}-{}-{}",
            self.target,
            self.role,
            self.owner.host_in_name(),
            self.owner.pid,
            self.token
        )
    }
}

/// Reads the marker of entry `dir`: none unless `dir` is a real folder (not a link) holding
/// a regular marker file of a sane size that parses.
fn read_marker(dir: &Path) -> Option<Marker> {
    if !std::fs::symlink_metadata(dir).ok()?.is_dir() {
        return None;
    }
    let path = dir.join(MARKER);
    let meta = std::fs::symlink_metadata(&path).ok()?;
    if !meta.is_file() || meta.len() > MARKER_MAX {
        return None;
    }
    let mut text = String::new();
    File::open(&path)
        .ok()?
        .take(MARKER_MAX)
        .read_to_string(&mut text)
        .ok()?;
    Marker::parse(&text)
}

/// Creates the staging entry `parent/.<target>.<role>-<host>-<pid>-<token>/` with its
/// marker and returns its path. The folder is made first and the marker written into it, so
/// a process killed in between leaves an unmarked empty folder (never removed by others:
/// litter, not loss).
pub fn create_entry(parent: &Path, target: &str, role: Role) -> Result<PathBuf> {
    let marker = Marker {
        owner: Owner::this_process().clone(),
        role: role.word().into(),
        target: target.into(),
        token: format!("{:016x}", rand::random::<u64>()),
    };
    let dir = parent.join(marker.entry_name());
    std::fs::create_dir(&dir).map_err(|e| Error::io(&dir, e))?;
    let path = dir.join(MARKER);
    std::fs::write(&path, marker.text()).map_err(|e| Error::io(&path, e))?;
    Ok(dir)
}

/// Removes a staging entry this process made or may remove: its contents first and its
/// marker last, so an entry interrupted half-way still carries its owner.
pub fn remove_entry(dir: &Path) {
    if let Ok(entries) = std::fs::read_dir(dir) {
        for entry in entries.flatten() {
            if entry.file_name() == MARKER {
                continue;
            }
            let path = entry.path();
            match entry.file_type() {
                Ok(t) if t.is_dir() => {
                    let _ = std::fs::remove_dir_all(&path);
                }
                _ => {
                    let _ = std::fs::remove_file(&path);
                }
            }
        }
    }
    let _ = std::fs::remove_file(dir.join(MARKER));
    let _ = std::fs::remove_dir(dir);
}

/// Clears what provably dead processes of this host left in `dir` (see the module's rules):
/// their `partial` entries are removed; an `old` entry's earlier result goes back to its
/// place if nothing replaced it (the process died between its two renames), and the entry
/// is removed. Everything else in `dir` is left as it is.
pub fn clear_stale(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let here = Owner::this_process();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        if !name.starts_with('.') || !(name.contains(".partial-") || name.contains(".old-")) {
            continue;
        }
        let path = entry.path();
        let Some(marker) = read_marker(&path) else {
            continue;
        };
        if marker.entry_name() != name
            || marker.target.is_empty()
            || marker.target.contains(['/', '\\'])
            || marker.target.starts_with('.')
            || !marker.owner.provably_gone(here)
        {
            continue;
        }
        match marker.role.as_str() {
            "partial" => remove_entry(&path),
            "old" => {
                let inside = path.join(&marker.target);
                let original = dir.join(&marker.target);
                if std::fs::symlink_metadata(&inside).is_ok()
                    && std::fs::symlink_metadata(&original).is_err()
                {
                    let _ = std::fs::rename(&inside, &original);
                }
                remove_entry(&path);
            }
            _ => {}
        }
    }
}

/// A lock held by this process: the lock file, the folders made to hold it (removed again
/// when empty), and whether [`release_all_for_exit`] already let it go.
struct Held {
    path: PathBuf,
    created: Vec<PathBuf>,
    file: Option<File>,
}

/// The locks this process holds, by lock file.
static LOCKS: Mutex<Vec<Held>> = Mutex::new(Vec::new());

/// A lock on one result (`dir/<target>`), released (its file removed) when dropped.
#[must_use = "the lock is released when dropped"]
pub struct OutputLock {
    /// The lock file, or none when this process already held it (an inner, no-op guard).
    path: Option<PathBuf>,
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        let Some(path) = self.path.take() else { return };
        let mut locks = LOCKS.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(k) = locks.iter().position(|h| h.path == path) {
            let held = locks.remove(k);
            release(held);
        }
    }
}

/// Lets a lock go: its file is removed while still locked (so nobody locks a file about to
/// vanish unnoticed: see [`lock`]), then the folders made for it, if empty, deepest first.
fn release(mut held: Held) {
    if held.file.take().is_some() {
        let _ = std::fs::remove_file(&held.path);
    }
    for dir in held.created.iter().rev() {
        if std::fs::remove_dir(dir).is_err() {
            break;
        }
    }
}

/// Releases every lock of this process, for a signal handler about to exit (no destructor
/// runs then): lock files removed, folders made for them removed if empty.
pub fn release_all_for_exit() {
    let mut locks = LOCKS.lock().unwrap_or_else(|e| e.into_inner());
    for held in locks.drain(..) {
        release(held);
    }
    // Held until exit: no lock is taken after this.
    std::mem::forget(locks);
}

/// The folders `dir` needs made, outermost first (none if it exists).
fn missing_ancestors(dir: &Path) -> Vec<PathBuf> {
    let mut missing = Vec::new();
    let mut at = Some(dir);
    while let Some(d) = at {
        if d.as_os_str().is_empty() || std::fs::symlink_metadata(d).is_ok() {
            break;
        }
        missing.push(d.to_path_buf());
        at = d.parent();
    }
    missing.reverse();
    missing
}

/// Locks the result `dir/<target>` for this process (creating `dir` if need be): an
/// exclusive lock on `dir/.<target>.lock`. Another process holding it is refused in one
/// line naming the result and, where the lock file says, its holder. If this process already
/// holds it the guard returned does nothing.
pub fn lock(dir: &Path, target: &str) -> Result<OutputLock> {
    let path = dir.join(format!(".{target}.lock"));
    let mut locks = LOCKS.lock().unwrap_or_else(|e| e.into_inner());
    if locks.iter().any(|h| h.path == path) {
        return Ok(OutputLock { path: None });
    }
    let created = missing_ancestors(dir);
    let result = dir.join(target);
    // A few tries: the holder removes its lock file (and maybe an empty folder) on release,
    // which can happen between our open and our lock.
    for _ in 0..20 {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let file = match OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
        {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(Error::io(&path, e)),
        };
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(busy(&result, &path));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(Error::io(&path, e)),
        }
        // Locked, but is it still the file at `path`? The holder may have removed it.
        if !same_file(&file, &path) {
            continue;
        }
        let mut file = file;
        // A file of that name that is not a lock of ours (empty, or one a killed run left)
        // is the user's: neither overwritten nor removed.
        let mut text = String::new();
        let readable = (&file)
            .take(MARKER_MAX + 1)
            .read_to_string(&mut text)
            .is_ok();
        let ours = Marker::parse(&text).is_some_and(|m| m.role == "lock");
        if !(readable && (text.is_empty() || ours)) {
            drop(file);
            return Err(Error::Invalid(InvalidField::new(
                path.display().to_string(),
                "is not a siloflow lock file, and siloflow locks the result with a file of that name: move it away",
            )));
        }
        let text = Marker {
            owner: Owner::this_process().clone(),
            role: "lock".into(),
            target: target.into(),
            token: format!("{:016x}", rand::random::<u64>()),
        }
        .text();
        file.set_len(0).map_err(|e| Error::io(&path, e))?;
        std::io::Seek::rewind(&mut file).map_err(|e| Error::io(&path, e))?;
        file.write_all(text.as_bytes())
            .map_err(|e| Error::io(&path, e))?;
        locks.push(Held {
            path: path.clone(),
            created,
            file: Some(file),
        });
        return Ok(OutputLock { path: Some(path) });
    }
    Err(busy(&result, &path))
}

/// Whether the open `file` is the file now at `path` (same device and inode).
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// The refusal of a result another process is writing: one line, its holder named when the
/// lock file says who.
fn busy(result: &Path, lock: &Path) -> Error {
    let mut text = String::new();
    if let Ok(f) = File::open(lock) {
        let _ = f.take(MARKER_MAX).read_to_string(&mut text);
    }
    let holder = Marker::parse(&text).map_or(String::new(), |m| {
        let host: String = m.owner.host.chars().take(64).collect();
        format!(" (pid {} on host {host})", m.owner.pid)
    });
    Error::Invalid(InvalidField::new(
        result.display().to_string(),
        format!(
            "another siloflow{holder} is writing this result: wait for it to finish, or give another --out"
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_marker_reads_back_and_anything_else_is_no_marker() {
        let m = Marker {
            owner: Owner {
                host: "node 7".into(),
                boot: "b".into(),
                pid_namespace: "pid:[1]".into(),
                pid: 42,
                start: 99,
            },
            role: "partial".into(),
            target: "run".into(),
            token: "0123456789abcdef".into(),
        };
        assert_eq!(Marker::parse(&m.text()), Some(m.clone()));
        assert_eq!(m.entry_name(), ".run.partial-node_7-42-0123456789abcdef");
        for bad in [
            String::new(),
            m.text().replace("token = 0123456789abcdef", "token = xyz"),
            m.text().replace("pid = 42", "pid = -1"),
            m.text() + "pid = 43\n",
            m.text()
                .replacen(MARKER_HEAD, "siloflow staging marker 2", 1),
        ] {
            assert_eq!(Marker::parse(&bad), None, "{bad}");
        }
    }

    #[test]
    fn this_process_is_alive_and_another_start_time_is_not() {
        let here = Owner::this_process();
        assert!(here.start > 0, "{here:?}");
        let mut other = here.clone();
        assert!(!other.provably_gone(here));
        other.start += 1;
        assert!(other.provably_gone(here));
        other.host = "elsewhere".into();
        assert!(!other.provably_gone(here));
    }
}
