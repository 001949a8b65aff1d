#!/usr/bin/env bash
# Check that a sweep landed in the repository (scripts/long_sweep.sh NAME land) resumes from a
# fresh clone, so that a new checkout never trains a landed run again: in a `git clone` of this
# checkout's HEAD, in an empty temporary directory with nothing beside it,
#   1. `trainer sweep --config configs/sweeps/NAME.toml --out results/NAME/runs --status` lists every
#      run of results/NAME/trained_by.tsv as finished, every landed unfinished run as resuming from
#      its checkpoint, and no run as incomplete, conflicting or unreadable;
#   2. `trainer sweep --index I` of every finished run (the resume path of every mode) trains
#      nothing: each exits 0 and the clone's tree is unchanged afterwards (git status is clean).
# Prints one line per check and "check_landed_sweep: N passed, N failed"; exits non-zero on a
# failure. Without landed runs it says so and passes.
# Usage: bash scripts/check_landed_sweep.sh NAME   (from anywhere; the clone builds into this
# checkout's target directory, or CARGO_TARGET_DIR, so only changed crates rebuild). Cargo names
# a workspace crate's artifacts without its path, so the clone's build replaces the checkout's:
# build or test nothing in this checkout while it runs, or give it its own CARGO_TARGET_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
name=${1:?usage: check_landed_sweep.sh NAME}
landed=results/$name
if [ ! -s "$landed/trained_by.tsv" ]; then
    echo "check_landed_sweep: no finished runs landed in $landed; nothing to check"
    exit 0
fi
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$root/target}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
git clone --quiet "$root" "$TMP/clone"
cd "$TMP/clone"

source "$root/scripts/lib/checks.sh"

cargo build --release --quiet -p trainer
trainer=$CARGO_TARGET_DIR/release/trainer
sweep=configs/sweeps/$name.toml
"$trainer" sweep --config "$sweep" --out "$landed/runs" --status > "$TMP/status.tsv" 2> "$TMP/status.err"
cat "$TMP/status.err"

finished=$(cut -f1 "$landed/trained_by.tsv" | sort)
status=0
for id in $finished; do
    grep -q "	$id	finished (" "$TMP/status.tsv" || { echo "  not finished: $id"; status=1; }
done
check "every run of trained_by.tsv ($(echo "$finished" | wc -w)) is listed as finished" "$status"

status=0
for dir in "$landed"/runs/*/; do
    id=$(basename "$dir")
    grep -q "^$id	" "$landed/trained_by.tsv" && continue
    grep -q "	$id	resumes from its checkpoint$" "$TMP/status.tsv" || { echo "  landed but neither finished nor resumable: $id"; status=1; }
done
check "every landed unfinished run resumes from its checkpoint" "$status"

status=0
grep -E "	(incomplete|conflict|unreadable)" "$TMP/status.tsv" && status=1
check "no run is incomplete, conflicting or unreadable" "$status"

status=0
for id in $finished; do
    index=$(grep "	$id	" "$TMP/status.tsv" | cut -f1)
    "$trainer" sweep --config "$sweep" --index "$index" --out "$landed/runs" > /dev/null 2>> "$TMP/index.err" ||
        { echo "  sweep --index $index failed"; status=1; }
done
check "sweep --index of every finished run exits 0" "$status"
status=0
grep -q "update 0 val" "$TMP/index.err" && { echo "  a finished run was trained again"; status=1; }
changes=$(git status --porcelain --untracked-files=all)
[ -z "$changes" ] || { echo "$changes" | head; status=1; }
check "no finished run was trained again, the clone is unchanged" "$status"

finish_checks check_landed_sweep
