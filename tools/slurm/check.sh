#!/bin/bash
# A real Slurm on this machine: installs Debian's slurm-wlm and munge, starts a one-node
# cluster on localhost by hand (munged, slurmctld, slurmd; no systemd, no slurmdbd), has
# `siloflow slurm` write the scripts for a shipped scene, submits them with sbatch, waits,
# and compares the merged comparison byte for byte (timing masked, as src/compare/timing.rs
# lists) with a single-machine `siloflow compare` of the same scene.
#
#     tools/slurm/check.sh [SCENE] [TASKS]     # default: comparisons/diffusion.toml, 3 tasks
#
# Needs root (apt-get; munged's /run/munge). Builds siloflow and the same_outputs example
# (release). Everything else lives in a temporary folder, removed at the end (kept, and its
# logs shown, when the check fails); the daemons it started are stopped, by their pids.
# Exit status 0: the merged files are the single-machine files; 1 otherwise.
set -euo pipefail
cd "$(dirname "$0")/../.."
scene=${1:-comparisons/diffusion.toml}
tasks=${2:-3}
t0=$(date +%s.%N)
# Seconds since $1, to a tenth.
since() { awk -v a="$1" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }'; }
say() { printf '[%6s s] %s\n' "$(since "$t0")" "$*"; }

tmp=$(mktemp -d -t siloflow-slurm.XXXXXX)
chmod 755 "$tmp"
started=()
ok=0
finish() {
    for pid in "${started[@]}"; do kill "$pid" 2>/dev/null || true; done
    # Wait (10 s at most each) until they are gone, so the next run finds the ports free.
    for pid in "${started[@]}"; do
        for _ in $(seq 100); do
            case "$(ps -o stat= -p "$pid" 2>/dev/null)" in "" | Z*) break ;; esac
            sleep 0.1
        done
    done
    if [ "$ok" = 1 ]; then
        rm -rf "$tmp"
    else
        echo "check.sh: FAILED; logs in $tmp/log and $tmp/cluster/*/slurm/logs:" >&2
        tail -n 20 "$tmp"/log/*.log "$tmp"/cluster/*/slurm/logs/*.log >&2 2>/dev/null || true
    fi
}
trap finish EXIT

# 1. Slurm and munge from Debian's packages.
if ! command -v slurmd >/dev/null || ! command -v slurmctld >/dev/null \
    || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
    say "installing slurm-wlm and munge"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >"$tmp/apt.log"
fi
say "slurm-wlm $(dpkg-query -W -f '${Version}' slurm-wlm), munge $(dpkg-query -W -f '${Version}' munge)"

# 2. siloflow and the comparison tool.
cargo build --release --quiet --bin siloflow --example same_outputs
bin=$PWD/target/release/siloflow
same=$PWD/target/release/examples/same_outputs
say "built siloflow"

# 3. munge: use a running munged if there is one, else start one (as the munge user, with
# the key Debian's package made; its socket folder must exist and belong to munge).
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    [ -s /etc/munge/munge.key ] || { mungekey --create --keyfile=/etc/munge/munge.key; chown munge:munge /etc/munge/munge.key; chmod 400 /etc/munge/munge.key; }
    mkdir -p /run/munge && chown munge:munge /run/munge && chmod 755 /run/munge
    rm -f /run/munge/munged.pid   # a stale one: munge did not answer
    runuser -u munge -- munged
    for _ in $(seq 50); do [ -s /run/munge/munged.pid ] && break; sleep 0.1; done
    started+=("$(cat /run/munge/munged.pid)")
    say "munged started"
fi
munge -n | unmunge >/dev/null
say "munge credentials encode and decode"

# 4. A one-node cluster: this machine as node "localhost", its own ports, state and spool
# under $tmp; process tracking without cgroups, no task plugin, no accounting.
mkdir -p "$tmp/state" "$tmp/spool" "$tmp/log"
cpus=$(nproc)
export SLURM_CONF=$tmp/slurm.conf
cat >"$SLURM_CONF" <<EOF
ClusterName=siloflow-check
SlurmctldHost=localhost
SlurmUser=root
SlurmctldPort=16817
SlurmdPort=16818
AuthType=auth/munge
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
ReturnToService=2
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=check Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -f "$SLURM_CONF"
for _ in $(seq 100); do [ -s "$tmp/slurmctld.pid" ] && break; sleep 0.1; done
started+=("$(cat "$tmp/slurmctld.pid")")
slurmd -f "$SLURM_CONF" -N localhost
for _ in $(seq 100); do [ -s "$tmp/slurmd.pid" ] && break; sleep 0.1; done
started+=("$(cat "$tmp/slurmd.pid")")
for _ in $(seq 300); do
    sinfo -h -o %t 2>/dev/null | grep -qx idle && break
    sleep 0.1
done
sinfo -h -o %t | grep -qx idle || { echo "check.sh: the node never became idle: $(sinfo -h 2>&1)" >&2; exit 1; }
say "cluster up: $(sinfo -h -o '%P %D node(s) %c CPUs %t')"

# 5. The scene through Slurm: scripts, submission, wait.
submit=$("$bin" slurm "$scene" --tasks "$tasks" --cpus 1 --time 10:00 --partition check --out "$tmp/cluster")
say "siloflow slurm printed: $submit"
t1=$(date +%s.%N)
ids=$(eval "$submit")
say "$ids"
array=$(sed -n 's/^shards: job array \([0-9]*\) .*/\1/p' <<<"$ids")
merge=$(sed -n 's/.*; merge: job \([0-9]*\),.*/\1/p' <<<"$ids")
[ -n "$array" ] && [ -n "$merge" ] || { echo "check.sh: no job ids in: $ids" >&2; exit 1; }
for _ in $(seq 6000); do
    [ -z "$(squeue -h -j "$array,$merge" 2>/dev/null)" ] && break
    sleep 0.1
done
[ -z "$(squeue -h -j "$array,$merge" 2>/dev/null)" ] || { echo "check.sh: jobs still queued after 600 s: $(squeue -h)" >&2; exit 1; }
# No accounting, so the finished jobs' states come from slurmctld's memory of them.
states=$(scontrol -o show job "$array" | grep -o 'JobState=[A-Z_]*' | sort | uniq -c | tr -s ' ')
merge_state=$(scontrol -o show job "$merge" | grep -o 'JobState=[A-Z_]*')
say "array $array:$states; merge $merge: $merge_state ($(since "$t1") s from submission to merged)"
[ "$merge_state" = "JobState=COMPLETED" ] || exit 1
[ "$(grep -c . <<<"$states")" = 1 ] && grep -q COMPLETED <<<"$states" || exit 1

# 6. One machine, and the byte comparison.
name=$(basename "$(dirname "$(dirname "$(eval echo "${submit#bash }")")")")
t3=$(date +%s.%N)
"$bin" compare "$scene" --quiet --out "$tmp/single" >/dev/null
say "single-machine compare: $(since "$t3") s"
say "$same $tmp/single/$name/compare $tmp/cluster/$name/compare"
if "$same" "$tmp/single/$name/compare" "$tmp/cluster/$name/compare"; then
    ok=1
    say "PASS: Slurm's merged comparison of $scene ($tasks shards) is the single-machine one"
else
    say "FAIL: the merged comparison differs"
    exit 1
fi
