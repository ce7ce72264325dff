//! `siloflow slurm`: the scripts that run a comparison on a Slurm cluster, Slurm doing the
//! scheduling. `shards.sbatch` is a job array of N tasks, task K running
//! `compare --shard K/N` on `SLURM_CPUS_PER_TASK` threads; `merge.sbatch` runs `merge` and
//! is queued by `submit.sh` with `--dependency=afterok` on the array, so it starts once every
//! task has succeeded (and is cancelled if one fails). All three go to
//! `DIR/<scene name>/slurm/`, the logs to its `logs/`.
//!
//! The scripts name the program, the scene and `DIR` by absolute path (the cluster's nodes
//! must see them at the same paths, as on a shared file system); `SILOFLOW=/path/to/siloflow`
//! in the environment of `submit.sh` runs another binary.

use crate::error::{Error, InvalidField, Result};
use std::path::{Path, PathBuf};

/// What the scripts run and ask Slurm for.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The siloflow binary the tasks run (absolute path).
    pub program: String,
    /// The scene file (absolute path).
    pub scene_file: String,
    /// The scene's name (its output folder).
    pub scene_name: String,
    /// The output base `DIR` (absolute path): shards go to `DIR/<name>/shards/`, the merged
    /// comparison to `DIR/<name>/compare/`.
    pub out: String,
    /// The scene's number of (model, replica) jobs.
    pub jobs: usize,
    /// Array tasks, one shard each.
    pub tasks: usize,
    /// Slurm partition (`--partition`), or the cluster's default.
    pub partition: Option<String>,
    /// Time limit of each task and of the merge (`--time`, Slurm's formats), or the
    /// partition's default.
    pub time: Option<String>,
    /// CPUs per task (`--cpus-per-task`), which become the shard's `--threads`.
    pub cpus: usize,
}

