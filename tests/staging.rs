//! Staging that owns only what it made, through the binary: a user's own hidden entries
//! named like siloflow's survive a run; entries marked by a live process, by another host or
//! by another PID namespace survive (a second siloflow in its own PID namespace, as in a
//! container or on a cluster node, is run for real with `unshare` where it can be); marked
//! entries of provably dead processes of this host are cleared and an earlier result they had
//! moved aside is put back; two runs into one result refuse rather than interleave; SIGHUP
//! stops a run as SIGTERM does; a closed standard output ends a run quietly.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn siloflow() -> Command {
    Command::new(env!("CARGO_BIN_EXE_siloflow"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("siloflow-staging-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A quick scene named `s` (the CKM slot case: well under a second).
fn quick_scene(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/good/ckm-slot-2d.toml"),
    )
    .unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, format!("name = \"s\"\n{text}")).unwrap();
    scene
}

/// A scene that runs for many seconds: a steady void model and ten million particle volumes.
fn long_scene(dir: &Path) -> PathBuf {
    let scene = dir.join("long.toml");
    std::fs::write(
        &scene,
        "version = 1\nseed = 1\nname = \"s\"\n[silo]\nwidth = 60.0\nheight = 100.0\norifice = { type = \"slot\", width = 6.0 }\n[[model]]\ntype = \"void\"\nlattice = \"triangular\"\n[[probe]]\ntype = \"velocity_profile\"\nheights = [20.0]\n[run]\ndrained = 1e7\n",
    )
    .unwrap();
    scene
}

/// `siloflow run SCENE --out OUT --quiet`, not yet started.
fn run_command(scene: &Path, out: &Path) -> Command {
    let mut c = siloflow();
    c.arg("run").arg(scene).arg("--out").arg(out).arg("--quiet");
    c
}

fn run(scene: &Path, out: &Path) -> (Option<i32>, String, String) {
    let o = run_command(scene, out).output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// A process id that existed a moment ago and no longer does.
fn dead_pid() -> u32 {
    let mut gone = Command::new("true").spawn().unwrap();
    let pid = gone.id();
    gone.wait().unwrap();
    pid
}

fn proc_text(path: &str) -> String {
    std::fs::read_to_string(path)
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// Field 22 of `/proc/<pid>/stat`: the start time.
fn start_time(pid: &str) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let after = &stat[stat.rfind(')').unwrap() + 1..];
    after.split_whitespace().nth(19).unwrap().parse().unwrap()
}

/// Who a marker names.
struct Who {
    host: String,
    boot: String,
    namespace: String,
    pid: u32,
    start: u64,
}

/// This test process, as a marker would name it.
fn me() -> Who {
    Who {
        host: proc_text("/proc/sys/kernel/hostname"),
        boot: proc_text("/proc/sys/kernel/random/boot_id"),
        namespace: std::fs::read_link("/proc/self/ns/pid")
            .unwrap()
            .display()
            .to_string(),
        pid: std::process::id(),
        start: start_time("self"),
    }
}

/// Makes the marked staging entry `dir/.<target>.<role>-<host>-<pid>-<token>/` as siloflow
/// does (README: "Output folders"), holding `inside` (a folder named `target` for an `old`
/// entry, a file otherwise); returns its path.
fn marked(dir: &Path, target: &str, role: &str, who: &Who, token: &str) -> PathBuf {
    let host: String = who
        .host
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    let entry = dir.join(format!(".{target}.{role}-{host}-{}-{token}", who.pid));
    std::fs::create_dir_all(&entry).unwrap();
    std::fs::write(
        entry.join(".siloflow-owner"),
        format!(
            "siloflow staging marker 1\nrole = {role}\ntarget = {target}\nhost = {}\nboot = {}\npid_namespace = {}\npid = {}\nstart = {}\ntoken = {token}\n",
            who.host, who.boot, who.namespace, who.pid, who.start
        ),
    )
    .unwrap();
    if role == "old" {
        std::fs::create_dir_all(entry.join(target)).unwrap();
        std::fs::write(entry.join(target).join("report.md"), "kept").unwrap();
    } else {
        std::fs::write(entry.join("profiles.csv"), "half").unwrap();
    }
    entry
}

/// The user's own folder `path`, holding one file that must survive.
fn users_own(path: &Path) {
    std::fs::create_dir_all(path).unwrap();
    std::fs::write(path.join("mine.txt"), "the user's").unwrap();
}

fn intact(path: &Path) -> bool {
    std::fs::read_to_string(path.join("mine.txt")).is_ok_and(|t| t == "the user's")
}

#[test]
fn a_users_own_hidden_entries_named_like_staging_survive_a_run() {
    let dir = scratch("users-own");
    let scene = quick_scene(&dir);
    let out = dir.join("out");
    let dead = dead_pid();
    // Named as the old siloflow named its staging, by a pid that is (1) or is not running.
    let own = [
        out.join(format!(".mine.partial-{dead}")),
        out.join(format!(".notes.old-{dead}")),
        out.join("s/.run.partial-1"),
        out.join(format!("s/.run.partial-{dead}")),
        out.join(format!("s/.compare.old-{dead}")),
        out.join(format!("s/.data.old-{dead}")),
    ];
    for p in &own {
        users_own(p);
    }
    let (code, _, stderr) = run(&scene, &out);
    assert_eq!(code, Some(0), "{stderr}");
    for p in &own {
        assert!(intact(p), "{} was removed or emptied", p.display());
    }
    // Nor renamed into place as if it were an earlier result.
    for p in ["notes", "s/compare", "s/data"] {
        assert!(!out.join(p).exists(), "{p} appeared");
    }
    assert!(out.join("s/run/profiles.csv").exists());
    // A file of the user's where the lock goes is neither overwritten nor removed.
    let lock = out.join("s/.run.lock");
    std::fs::write(&lock, "the user's").unwrap();
    let (code, _, stderr) = run(&scene, &out);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.trim_end().ends_with(
            "s/.run.lock: is not a siloflow lock file, and siloflow locks the result with a file of that name: move it away"
        ) && stderr.trim_end().lines().count() == 1,
        "{stderr}"
    );
    assert_eq!(std::fs::read_to_string(&lock).unwrap(), "the user's");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn marked_entries_of_dead_owners_here_go_and_of_live_or_foreign_owners_stay() {
    let dir = scratch("marked");
    let scene = quick_scene(&dir);
    let out = dir.join("out");
    let parent = out.join("s");
    std::fs::create_dir_all(&parent).unwrap();
    let here = me();
    let dead = Who {
        pid: dead_pid(),
        ..me()
    };
    // A live pid with another start time: the pid was reused, its owner is gone.
    let reused = Who {
        start: here.start + 1,
        ..me()
    };
    let other_host = Who {
        host: "another-node".into(),
        ..Who {
            pid: dead_pid(),
            ..me()
        }
    };
    let other_boot = Who {
        boot: "not-this-boot".into(),
        ..Who {
            pid: dead_pid(),
            ..me()
        }
    };
    let gone = [
        marked(&parent, "run", "partial", &dead, "00000000000000a1"),
        marked(&parent, "compare", "partial", &reused, "00000000000000a2"),
    ];
    let aside = marked(&parent, "compare", "old", &dead, "00000000000000a3");
    let kept = [
        marked(&parent, "run", "partial", &here, "00000000000000b1"),
        marked(&parent, "run", "partial", &other_host, "00000000000000b2"),
        marked(&parent, "run", "old", &other_boot, "00000000000000b3"),
    ];
    // A marker whose token does not match its folder's name is not siloflow's.
    let forged = parent.join(format!(".fit.partial-x-{}-00000000000000c1", dead.pid));
    std::fs::create_dir_all(&forged).unwrap();
    std::fs::copy(
        gone[0].join(".siloflow-owner"),
        forged.join(".siloflow-owner"),
    )
    .unwrap();
    let (code, _, stderr) = run(&scene, &out);
    assert_eq!(code, Some(0), "{stderr}");
    for g in &gone {
        assert!(!g.exists(), "{} left", g.display());
    }
    // The earlier result a dead process had moved aside is back in place.
    assert!(!aside.exists());
    assert_eq!(
        std::fs::read_to_string(parent.join("compare/report.md")).unwrap(),
        "kept"
    );
    for k in &kept {
        assert!(
            k.join(".siloflow-owner").exists(),
            "{} removed",
            k.display()
        );
    }
    assert!(forged.join(".siloflow-owner").exists());
    assert!(parent.join("run/profiles.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_siloflow_in_another_pid_namespace_leaves_a_live_runs_staging_alone() {
    let dir = scratch("namespace");
    let scene = quick_scene(&dir);
    let out = dir.join("out");
    let parent = out.join("s");
    std::fs::create_dir_all(&parent).unwrap();
    let usable = Command::new("unshare")
        .args(["--pid", "--fork", "--mount-proc", "true"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !usable {
        eprintln!(
            "skipped: `unshare --pid --fork --mount-proc` is not available here (needs root and util-linux)"
        );
        return;
    }
    // This test process stands for a live run outside the namespace: its staging as the old
    // siloflow named it, and as this one marks it; and a marked entry of a process that has
    // ended outside, which the namespaced run cannot see either way.
    let live_old_style = parent.join(format!(".run.partial-{}", std::process::id()));
    users_own(&live_old_style);
    let live = marked(&parent, "run", "partial", &me(), "00000000000000d1");
    let unseen = marked(
        &parent,
        "compare",
        "partial",
        &Who {
            pid: dead_pid(),
            ..me()
        },
        "00000000000000d2",
    );
    let o = Command::new("unshare")
        .args(["--pid", "--fork", "--mount-proc"])
        .arg(env!("CARGO_BIN_EXE_siloflow"))
        .arg("run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    assert!(parent.join("run/profiles.csv").exists());
    assert!(
        intact(&live_old_style),
        "the live run's staging was deleted from another PID namespace"
    );
    assert!(live.join("profiles.csv").exists(), "{}", live.display());
    assert!(unseen.join("profiles.csv").exists(), "{}", unseen.display());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Waits until `path` exists (at most `limit`).
fn wait_for(path: &Path, limit: Duration) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit {
        if path.exists() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

#[test]
fn a_second_run_into_the_same_result_is_refused_while_the_first_works() {
    let dir = scratch("lock");
    let scene = long_scene(&dir);
    let out = dir.join("out");
    let first = run_command(&scene, &out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lock = out.join("s/.run.lock");
    let locked = wait_for(&lock, Duration::from_secs(10));
    // The second run must refuse at once; on a build without the lock it would run for
    // minutes, so it is stopped after 20 s.
    let mut second = run_command(&scene, &out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while second.try_wait().unwrap().is_none() && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = second.kill();
    let second = second.wait_with_output().unwrap();
    let _ = Command::new("kill")
        .args(["-TERM", &first.id().to_string()])
        .status();
    let first = first.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(locked, "no lock file appeared");
    assert_eq!(second.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("s/run: another siloflow (pid ")
            && stderr.contains(" on host ")
            && stderr.contains("is writing this result"),
        "{stderr}"
    );
    assert_eq!(first.status.code(), Some(143));
    // Stopped by its signal, the first run leaves nothing: no lock, no staging, no folder.
    let left: Vec<_> = std::fs::read_dir(&out)
        .map(|d| d.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default();
    assert!(left.is_empty(), "left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sighup_stops_a_run_with_status_129_and_leaves_nothing() {
    let dir = scratch("hup");
    let scene = long_scene(&dir);
    let out = dir.join("out");
    let child = run_command(&scene, &out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    assert!(wait_for(&out.join("s/.run.lock"), Duration::from_secs(10)));
    std::thread::sleep(Duration::from_millis(200));
    let killed = Command::new("kill")
        .args(["-HUP", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let result = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(129), "{stderr}");
    assert_eq!(
        stderr.trim_end(),
        "siloflow: stopped by SIGHUP; nothing was written"
    );
    let left: Vec<_> = std::fs::read_dir(&out)
        .map(|d| d.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default();
    assert!(left.is_empty(), "left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_closed_standard_output_ends_a_run_quietly_with_its_result_in_place() {
    let dir = scratch("pipe");
    let scene = quick_scene(&dir);
    let out = dir.join("out");
    // `siloflow run X | true`: the reader is gone before the path is printed.
    let script = format!(
        "{} run {} --out {} --quiet | true; echo \"status ${{PIPESTATUS[0]}}\"",
        env!("CARGO_BIN_EXE_siloflow"),
        scene.display(),
        out.display()
    );
    let o = Command::new("bash").args(["-c", &script]).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stdout.trim() == "status 0" || stdout.trim() == "status 141",
        "{stdout} {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(stderr.trim(), "", "{stderr}");
    assert!(out.join("s/run/manifest.toml").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A staging entry tampered with while it is written (here its marker removed, as a
/// careless cleaner elsewhere would) replaces nothing: the earlier result stays whole.
#[test]
fn a_staging_entry_changed_by_another_process_replaces_nothing() {
    let dir = scratch("tampered");
    let scene_file = quick_scene(&dir);
    let text = std::fs::read_to_string(&scene_file).unwrap();
    let scene = siloflow::Scene::parse(&text, "scene.toml", "scene").unwrap();
    let out = dir.join("out");
    let write = |body: &'static str, tamper: bool| {
        siloflow::driver::write_directory(&scene, &out, "run", |inner| {
            std::fs::write(inner.join("profiles.csv"), body).unwrap();
            if tamper {
                std::fs::remove_file(inner.parent().unwrap().join(".siloflow-owner")).unwrap();
            }
            Ok(())
        })
    };
    write("first", false).unwrap();
    let e = write("second", true).unwrap_err().to_string();
    assert!(e.contains("changed by another process"), "{e}");
    assert_eq!(
        std::fs::read_to_string(out.join("s/run/profiles.csv")).unwrap(),
        "first"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run killed outright (SIGKILL: no handler runs) leaves its lock file; the kernel let the
/// lock itself go, so the next run takes it over and removes it at its end.
#[test]
fn the_lock_file_of_a_killed_run_is_taken_over() {
    let dir = scratch("killed");
    let out = dir.join("out");
    let mut first = run_command(&long_scene(&dir), &out).spawn().unwrap();
    let lock = out.join("s/.run.lock");
    assert!(wait_for(&lock, Duration::from_secs(10)));
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(lock.exists());
    let (code, _, stderr) = run(&quick_scene(&dir), &out);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(!lock.exists());
    assert!(out.join("s/run/profiles.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
