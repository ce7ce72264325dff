//! `compare --shard K/N`, `merge` and `slurm`, through the binary and without a Slurm:
//! N shards merged write what one `compare` writes, byte for byte apart from the timing
//! `compare::timing` lists, for several N (N beyond the number of jobs too); every shard set
//! that is not whole and consistent is refused in one line with status 2 and nothing written;
//! rerunning one shard replaces only its file, an interrupted one leaves none; the scripts of
//! `slurm` run shards and merge as Slurm would run them.

use siloflow::compare::{jobs, timing};
use siloflow::shard::{self, codec};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A comparison of a few hundred milliseconds: a stochastic model in three replicas and the
/// CKM, so four jobs.
const SMALL: &str = r#"# A small comparison for the shard tests.
version = 1
seed = 7

[silo]
width = 20.0
height = 20.0
orifice = { type = "slot", width = 4.0 }

[[model]]
preset = "void-triangular"

[[model]]
type = "ckm"
b = 0.14433756729740643
method = "exact"

[[probe]]
type = "velocity_profile"
heights = [5.0, 10.0]

[run]
drained = 2000.0

[compare]
replicas = 3
"#;

fn siloflow() -> Command {
    Command::new(env!("CARGO_BIN_EXE_siloflow"))
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("siloflow-shards-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(args: &[&str]) -> Output {
    siloflow().current_dir(root()).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// A refusal: exit status 2, one line on standard error (returned).
fn refused(args: &[&str]) -> String {
    let out = run(args);
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
    stderr.trim_end().to_string()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs shards `ks` of `n` of `scene` into `out`, with `threads`.
fn shards(scene: &str, out: &Path, n: usize, ks: impl IntoIterator<Item = usize>, threads: &str) {
    for k in ks {
        ok(&[
            "compare",
            scene,
            "--quiet",
            "--threads",
            threads,
            "--shard",
            &format!("{k}/{n}"),
            "--out",
            s(out),
        ]);
    }
}

/// Asserts that two compare folders hold the same files with the same bytes, timing masked.
fn assert_same(single: &Path, merged: &Path) {
    let (diffs, compared) = timing::differences(single, merged).unwrap();
    assert!(diffs.is_empty(), "{diffs:?}");
    assert!(
        compared >= 5,
        "only {compared} files under {}",
        single.display()
    );
}

/// The guarantee: a shipped stochastic scene (21 jobs: 16 void replicas, 4 spot replicas,
/// the CKM) as N shards, run in any order on any number of threads, merges to the files one
/// `compare` writes. N = 25 leaves four shards empty, which are written and required.
#[test]
fn shards_merge_to_what_one_compare_writes() {
    let dir = scratch("same");
    let scene = "comparisons/diffusion.toml";
    let single = dir.join("single");
    ok(&["compare", scene, "--quiet", "--out", s(&single)]);
    for n in [1, 3, 8, 25] {
        let out = dir.join(format!("n{n}"));
        // Backwards, alternating one and two threads: neither may matter.
        for k in (1..=n).rev() {
            shards(scene, &out, n, [k], if k % 2 == 0 { "2" } else { "1" });
        }
        let printed = ok(&["merge", s(&out.join("diffusion"))]);
        assert_eq!(printed.trim(), s(&out.join("diffusion/compare")));
        assert_same(
            &single.join("diffusion/compare"),
            &out.join("diffusion/compare"),
        );
        if n == 25 {
            let path = out.join("diffusion/shards/shard-25-of-25.shard");
            let (header, payload) = shard::parse(&path, &std::fs::read(&path).unwrap()).unwrap();
            assert!(header.jobs.is_empty());
            assert_eq!(payload, codec::encode(&Vec::<jobs::JobOutcome>::new()));
        }
    }
    // The comparison can fail: a merge that lost one job's outcome would not be the same.
    let (diffs, _) = timing::differences(
        &single.join("diffusion/compare"),
        &dir.join("n1/diffusion/compare"),
    )
    .unwrap();
    assert!(diffs.is_empty());
    let profiles = dir.join("n1/diffusion/compare/profiles.csv");
    let text = std::fs::read_to_string(&profiles).unwrap();
    std::fs::write(&profiles, text.replacen('1', "2", 1)).unwrap();
    let (diffs, _) = timing::differences(
        &single.join("diffusion/compare"),
        &dir.join("n1/diffusion/compare"),
    )
    .unwrap();
    assert_eq!(diffs, vec!["profiles.csv differs".to_string()]);
}

/// Real outcomes (the CKM, a void and a spot replica: profiles, particles, diffusion
/// samples, work counters) come back from a shard's encoding identical: the same Debug text
/// (which tells every f64 apart but NaN payloads) and the same bytes when encoded again
/// (which tells every bit apart).
#[test]
fn outcomes_round_trip_bit_for_bit() {
    let scene = siloflow::Scene::load(&root().join("comparisons/diffusion.toml")).unwrap();
    let list = jobs::job_list(&scene);
    let picks: Vec<usize> = [(0, 0), (1, 3), (2, 0)]
        .iter()
        .map(|j| list.iter().position(|l| l == j).unwrap())
        .collect();
    let needs = siloflow::compare::scores::needs(&scene);
    let outcomes = jobs::run_jobs(
        &scene,
        scene.seed,
        1,
        siloflow::driver::ProgressMode::None,
        needs,
        &picks,
    )
    .unwrap();
    assert!(outcomes.iter().any(|o| !o.particles.is_empty()));
    assert!(
        outcomes
            .iter()
            .any(|o| o.diffusion.iter().any(|d| !d.is_empty()))
    );
    let bytes = codec::encode(&outcomes);
    let back: Vec<jobs::JobOutcome> = codec::decode(&bytes).unwrap();
    assert_eq!(format!("{outcomes:?}"), format!("{back:?}"));
    assert_eq!(codec::encode(&back), bytes);
}

/// The small scene's shards 1..3 of 3 in `dir/out`, the scene file in `dir/small.toml`.
fn small_shards(dir: &Path) -> (PathBuf, PathBuf) {
    let scene = dir.join("small.toml");
    std::fs::write(&scene, SMALL).unwrap();
    let out = dir.join("out");
    shards(s(&scene), &out, 3, 1..=3, "1");
    (scene, out.join("small"))
}

/// A copy of the scene folder `from` (its shards only) at `to`.
fn copy_shards(from: &Path, to: &Path) -> PathBuf {
    let _ = std::fs::remove_dir_all(to);
    std::fs::create_dir_all(to.join("shards")).unwrap();
    for e in std::fs::read_dir(from.join("shards")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join("shards").join(e.file_name())).unwrap();
    }
    to.to_path_buf()
}

/// Merging `folder` is refused naming `names` (the file or shard at fault), and writes no
/// comparison.
fn merge_refused(folder: &Path, names: &str, says: &str) {
    let line = refused(&["merge", s(folder)]);
    assert!(line.starts_with("siloflow: "), "{line}");
    assert!(line.contains(names), "{line} should name {names}");
    assert!(line.contains(says), "{line} should say {says:?}");
    assert!(
        !folder.join("compare").exists(),
        "{line}: wrote a comparison"
    );
}

#[test]
fn incomplete_or_mismatched_shards_are_refused_in_one_line() {
    let dir = scratch("refusals");
    let (scene, good) = small_shards(&dir);
    let shard = |k: usize| format!("shard-{k}-of-3.shard");
    // The whole set merges.
    let whole = copy_shards(&good, &dir.join("whole/small"));
    ok(&["merge", s(&whole)]);

    let case = |name: &str| copy_shards(&good, &dir.join(name).join("small"));

    let f = case("missing");
    std::fs::remove_file(f.join("shards").join(shard(2))).unwrap();
    merge_refused(&f, "shards", "shard 2 of 3 is missing");
    std::fs::remove_file(f.join("shards").join(shard(3))).unwrap();
    merge_refused(&f, "shards", "shards 2, 3 of 3 are missing");

    let f = case("duplicate");
    std::fs::copy(
        f.join("shards").join(shard(2)),
        f.join("shards/shard-2-of-3 (copy).shard"),
    )
    .unwrap();
    merge_refused(&f, "shard-2-of-3", "is shard 2/3 again");

    // Shard 2 from another seed, another scene text, or another N.
    let other = dir.join("other");
    ok(&[
        "compare",
        s(&scene),
        "--quiet",
        "--seed",
        "99",
        "--shard",
        "2/3",
        "--out",
        s(&other.join("seed")),
    ]);
    let edited = dir.join("edited/small.toml");
    std::fs::create_dir_all(edited.parent().unwrap()).unwrap();
    std::fs::write(&edited, format!("{SMALL}# edited\n")).unwrap();
    shards(s(&edited), &other.join("scene"), 3, [2], "1");
    shards(s(&scene), &other.join("n"), 4, [2], "1");
    for (name, from, file, says) in [
        ("seed", "seed", shard(2), "its seed is 99, that file's is 7"),
        ("scene", "scene", shard(2), "scene (hash of its text)"),
        (
            "n",
            "n",
            "shard-2-of-4.shard".to_string(),
            "shard count N is 4",
        ),
    ] {
        let f = case(name);
        if name != "n" {
            std::fs::remove_file(f.join("shards").join(&file)).unwrap();
        }
        std::fs::copy(
            other.join(from).join("small/shards").join(&file),
            f.join("shards").join(&file),
        )
        .unwrap();
        merge_refused(&f, &file, says);
    }

    // Damaged files: a flipped byte anywhere, a cut, something else in the folder.
    let f = case("damaged");
    let path = f.join("shards").join(shard(3));
    let bytes = std::fs::read(&path).unwrap();
    for at in [10, bytes.len() / 3, bytes.len() - 1] {
        let mut d = bytes.clone();
        d[at] ^= 1;
        std::fs::write(&path, &d).unwrap();
        merge_refused(&f, &shard(3), "");
    }
    let mut d = bytes.clone();
    d[bytes.len() - 1] ^= 1;
    std::fs::write(&path, &d).unwrap();
    merge_refused(&f, &shard(3), "is damaged: its checksum does not match");
    std::fs::write(&path, &bytes[..bytes.len() - 100]).unwrap();
    merge_refused(&f, &shard(3), "is truncated");
    std::fs::write(&path, &bytes[..0]).unwrap();
    merge_refused(&f, &shard(3), "is not a siloflow shard file");
    std::fs::write(&path, &bytes).unwrap();
    std::fs::write(f.join("shards/notes.txt"), "mine").unwrap();
    merge_refused(&f, "notes.txt", "is not a siloflow shard file");

    // Shards written by another build of siloflow (this binary with one byte appended: the
    // same program, another file) are not merged by this one, which would score them with
    // its own code. Seen passing the merge before the build's hash was in the header.
    let other_build = dir.join("siloflow-other-build");
    let mut exe = std::fs::read(env!("CARGO_BIN_EXE_siloflow")).unwrap();
    exe.push(0);
    std::fs::write(&other_build, &exe).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&other_build, std::fs::Permissions::from_mode(0o755)).unwrap();
    for k in 1..=3 {
        let done = Command::new(&other_build)
            .args(["compare", s(&scene), "--quiet", "--threads", "1", "--shard"])
            .arg(format!("{k}/3"))
            .arg("--out")
            .arg(dir.join("build"))
            .output()
            .unwrap();
        assert!(done.status.success(), "{done:?}");
    }
    merge_refused(
        &dir.join("build/small"),
        &shard(1),
        "merge with the binary that ran the shards",
    );

    // No shards at all; a folder renamed away from the scene's name.
    merge_refused(
        &dir.join("nowhere/small"),
        "nowhere",
        "no such folder of shards",
    );
    let f = case("empty");
    for k in 1..=3 {
        std::fs::remove_file(f.join("shards").join(shard(k))).unwrap();
    }
    merge_refused(&f, "shards", "holds no shard files");
    let renamed = copy_shards(&good, &dir.join("renamed/other-name"));
    merge_refused(&renamed, "other-name", "give DIR/small");
}

#[test]
fn a_shard_that_does_not_exist_is_refused_before_any_work() {
    let dir = scratch("bad-k");
    let scene = dir.join("small.toml");
    std::fs::write(&scene, SMALL).unwrap();
    let out = dir.join("out");
    for k in ["0/3", "4/3", "a/b", "3", "1/0", "2/3/4", "-1/3", ""] {
        let option = format!("--shard={k}");
        let line = refused(&["compare", s(&scene), &option, "--out", s(&out)]);
        assert!(line.starts_with("siloflow: --shard: "), "{k}: {line}");
        assert!(line.contains(&format!("{k:?}")), "{k}: {line}");
        assert!(!out.exists(), "{k}: wrote something");
    }
}

/// (bytes, modification time, inode) of a file, to tell a replaced file from an untouched one.
fn stamp(path: &Path) -> (Vec<u8>, std::time::SystemTime, u64) {
    use std::os::unix::fs::MetadataExt;
    let m = std::fs::metadata(path).unwrap();
    (std::fs::read(path).unwrap(), m.modified().unwrap(), m.ino())
}

#[test]
fn rerunning_a_shard_replaces_only_its_file() {
    let dir = scratch("rerun");
    let (scene, folder) = small_shards(&dir);
    let file = |k: usize| folder.join(format!("shards/shard-{k}-of-3.shard"));
    let before: Vec<_> = (1..=3).map(|k| stamp(&file(k))).collect();
    std::thread::sleep(std::time::Duration::from_millis(20));
    shards(s(&scene), &dir.join("out"), 3, [2], "1");
    let after: Vec<_> = (1..=3).map(|k| stamp(&file(k))).collect();
    assert_eq!(after[0], before[0]);
    assert_eq!(after[2], before[2]);
    assert_ne!(
        after[1].2, before[1].2,
        "shard 2 was not replaced by a new file"
    );
    let (h, _) = shard::parse(&file(2), &after[1].0).unwrap();
    assert_eq!((h.shard, h.jobs), (2, vec![1]));
    let names: Vec<_> = std::fs::read_dir(folder.join("shards"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names.len(), 3, "left beside the shards: {names:?}");
    ok(&["merge", s(&folder)]);
}

#[test]
fn an_interrupted_shard_leaves_the_earlier_file_alone() {
    let dir = scratch("interrupt");
    // A comparison of many seconds: one void model draining ten million particle volumes.
    let scene = dir.join("long.toml");
    std::fs::write(
        &scene,
        "version = 1\nseed = 1\n[silo]\nwidth = 60.0\nheight = 100.0\norifice = { type = \"slot\", width = 6.0 }\n[[model]]\ntype = \"void\"\nlattice = \"triangular\"\n[[probe]]\ntype = \"velocity_profile\"\nheights = [20.0]\n[run]\ndrained = 1e7\n",
    )
    .unwrap();
    let out = dir.join("out");
    let earlier = out.join("long/shards/shard-1-of-1.shard");
    std::fs::create_dir_all(earlier.parent().unwrap()).unwrap();
    std::fs::write(&earlier, "an earlier shard").unwrap();
    let child = siloflow()
        .args([
            "compare",
            s(&scene),
            "--quiet",
            "--shard",
            "1/1",
            "--out",
            s(&out),
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(700));
    assert!(
        Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
    let result = child.wait_with_output().unwrap();
    assert_eq!(result.status.code(), Some(143));
    assert_eq!(
        std::fs::read_to_string(&earlier).unwrap(),
        "an earlier shard"
    );
    assert_eq!(
        std::fs::read_dir(earlier.parent().unwrap())
            .unwrap()
            .count(),
        1
    );
}

/// The scripts `slurm` writes, run as Slurm runs them: each array task with its
/// `SLURM_ARRAY_TASK_ID` and `SLURM_CPUS_PER_TASK`, then the merge; and `submit.sh` against a
/// stand-in `sbatch` that records how it is called.
#[test]
fn the_slurm_scripts_run_shards_and_merge() {
    let dir = scratch("slurm");
    let scene = dir.join("small.toml");
    std::fs::write(&scene, SMALL).unwrap();
    let single = dir.join("single");
    ok(&["compare", s(&scene), "--quiet", "--out", s(&single)]);
    let out = dir.join("cluster");
    let run = run(&[
        "slurm",
        s(&scene),
        "--tasks",
        "9",
        "--cpus",
        "2",
        "--time",
        "10:00",
        "--out",
        s(&out),
    ]);
    assert!(run.status.success());
    let stderr = String::from_utf8(run.stderr).unwrap();
    assert!(
        stderr.contains("--tasks 9 is more than the scene's 4 jobs: using 4"),
        "{stderr}"
    );
    let slurm = out.join("small/slurm");
    assert_eq!(
        String::from_utf8(run.stdout).unwrap().trim(),
        format!("bash '{}'", s(&slurm.join("submit.sh")))
    );
    assert!(slurm.join("logs").is_dir());
    for file in ["shards.sbatch", "merge.sbatch", "submit.sh"] {
        let syntax = Command::new("bash")
            .arg("-n")
            .arg(slurm.join(file))
            .status()
            .unwrap();
        assert!(syntax.success(), "{file}");
    }
    let text = std::fs::read_to_string(slurm.join("shards.sbatch")).unwrap();
    assert!(text.contains("#SBATCH --array=1-4\n"), "{text}");
    assert!(text.contains("#SBATCH --cpus-per-task=2\n#SBATCH --time=10:00\n"));
    for k in 1..=4 {
        let task = Command::new("bash")
            .arg(slurm.join("shards.sbatch"))
            .current_dir(&slurm)
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SLURM_CPUS_PER_TASK", "2")
            .output()
            .unwrap();
        assert!(
            task.status.success(),
            "{}",
            String::from_utf8_lossy(&task.stderr)
        );
    }
    let merge = Command::new("bash")
        .arg(slurm.join("merge.sbatch"))
        .current_dir(&slurm)
        .output()
        .unwrap();
    assert!(
        merge.status.success(),
        "{}",
        String::from_utf8_lossy(&merge.stderr)
    );
    assert_same(&single.join("small/compare"), &out.join("small/compare"));

    // submit.sh: the array first, then the merge after it, from the scripts' folder.
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let calls = dir.join("calls");
    let fake = bin.join("sbatch");
    std::fs::write(
        &fake,
        format!(
            "#!/bin/bash\necho \"$PWD $*\" >> '{}'\nn=$(wc -l < '{}')\necho \"$((41 + n));cluster\"\n",
            s(&calls),
            s(&calls)
        ),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let path = format!("{}:{}", s(&bin), std::env::var("PATH").unwrap());
    let submit = Command::new("bash")
        .arg(slurm.join("submit.sh"))
        .env("PATH", path)
        .output()
        .unwrap();
    assert!(
        submit.status.success(),
        "{}",
        String::from_utf8_lossy(&submit.stderr)
    );
    let calls = std::fs::read_to_string(&calls).unwrap();
    let here = slurm.display();
    assert_eq!(
        calls,
        format!(
            "{0} --parsable shards.sbatch\n{0} --parsable --dependency=afterok:42 --kill-on-invalid-dep=yes merge.sbatch\n",
            here
        )
    );
    assert_eq!(
        String::from_utf8(submit.stdout).unwrap(),
        "shards: job array 42 (4 tasks); merge: job 43, once they have all succeeded\n"
    );

    // Options Slurm would choke on are refused in one line.
    for (option, value) in [
        ("--tasks", "0"),
        ("--cpus", "0"),
        ("--time", "1 hour"),
        ("--partition", "a b"),
    ] {
        let x = dir.join("x");
        let mut args = vec!["slurm", s(&scene), "--out", s(&x)];
        if option != "--tasks" {
            args.extend(["--tasks", "2"]);
        }
        args.extend([option, value]);
        let line = refused(&args);
        assert!(line.starts_with(&format!("siloflow: {option}: ")), "{line}");
    }
    assert!(!dir.join("x").exists());
}

/// N and the job count are read from the files: a merge bounds what it makes by the files
/// present and says what is missing in a short line (issue 34: N = 10^7 printed a 178 MB
/// line, 10^9 ran out of memory; a header claiming 10^12 jobs asked for terabytes).
#[test]
fn huge_shard_and_job_counts_are_refused_in_a_short_line() {
    let dir = scratch("huge");
    let scene = dir.join("small.toml");
    std::fs::write(&scene, SMALL).unwrap();
    for n in [10_000_000usize, 1_000_000_000, usize::MAX] {
        let out = dir.join(format!("n{n}"));
        shards(s(&scene), &out, n, [1], "1");
        let folder = out.join("small");
        let line = refused(&["merge", s(&folder)]);
        assert!(line.len() < 400, "{n}: a line of {} bytes", line.len());
        let says = format!(
            "shards 2, 3, 4, 5, 6, ... ({} in all) of {n} are missing",
            n - 1
        );
        assert!(line.contains(&says), "{line}");
        assert!(!folder.join("compare").exists());
    }
    // A header claiming 10^12 jobs, its checksum made good: refused, nothing allocated.
    let out = dir.join("forged");
    shards(s(&scene), &out, 1, [1], "1");
    let path = out.join("small/shards/shard-1-of-1.shard");
    let (mut header, payload) = shard::parse(&path, &std::fs::read(&path).unwrap()).unwrap();
    header.total_jobs = 1_000_000_000_000;
    std::fs::write(&path, shard::file_bytes(&header, &payload)).unwrap();
    let line = refused(&["merge", s(&out.join("small"))]);
    assert!(line.len() < 400, "a line of {} bytes", line.len());
    assert!(
        line.contains("holds 4 jobs (0, 1, 2, 3), but shard 1/1 of 1000000000000 jobs holds 1000000000000 (the jobs i with i mod 1 = 0)"),
        "{line}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
