#!/usr/bin/env bash
# The reduced sweep of issue 8 (configs/sweeps/reduced.toml, 96 runs) on this machine, across
# working sessions, and the collection of its results into results/reduced/.
#
#   scripts/reduced_sweep.sh start     # snapshot the release binaries, then run/resume the sweep in the background
#   scripts/reduced_sweep.sh stop [WHY] # stop it (runs keep their checkpoints), logged in sessions.log
#   scripts/reduced_sweep.sh status    # runs per status, time used so far
#   scripts/reduced_sweep.sh collect   # merge into results/reduced, tables, figures, docs/reproduction.md
#   scripts/reduced_sweep.sh preview [DIR]  # the same from the runs finished so far, into DIR
#                                      # (default /tmp/reduced-preview), nothing in the checkout
#
# The sweep lives outside the checkout (SWEEP_DIR, default /work/sweeps/reduced), so a new checkout
# of the repository does not lose it, and it always runs the binary snapshotted at its first start
# (SWEEP_DIR/bin, commit in SWEEP_DIR/COMMIT), so every run of the sweep is trained by the same
# code. `start` again after an interruption resumes: finished runs are skipped, unfinished ones
# continue from their checkpoints. Delete SWEEP_DIR/bin to re-snapshot from the current checkout.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
sweep_dir=${SWEEP_DIR:-/work/sweeps/reduced}
config=configs/sweeps/reduced.toml
jobs=${JOBS:-2}

# collect_into OUT DOC: merge the sweep's runs into OUT, the tables, the figures, the report DOC.
collect_into() {
    local out=$1 doc=$2
    mkdir -p "$out"
    "$sweep_dir/bin/analysis" merge "$sweep_dir/runs" --out "$out" --sweep "$sweep_dir/reduced.toml"
    "$sweep_dir/bin/analysis" table "$out" --sweep "$sweep_dir/reduced.toml"
    cp "$sweep_dir/runs.tsv" "$out/runs.tsv"
    local python=${PYTHON:-$root/.venv-figures/bin/python}
    "$python" scripts/figures.py --results "$out"
    "$python" scripts/reproduction.py --results "$out" --out "$doc" \
        --runs "$out/runs.tsv" --sweep "$config" --figures "$out/figures" \
        --trained-by "$(cat "$sweep_dir/COMMIT")"
}

case "${1:-}" in
start)
    mkdir -p "$sweep_dir/bin"
    if [ ! -x "$sweep_dir/bin/trainer" ]; then
        cargo build --release -p trainer -p analysis
        cp target/release/trainer target/release/analysis "$sweep_dir/bin/"
        git rev-parse HEAD > "$sweep_dir/COMMIT"
        cp "$config" "$sweep_dir/reduced.toml"
        date -u +%s > "$sweep_dir/started_epoch"
    fi
    if ! cmp -s "$config" "$sweep_dir/reduced.toml"; then
        echo "error: $config differs from the sweep's snapshot $sweep_dir/reduced.toml" >&2
        exit 2
    fi
    "$sweep_dir/bin/trainer" sweep --config "$sweep_dir/reduced.toml" --list > "$sweep_dir/runs.tsv" 2>/dev/null
    echo "$(date -u +%FT%TZ) start (commit $(cat "$sweep_dir/COMMIT"))" >> "$sweep_dir/sessions.log"
    cd "$sweep_dir"
    nohup ./bin/trainer sweep --config reduced.toml --jobs "$jobs" --out "$sweep_dir/runs" \
        >> "$sweep_dir/sweep.log" 2>&1 &
    echo "sweep running in the background (pid $!); log: $sweep_dir/sweep.log"
    ;;
stop)
    # SIGTERM to the sweep and its workers: each run keeps its last checkpoint; `start` resumes.
    if pkill -TERM -f "$sweep_dir/bin/trainer sweep|\./bin/trainer sweep --config reduced.toml"; then
        echo "$(date -u +%FT%TZ) stopped (${2:-by hand})" >> "$sweep_dir/sessions.log"
        echo "sweep stopped"
    else
        echo "no sweep running"
    fi
    ;;
status)
    total=$(wc -l < "$sweep_dir/runs.tsv")
    echo "runs in the sweep: $total"
    for status in done early_stopped diverged running; do
        n=$( (grep -lx "$status" "$sweep_dir"/runs/*/status 2>/dev/null || true) | wc -l)
        echo "  $status: $n"
    done
    started=$( (ls -d "$sweep_dir"/runs/*/ 2>/dev/null || true) | wc -l)
    echo "  not started: $((total - started))"
    cat "$sweep_dir/sessions.log" 2>/dev/null || true
    ;;
collect)
    collect_into "$root/results/reduced" docs/reproduction.md
    ;;
preview)
    collect_into "${2:-/tmp/reduced-preview}" "${2:-/tmp/reduced-preview}/reproduction.md"
    ;;
*)
    sed -n '2,17p' "$0"
    exit 2
    ;;
esac
