#!/usr/bin/env bash
# The regression guard (issue 35): builds an earlier commit's siloflow in a worktree and times
# it interleaved against the working tree's on the same scene files, printing CPU-time ratios
# (candidate / baseline: above 1 is slower now) with their ranges. Run it before merging
# speed-sensitive work; record the table in BENCHMARKS.md. Not a test: the machine is shared.
#
#   bash benches/regress/run.sh COMMIT [--pairs N] [CASE ...]
#
# CASE is a scene path (run with `siloflow run SCENE`) or NAME='ARGS' (`siloflow ARGS`); by
# default the cases below. The scenes are always the working tree's, so both binaries read
# the same files (an old binary that refuses a newer scene field fails the case, loudly).
# Builds go to target/regress/ (one shared target folder, so a second commit rebuilds only
# siloflow itself); binaries are kept there by commit, so a rerun does not rebuild.
set -euo pipefail
cd "$(dirname "$0")/../.."
top=$(pwd)

[ $# -ge 1 ] || { echo "usage: bash benches/regress/run.sh COMMIT [--pairs N] [CASE ...]" >&2; exit 2; }
commit=$(git rev-parse --verify "$1^{commit}") || { echo "regress: $1 is not a commit" >&2; exit 2; }
shift
pairs=3
if [ "${1:-}" = "--pairs" ]; then pairs=$2; shift 2; fi

cases=("$@")
if [ ${#cases[@]} -eq 0 ]; then
  cases=(
    comparisons/spot-thesis-headline.toml   # the thesis headline: 40,000 spots' particles, serial
    benches/scenes/relaxed-short.toml       # Rycroft's relaxed spot: moves + relaxation
    benches/scenes/void-1e6.toml            # the void model on a lattice of about 10^6 sites
    comparisons/thesis-2d.toml              # the main job's models (run, not compare)
    comparisons/ckm-disc-3d.toml            # the 3D kinematic solver (tolerance 1e-4)
    benches/scenes/ckm-disc-3d-1e6.toml     # the same at 1e-6 (issue 35 item 3)
    benches/scenes/ckm-disc-periodic-3d-1e6.toml # periodic in y at 1e-6 (cyclic compact)
    comparisons/ckm-slot-2d.toml            # the 2D kinematic solver, exact and grid
  )
fi

root=$top/target/regress
mkdir -p "$root/bin"
base_bin=$root/bin/siloflow-${commit:0:12}
if [ ! -x "$base_bin" ]; then
  wt=$root/wt-${commit:0:12}
  [ -d "$wt" ] || git worktree add --detach "$wt" "$commit" >/dev/null
  echo "regress: building ${commit:0:12} (worktree $wt)" >&2
  (cd "$wt" && CARGO_TARGET_DIR=$root/target cargo build --release --quiet --bin siloflow)
  cp "$root/target/release/siloflow" "$base_bin"
fi
echo "regress: building the working tree" >&2
cargo build --release --quiet --bin siloflow
cand_bin=$root/bin/siloflow-work
cp target/release/siloflow "$cand_bin"

echo "regress: baseline ${commit:0:12} against the working tree ($(git rev-parse --short HEAD)$(git diff --quiet HEAD || echo ' + changes')), $pairs pairs, $(nproc) cores" >&2
python3 benches/regress/interleave.py --baseline "$base_bin" --candidate "$cand_bin" --pairs "$pairs" "${cases[@]}"
