#!/usr/bin/env bash
# siloflow against scipy on the CKM benchmark case, interleaved in one session, with the
# ratio of run times at (about) equal error. Makes a venv under target/peers-venv from the
# pinned requirements.txt, builds examples/ckm_case.rs, then for each case runs scipy and
# siloflow alternately ROUNDS times (default 3) and prints the medians and their ratio.
# Usage: bash benches/peers/run.sh [ROUNDS] (SILOFLOW_NO_BUILD=1: use the built example as it is)
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
set -euo pipefail
cd "$(dirname "$0")/../.."
ROUNDS=${1:-3}
VENV=target/peers-venv
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet -r benches/peers/requirements.txt
fi
[ -n "${SILOFLOW_NO_BUILD:-}" ] || cargo build --release --quiet --example ckm_case
SILO=target/release/examples/ckm_case
PY="$VENV/bin/python benches/peers/ckm_scipy.py"
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
# case: label | scipy args (DIM CELLS K REPEATS) | siloflow args (METHOD DIM CELLS K REPEATS)
CASES=(
    "2D 1e-6, the same scheme and grid (CN, 940 cells, dz = 4 dx)|2 940 4 5|crank-nicolson 2 940 4 5"
    "2D 1e-6, each its cheapest (scipy CN 940 cells dz = 4 dx; siloflow compact-4, 48 cells dz = 2 dx)|2 940 4 5|compact-4 2 48 2 21"
    "3D, the same scheme and grid (ADI, 200^2 cells, dz = 4 dx)|3 200 4 3|crank-nicolson 3 200 4 3"
    "3D 1e-6, each its cheapest (scipy ADI 1130^2 dz = 4 dx; siloflow compact-4, 56^2 cells dz = 2 dx)|3 1130 4 1|compact-4 3 56 2 5"
)
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores; load: $(cut -d' ' -f1-3 /proc/loadavg)"
for case in "${CASES[@]}"; do
    IFS='|' read -r label pyargs siloargs <<<"$case"
    : >$scratch/peers.py; : >$scratch/peers.silo
    for _ in $(seq "$ROUNDS"); do
        $PY $pyargs >>$scratch/peers.py
        $SILO $siloargs >>$scratch/peers.silo
    done
    pe=$(head -1 $scratch/peers.py | cut -d' ' -f1); se=$(head -1 $scratch/peers.silo | cut -d' ' -f1)
    pt=$(cut -d' ' -f2 $scratch/peers.py | median); st=$(cut -d' ' -f2 $scratch/peers.silo | median)
    echo "$label"
    echo "  scipy    error $pe  median $pt s  (rounds: $(cut -d' ' -f2 $scratch/peers.py | xargs))"
    echo "  siloflow error $se  median $st s  (rounds: $(cut -d' ' -f2 $scratch/peers.silo | xargs))"
    echo "  ratio scipy / siloflow: $(awk -v a="$pt" -v b="$st" 'BEGIN {printf "%.1f", a / b}')"
done
rm -f $scratch/peers.py $scratch/peers.silo
