#!/usr/bin/env python3
"""Interleaved timing of two siloflow binaries on the same cases (issue 35, the regression guard).

Runs every case with the baseline binary and the candidate binary alternately (A B A B ...),
`--pairs` pairs, and prints per case the CPU seconds (user + system of the child, from
getrusage, so a busy machine's other work is not counted as ours) and wall seconds of each,
and the ratio candidate / baseline: the median of the per-pair ratios and their range. A
pair's two runs are adjacent in time, so slow drift of the machine's load cancels in the
ratio; the order inside a pair alternates so that neither binary always runs second.

Cases are `NAME=ARGS` (ARGS split on spaces, run as `BINARY ARGS`), or a scene path, which
means `run SCENE --quiet --out TMP` (each run into a fresh temporary folder, removed after).

A case either binary cannot run (an old binary refusing a newer scene field, say) is reported
and passed over. Exit status: 125 when the candidate could not run some case (bisect's
"skip"), else 1 with `--fail-above R` when some case's median ratio exceeds R (for `git
bisect run`, where a bad commit must exit 1..124), else 0.

Standard library only (runs on any CPython 3.8+).
"""

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time


def run_once(binary, args, scene_out):
    """Runs one case once; returns (cpu seconds, wall seconds) or None if it failed."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    out_dir = None
    argv = [binary] + args
    if scene_out:
        out_dir = tempfile.mkdtemp(prefix="siloflow-regress-")
        argv = [binary, "run", args[0], "--quiet", "--out", out_dir]
    try:
        done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    finally:
        if out_dir:
            shutil.rmtree(out_dir, ignore_errors=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        sys.stderr.write(
            f"{binary} {' '.join(args)}: exit {done.returncode}: "
            f"{done.stderr.decode(errors='replace').strip()[:300]}\n"
        )
        return None
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def parse_case(text):
    if "=" in text:
        name, args = text.split("=", 1)
        return name, args.split(), False
    return os.path.basename(text), [text], True


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--baseline", required=True, help="the earlier binary")
    p.add_argument("--candidate", required=True, help="the binary under test")
    p.add_argument("--pairs", type=int, default=3, help="A/B pairs per case (default 3)")
    p.add_argument("--fail-above", type=float, default=None, help="exit 1 if a median ratio exceeds this")
    p.add_argument("--csv", default=None, help="also write every run as CSV here")
    p.add_argument("cases", nargs="+")
    a = p.parse_args()
    rows = []
    worst = 0.0
    failed = set()
    print(f"{'case':32} {'base cpu s':>11} {'cand cpu s':>11} {'ratio':>7} {'range':>15}  wall ratio")
    for text in a.cases:
        name, args, scene = parse_case(text)
        base, cand = [], []
        case_failed = None
        for pair in range(a.pairs):
            order = [("base", a.baseline), ("cand", a.candidate)]
            if pair % 2 == 1:
                order.reverse()
            for who, binary in order:
                got = run_once(binary, args, scene)
                if got is None:
                    failed.add(who)
                    case_failed = who
                    break
                (base if who == "base" else cand).append(got)
                rows.append((name, pair, who, got[0], got[1]))
            if case_failed:
                break
        if case_failed:
            who = "candidate" if case_failed == "cand" else "baseline"
            print(f"{name:32} not timed: the {who} cannot run it (above)", flush=True)
            continue
        ratios = [c[0] / b[0] for b, c in zip(base, cand)]
        walls = [c[1] / b[1] for b, c in zip(base, cand)]
        med = statistics.median(ratios)
        worst = max(worst, med)
        print(
            f"{name:32} {statistics.median(x[0] for x in base):11.3f} "
            f"{statistics.median(x[0] for x in cand):11.3f} {med:7.3f} "
            f"{min(ratios):7.3f}-{max(ratios):<7.3f}  {statistics.median(walls):.3f}",
            flush=True,
        )
    if a.csv:
        with open(a.csv, "w") as f:
            f.write("case,pair,binary,cpu_s,wall_s\n")
            for r in rows:
                f.write(f"{r[0]},{r[1]},{r[2]},{r[3]:.6f},{r[4]:.6f}\n")
    if "cand" in failed:
        return 125
    if a.fail_above is not None and worst > a.fail_above:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
