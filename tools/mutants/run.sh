#!/usr/bin/env bash
# Mutation testing of the scoring and statistics code (issue 33 item 5), resumable.
#
#     bash tools/mutants/run.sh src/compare/stats.rs [more files]
#
# installs cargo-mutants (pinned) if missing, then mutates each file in place in a scratch
# worktree (so the checkout and its target/ are untouched) with the `mutants` profile, and
# tests each mutant with the correctness tests only (the library's unit tests with the score
# harness, or with the fits and their coverage for src/fit; never the goldens, which any
# change breaks). Results
# go to tools/mutants/<file>/ (caught.txt, missed.txt, timeout.txt, unviable.txt); a second
# run on the same file skips the mutants already caught (--iterate), so a long file can be
# done over several sittings. A missed mutant is a missing test, or is listed as equivalent
# with its reason in tools/mutants/equivalent.md.
#
# Cost: about 40-60 s a mutant on 2 cores (one incremental build of the crate at opt-level 1
# and its tests); the whole scope is about 1900 mutants (see BENCHMARKS.md).
set -euo pipefail
version=27.1.0
root=$(git rev-parse --show-toplevel)
if ! cargo mutants --version 2>/dev/null | grep -q "$version"; then
    cargo install cargo-mutants --locked --version "$version"
fi
[ $# -ge 1 ] || { echo "usage: tools/mutants/run.sh FILE..." >&2; exit 2; }
scratch=${SILOFLOW_MUTANTS_TREE:-$root/../siloflow-mutants}
if [ ! -d "$scratch" ]; then
    git -C "$root" worktree add --detach "$scratch" HEAD
fi
git -C "$scratch" checkout --quiet --detach "$(git -C "$root" rev-parse HEAD)"
for file in "$@"; do
    [ -f "$root/$file" ] || { echo "mutants: $file: no such file" >&2; exit 2; }
    slug=$(echo "$file" | sed 's|^src/||; s|/|-|g; s|\.rs$||')
    results=$root/tools/mutants/$slug
    mkdir -p "$results"
    out=$scratch/target/mutants-out/$slug
    mkdir -p "$out/mutants.out"
    # --iterate reads the previous outcomes from the output folder.
    for f in caught.txt missed.txt timeout.txt unviable.txt; do
        if [ -f "$results/$f" ]; then cp "$results/$f" "$out/mutants.out/$f"; fi
    done
    # The correctness tests of the file's part: the fits' for src/fit, the score harness's
    # for the scores; the library's unit tests for all.
    # stats.rs has exact unit tests of every function, so its mutants build only the library.
    case $file in
        src/fit/*) tests=(--lib --test fit --test fit_coverage) ;;
        src/compare/stats.rs) tests=(--lib) ;;
        *) tests=(--lib --test score_harness) ;;
    esac
    status=0
    (cd "$scratch" && nice cargo mutants --in-place --iterate --profile mutants -f "$file" \
        --timeout 300 --output "$out" -- "${tests[@]}") || status=$?
    # 2: some mutants missed, 3: some timed out; anything else is the run's own failure.
    case $status in 0|2|3) ;; *) echo "mutants: $file: cargo mutants exited $status" >&2; exit 1;; esac
    # Merged with the earlier sittings: caught ever, and missed or timed out and not caught since.
    new=$out/mutants.out
    # A file missing on the first sitting is no outcome (cat would fail the pipe under pipefail).
    outcomes() { for f in "$@"; do [ ! -f "$f" ] || cat "$f"; done; }
    # An --iterate sitting lists only what it tested; what it skipped as caught before is in
    # previously_caught.txt.
    outcomes "$results/caught.txt" "$new/caught.txt" "$new/previously_caught.txt" \
        | sort -u > "$results/caught.new"
    mv "$results/caught.new" "$results/caught.txt"
    for f in missed.txt timeout.txt unviable.txt; do
        outcomes "$results/$f" "$new/$f" | sort -u | grep -vxF -f "$results/caught.txt" \
            > "$results/$f.new" || true
        mv "$results/$f.new" "$results/$f"
    done
    # Outcomes of mutants the current code no longer has (a refactor moved or removed the
    # line) are dropped: the lists always describe this code's mutants.
    current=$out/current.txt
    (cd "$scratch" && cargo mutants --list -f "$file") > "$current"
    for f in caught.txt missed.txt timeout.txt unviable.txt; do
        grep -xF -f "$current" "$results/$f" > "$results/$f.new" || true
        mv "$results/$f.new" "$results/$f"
    done
    echo "$file: caught $(wc -l < "$results/caught.txt" 2>/dev/null || echo 0)," \
        "missed $(wc -l < "$results/missed.txt" 2>/dev/null || echo 0)," \
        "of $(wc -l < "$current")"
done
