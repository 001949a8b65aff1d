#!/bin/bash
# Submit a sweep to SLURM: one array task per run (scripts/slurm/sweep.sbatch), then, once every
# task has ended (afterany: finished, failed or cancelled), an aggregation job that merges the runs
# and writes the tables (and, with FIGURES=1, the figures).
#
# Usage: scripts/slurm/submit.sh CONFIG [OUT]
#   CONFIG  a sweep file, e.g. configs/sweeps/paper.toml (960 runs) or configs/sweeps/smoke.toml
#   OUT     directory for the run directories (default results/runs); logs go to OUT/slurm/logs/
#
# Environment (all optional):
#   MAX_CONCURRENT  at most this many array tasks at once (the array's %N; default 100)
#   RESULTS         merged results directory (default: the parent of OUT, so results/runs -> results)
#   FIGURES=1       also run scripts/figures.py on RESULTS in the aggregation job
#   PYTHON          the Python for figures (default .venv-figures/bin/python if present, else python3)
#   SBATCH_ARGS     extra sbatch options for both jobs, e.g. "--partition=cpu --account=mylab"
#   AGGREGATE_MEM, AGGREGATE_TIME   the aggregation job's limits (default 4G, 01:00:00)
#   EXTEND_FROM     run directories of this sweep trained with a lower max_updates: each new run
#                   continues from its counterpart there (`trainer --extend-from`)
#
# Prints the job ids as `array_job=ID` and `aggregate_job=ID` (last two lines of stdout).
# Resubmitting the same CONFIG and OUT is safe: finished runs are skipped by their tasks, unfinished
# ones resume from their checkpoints.
set -euo pipefail

if [ $# -lt 1 ] || [ $# -gt 2 ]; then
    sed -n '2,/^set -euo/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//' >&2
    exit 2
fi

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
abspath() { case $1 in /*) printf '%s\n' "$1" ;; *) printf '%s\n' "$PWD/$1" ;; esac; }

config=$(abspath "$1")
out=$(abspath "${2:-results/runs}")
results=$(abspath "${RESULTS:-$(dirname "$out")}")
cap=${MAX_CONCURRENT:-100}
figures=${FIGURES:-0}
read -r -a extra <<<"${SBATCH_ARGS:-}"
if [ -z "${PYTHON:-}" ]; then
    if [ -x "$repo/.venv-figures/bin/python" ]; then PYTHON="$repo/.venv-figures/bin/python"; else PYTHON=python3; fi
fi

[ -f "$config" ] || { echo "submit.sh: no sweep file $config" >&2; exit 2; }
case $cap in '' | *[!0-9]* | 0) echo "submit.sh: MAX_CONCURRENT must be a positive integer, not '$cap'" >&2; exit 2 ;; esac
command -v sbatch >/dev/null || { echo "submit.sh: sbatch not found (is SLURM installed here?)" >&2; exit 2; }

# 1. Build the release binaries once, here, not per task, with whole-program optimisation
#    (scripts/lib/optimised_build.sh: 3-4 % less time per update, identical results).
echo "submit.sh: building the release binaries (fat LTO; the first build takes a while)" >&2
source "$repo/scripts/lib/optimised_build.sh"
(cd "$repo" && optimised_build "$repo/target/optimised" --quiet -p trainer -p analysis)

# 2. Snapshot them next to the runs, so rebuilding the checkout while the sweep is queued cannot
#    change the binary under pending or requeued tasks. Copy then rename: a binary still running
#    from an earlier submission keeps its old file.
bin="$out/slurm/bin"
logs="$out/slurm/logs"
mkdir -p "$bin" "$logs"
for exe in trainer analysis; do
    cp "$repo/target/optimised/release/$exe" "$bin/.$exe.$$"
    mv -f "$bin/.$exe.$$" "$bin/$exe"
done

# 3. Size the array from the sweep's own list: one stdout line per run.
runs=$("$bin/trainer" sweep --config "$config" --list | wc -l)
if [ "$runs" -lt 1 ]; then
    echo "submit.sh: $config lists no runs" >&2
    exit 1
fi
name=$(basename "$config" .toml)
echo "submit.sh: $config: $runs runs, at most $cap at once; runs in $out, merged results in $results" >&2

# 4. The array: task N runs the N-th listed run.
array_job=$(sbatch --parsable "${extra[@]}" \
    --job-name="bm-$name" \
    --array="0-$((runs - 1))%$cap" \
    --output="$logs/%x_%A_%a.out" \
    "$repo/scripts/slurm/sweep.sbatch" "$config" "$out" "$bin/trainer" \
    ${EXTEND_FROM:+"$(abspath "$EXTEND_FROM")"})
array_job=${array_job%%;*}

# 5. The aggregation, after every task has ended however it ended (merge reports missing runs).
# Quoted for /bin/sh, which runs --wrap commands: 'text', with ' written as '\''.
sq() { printf "'%s'" "$(printf '%s' "$1" | sed "s/'/'\\\\''/g")"; }
aggregate="set -eu; $(sq "$bin/analysis") merge $(sq "$out") --out $(sq "$results") --sweep $(sq "$config")"
aggregate+=" && $(sq "$bin/analysis") table $(sq "$results") --sweep $(sq "$config")"
if [ "$figures" = 1 ]; then
    aggregate+=" && $(sq "$PYTHON") $(sq "$repo/scripts/figures.py") --results $(sq "$results")"
fi
aggregate_job=$(sbatch --parsable "${extra[@]}" \
    --job-name="bm-$name-aggregate" \
    --dependency="afterany:$array_job" \
    --ntasks=1 --cpus-per-task=1 \
    --mem="${AGGREGATE_MEM:-4G}" --time="${AGGREGATE_TIME:-01:00:00}" \
    --output="$logs/%x_%j.out" \
    --wrap="$aggregate")
aggregate_job=${aggregate_job%%;*}

echo "submit.sh: submitted array job $array_job ($runs tasks) and aggregation job $aggregate_job" >&2
echo "submit.sh: follow with: squeue -j $array_job,$aggregate_job; logs in $logs" >&2
echo "array_job=$array_job"
echo "aggregate_job=$aggregate_job"