/// Checks the options a user gives, each refusal one line naming the option.
pub fn check_options(
    tasks: usize,
    partition: Option<&str>,
    time: Option<&str>,
    cpus: usize,
) -> Result<()> {
    let refuse = |option: &str, problem: String| Error::Invalid(InvalidField::new(option, problem));
    if tasks == 0 {
        return Err(refuse("--tasks", "must be at least 1 (got 0)".into()));
    }
    if cpus == 0 {
        return Err(refuse("--cpus", "must be at least 1 (got 0)".into()));
    }
    // They go into `#SBATCH` lines, which take no quoting.
    if let Some(p) = partition
        && (p.is_empty()
            || !p
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.,".contains(c)))
    {
        return Err(refuse(
            "--partition",
            format!("must be a partition name (letters, digits, '-', '_', '.', ',') (got {p:?})"),
        ));
    }
    if let Some(t) = time
        && (t.is_empty()
            || !(t
                .chars()
                .all(|c| c.is_ascii_digit() || c == ':' || c == '-')
                || t == "UNLIMITED"
                || t == "INFINITE"))
    {
        return Err(refuse(
            "--time",
            format!(
                "must be a Slurm time limit: minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS (got {t:?})"
            ),
        ));
    }
    Ok(())
}

/// `text` as one shell word (single-quoted).
pub fn quote(text: &str) -> String {
    format!("'{}'", text.replace('\'', r"'\''"))
}

/// The `#SBATCH` lines of the partition and the time limit, when given.
fn limits(plan: &Plan) -> String {
    let mut s = String::new();
    if let Some(p) = &plan.partition {
        s += &format!("#SBATCH --partition={p}\n");
    }
    if let Some(t) = &plan.time {
        s += &format!("#SBATCH --time={t}\n");
    }
    s
}

/// The three scripts: (file name, text).
pub fn scripts(plan: &Plan) -> Vec<(&'static str, String)> {
    let version = env!("CARGO_PKG_VERSION");
    let (name, n) = (&plan.scene_name, plan.tasks);
    let program = format!("SILOFLOW=${{SILOFLOW:-{}}}\n", quote(&plan.program));
    let merged = Path::new(&plan.out).join(name);
    let shards = format!(
        "#!/bin/bash
# siloflow {version}: the {jobs} (model, replica) jobs of scene {name} as {n} shards, one per
# array task: job i (0-based, in the scene's order) runs in shard i mod {n} + 1. Each task
# writes {out}/shards/shard-K-of-{n}.shard. submit.sh submits this and the merge.
# To rerun shard K alone (from this folder): sbatch --array=K shards.sbatch
#SBATCH --job-name=siloflow-{name}
#SBATCH --array=1-{n}
#SBATCH --ntasks=1
#SBATCH --cpus-per-task={cpus}
{limits}#SBATCH --output=logs/shard-%a.log
set -euo pipefail
{program}exec \"$SILOFLOW\" compare {scene} --out {base} \\
    --shard \"$SLURM_ARRAY_TASK_ID/{n}\" --threads \"${{SLURM_CPUS_PER_TASK:-1}}\" --progress plain
",
        jobs = plan.jobs,
        out = merged.display(),
        cpus = plan.cpus,
        limits = limits(plan),
        scene = quote(&plan.scene_file),
        base = quote(&plan.out),
    );
    let merge = format!(
        "#!/bin/bash
# siloflow {version}: merges the {n} shards of scene {name} into {out}/compare/, the files a
# single-machine compare writes. submit.sh queues it to start once every shard has succeeded.
#SBATCH --job-name=siloflow-{name}-merge
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
{limits}#SBATCH --output=logs/merge.log
set -euo pipefail
{program}exec \"$SILOFLOW\" merge {dir}
",
        out = merged.display(),
        limits = limits(plan),
        dir = quote(&merged.display().to_string()),
    );
    let submit = format!(
        "#!/bin/bash
# Submits the {n} shards of scene {name} as a job array, and the merge to start once every
# shard has succeeded. If a shard fails, Slurm cancels the merge: rerun that shard with
# `sbatch --array=K shards.sbatch`, then `sbatch merge.sbatch`, from this folder.
set -euo pipefail
cd \"$(dirname \"$0\")\"
array=$(sbatch --parsable shards.sbatch)
array=${{array%%;*}}
merge=$(sbatch --parsable --dependency=afterok:\"$array\" --kill-on-invalid-dep=yes merge.sbatch)
merge=${{merge%%;*}}
echo \"shards: job array $array ({n} tasks); merge: job $merge, once they have all succeeded\"
"
    );
    vec![
        ("shards.sbatch", shards),
        ("merge.sbatch", merge),
        ("submit.sh", submit),
    ]
}

/// Writes the scripts to `DIR/<scene name>/slurm/` (and creates its `logs/`, which Slurm
/// needs before a task starts); returns the path of `submit.sh`.
pub fn write(plan: &Plan) -> Result<PathBuf> {
    let dir = Path::new(&plan.out).join(&plan.scene_name).join("slurm");
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| Error::io(&logs, e))?;
    let mut submit = dir.join("submit.sh");
    for (file, text) in scripts(plan) {
        let path = crate::driver::write_file(&dir, file, text.as_bytes())?;
        if file == "submit.sh" {
            submit = path;
        }
    }
    Ok(submit)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> Plan {
        Plan {
            program: "siloflow-install/bin/siloflow".into(),
            scene_file: "scenes/it's here.toml".into(),
            scene_name: "diffusion".into(),
            out: "scratch/out".into(),
            jobs: 21,
            tasks: 4,
            partition: Some("short".into()),
            time: Some("0-01:00:00".into()),
            cpus: 8,
        }
    }

    /// The scripts, word for word: what Slurm is asked for and what each task runs.
    #[test]
    fn scripts_are_as_documented() {
        let v = env!("CARGO_PKG_VERSION");
        let s = scripts(&plan());
        assert_eq!(
            s[0],
            (
                "shards.sbatch",
                format!(
                    r#"#!/bin/bash
# siloflow {v}: the 21 (model, replica) jobs of scene diffusion as 4 shards, one per
# array task: job i (0-based, in the scene's order) runs in shard i mod 4 + 1. Each task
# writes scratch/out/diffusion/shards/shard-K-of-4.shard. submit.sh submits this and the merge.
# To rerun shard K alone (from this folder): sbatch --array=K shards.sbatch
#SBATCH --job-name=siloflow-diffusion
#SBATCH --array=1-4
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=8
#SBATCH --partition=short
#SBATCH --time=0-01:00:00
#SBATCH --output=logs/shard-%a.log
set -euo pipefail
SILOFLOW=${{SILOFLOW:-'siloflow-install/bin/siloflow'}}
exec "$SILOFLOW" compare 'scenes/it'\''s here.toml' --out 'scratch/out' \
    --shard "$SLURM_ARRAY_TASK_ID/4" --threads "${{SLURM_CPUS_PER_TASK:-1}}" --progress plain
"#
                )
            )
        );
        assert_eq!(
            s[1],
            (
                "merge.sbatch",
                format!(
                    r#"#!/bin/bash
# siloflow {v}: merges the 4 shards of scene diffusion into scratch/out/diffusion/compare/, the files a
# single-machine compare writes. submit.sh queues it to start once every shard has succeeded.
#SBATCH --job-name=siloflow-diffusion-merge
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --partition=short
#SBATCH --time=0-01:00:00
#SBATCH --output=logs/merge.log
set -euo pipefail
SILOFLOW=${{SILOFLOW:-'siloflow-install/bin/siloflow'}}
exec "$SILOFLOW" merge 'scratch/out/diffusion'
"#
                )
            )
        );
        assert_eq!(
            s[2],
            (
                "submit.sh",
                r#"#!/bin/bash
# Submits the 4 shards of scene diffusion as a job array, and the merge to start once every
# shard has succeeded. If a shard fails, Slurm cancels the merge: rerun that shard with
# `sbatch --array=K shards.sbatch`, then `sbatch merge.sbatch`, from this folder.
set -euo pipefail
cd "$(dirname "$0")"
array=$(sbatch --parsable shards.sbatch)
array=${array%%;*}
merge=$(sbatch --parsable --dependency=afterok:"$array" --kill-on-invalid-dep=yes merge.sbatch)
merge=${merge%%;*}
echo "shards: job array $array (4 tasks); merge: job $merge, once they have all succeeded"
"#
                .to_string()
            )
        );
        // Without a partition or a time limit, no such lines.
        let bare = scripts(&Plan {
            partition: None,
            time: None,
            ..plan()
        });
        assert!(!bare[0].1.contains("--partition") && !bare[0].1.contains("--time"));
        assert!(!bare[1].1.contains("--partition") && !bare[1].1.contains("--time"));
    }

    #[test]
    fn bad_options_are_refused_in_one_line() {
        assert!(check_options(3, Some("short,long"), Some("1-00:30"), 2).is_ok());
        assert!(check_options(3, None, Some("UNLIMITED"), 1).is_ok());
        for (tasks, partition, time, cpus, option) in [
            (0, None, None, 1, "--tasks"),
            (1, None, None, 0, "--cpus"),
            (1, Some("a b"), None, 1, "--partition"),
            (1, Some(""), None, 1, "--partition"),
            (1, None, Some("1 hour"), 1, "--time"),
            (1, None, Some("1h\n#SBATCH --mem=1T"), 1, "--time"),
        ] {
            let e = check_options(tasks, partition, time, cpus)
                .unwrap_err()
                .to_string();
            assert!(e.starts_with(&format!("{option}: ")), "{e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
