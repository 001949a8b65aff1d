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
#   scripts/reduced_sweep.sh verify    # issue 8's proof (scripts/check_reduced_results.sh): `analysis
#                                      # table` regenerates the committed tables byte for byte, and the
#                                      # report's own command regenerates docs/reproduction.md
#   scripts/reduced_sweep.sh rebuild WHY  # (sweep stopped) train the rest with a new snapshot of
#                                      # the current checkout; see below
#
# The sweep lives outside the checkout (SWEEP_DIR, default /work/sweeps/reduced), so a new checkout
# of the repository does not lose it, and it runs the binary snapshotted at its start (SWEEP_DIR/bin,
# commit in SWEEP_DIR/COMMIT). `start` again after an interruption resumes: finished runs are
# skipped, unfinished ones continue from their checkpoints, with the same binary.
#
# Every run is trained by exactly one build, recorded in SWEEP_DIR/trained_by.tsv (run id, commit;
# copied into the results by `collect`). `rebuild` switches the rest of the sweep to a new build (a
# faster one, say) without mixing builds within a run: it records each finished run with the
# commit that trained it, deletes the unfinished runs (named in sessions.log; they are trained
# again from the start), keeps the old binary as SWEEP_DIR/bin-<commit>, and snapshots the current
# checkout, which must be committed and clean.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
sweep_dir=${SWEEP_DIR:-/work/sweeps/reduced}
config=configs/sweeps/reduced.toml
jobs=${JOBS:-2}

# collect_into OUT DOC: merge the sweep's runs into OUT, the tables, the figures, the report DOC.
# Merging and tables use the checkout's analysis (not the sweep's snapshot), and the tables are made
# exactly as `cargo run --release -p analysis -- table OUT` makes them, so that command regenerates
# them byte for byte (the merge, given the sweep, prints the runs it misses).
collect_into() {
    local out=$1 doc=$2
    mkdir -p "$out"
    cargo build --release --quiet -p analysis
    target/release/analysis merge "$sweep_dir/runs" --out "$out" --sweep "$sweep_dir/reduced.toml"
    target/release/analysis table "$out"
    cp "$sweep_dir/runs.tsv" "$out/runs.tsv"
    record_finished
    cp "$sweep_dir/trained_by.tsv" "$out/trained_by.tsv"
    local python=${PYTHON:-$root/.venv-figures/bin/python}
    # every run's evaluation trials are ~12 MB in all; keep the few runs the figures draw
    "$python" scripts/trim_trajectories.py --results "$out"
    "$python" scripts/figures.py --results "$out"
    "$python" scripts/reproduction.py --results "$out" --out "$doc" \
        --runs "$out/runs.tsv" --sweep "$config" --figures "$out/figures" \
        --trained-by "$out/trained_by.tsv"
}

# The sweep's workers (and its parent), by command line.
sweep_pattern="$sweep_dir/bin/trainer sweep|\./bin/trainer sweep --config reduced.toml"

# record_finished: append every finished run not yet in trained_by.tsv, with the current build.
record_finished() {
    local ledger="$sweep_dir/trained_by.tsv" commit status dir id
    commit=$(cat "$sweep_dir/COMMIT")
    touch "$ledger"
    for status in "$sweep_dir"/runs/*/status; do
        [ -e "$status" ] || continue
        case "$(cat "$status")" in
        done | early_stopped | diverged) ;;
        *) continue ;;
        esac
        dir=$(dirname "$status")
        id=$(basename "$dir")
        grep -q "^$id	" "$ledger" || printf '%s\t%s\n' "$id" "$commit" >> "$ledger"
    done
}

# log_last_alive: a sweep killed from outside (a working session's end) logs nothing; its last
# heartbeat says when it was last alive, so sessions.log keeps every interval the sweep ran.
log_last_alive() {
    if [ -s "$sweep_dir/last_alive" ] && ! pgrep -f "$sweep_pattern" > /dev/null; then
        echo "$(cat "$sweep_dir/last_alive") last alive (heartbeat; the sweep ended then)" \
            >> "$sweep_dir/sessions.log"
        rm -f "$sweep_dir/last_alive"
    fi
}

# running_time: the hours the sweep has run, summed over the intervals in sessions.log. An interval
# opens at "start" and closes at "stopped", "exited", "last alive" or the next "start" (then the
# sweep was killed at an unlogged time, before the heartbeat existed, and the sum is an upper
# bound); pauses (SIGSTOP) are subtracted; an interval still open ends now, or at the last heartbeat.
running_time() {
    local end
    if pgrep -f "$sweep_pattern" > /dev/null; then
        end=$(date -u +%FT%TZ)
    else
        end=$(cat "$sweep_dir/last_alive" 2> /dev/null || true)
    fi
    { cat "$sweep_dir/sessions.log"; [ -n "$end" ] && echo "$end end"; } | while read -r stamp event _; do
        echo "$(date -u -d "$stamp" +%s) $event"
    done | awk '
        $2 == "start" { if (open) { total += $1 - opened; unclosed++ } open = 1; opened = $1; first = first ? first : $1 }
        $2 == "stopped" || $2 == "exited" || $2 == "last" || $2 == "end" { if (open) total += $1 - opened; open = 0; last = $1 }
        $2 == "paused" { paused_at = $1 }
        $2 == "resumed" { total -= $1 - paused_at }
        END {
            bound = unclosed ? "at most " : ""
            printf "  the sweep has run %s%.2f h since its first start, %.2f h ago", bound, total / 3600, (last - first) / 3600
            if (unclosed) printf " (%d interval(s) end at an unlogged time, taken up to the next start)", unclosed
            printf "\n"
        }'
}

case "${1:-}" in
start)
    mkdir -p "$sweep_dir/bin"
    if [ ! -x "$sweep_dir/bin/trainer" ]; then
        cargo build --release -p trainer -p analysis
        cp target/release/trainer target/release/analysis "$sweep_dir/bin/"
        git rev-parse HEAD > "$sweep_dir/COMMIT"
        [ -e "$sweep_dir/reduced.toml" ] || cp "$config" "$sweep_dir/reduced.toml"
        [ -e "$sweep_dir/started_epoch" ] || date -u +%s > "$sweep_dir/started_epoch"
    fi
    # The checkout's sweep file must name the same runs as the sweep's copy (comments may differ).
    if ! cmp -s <("$sweep_dir/bin/trainer" sweep --config "$config" --list 2> /dev/null) \
        <("$sweep_dir/bin/trainer" sweep --config "$sweep_dir/reduced.toml" --list 2> /dev/null); then
        echo "error: $config names other runs than the sweep's copy $sweep_dir/reduced.toml" >&2
        exit 2
    fi
    "$sweep_dir/bin/trainer" sweep --config "$sweep_dir/reduced.toml" --list > "$sweep_dir/runs.tsv" 2>/dev/null
    log_last_alive
    echo "$(date -u +%FT%TZ) start (commit $(cat "$sweep_dir/COMMIT"))" >> "$sweep_dir/sessions.log"
    cd "$sweep_dir"
    nohup ./bin/trainer sweep --config reduced.toml --jobs "$jobs" --out "$sweep_dir/runs" \
        >> "$sweep_dir/sweep.log" 2>&1 &
    pid=$!
    # The heartbeat; when the sweep exits on its own (all runs finished), it logs the exit.
    nohup bash -c "while kill -0 $pid 2> /dev/null; do date -u +%FT%TZ > '$sweep_dir/last_alive'; sleep 60; done
        if [ -e '$sweep_dir/last_alive' ]; then
            echo \"\$(date -u +%FT%TZ) exited (the sweep process ended by itself)\" >> '$sweep_dir/sessions.log'
            rm -f '$sweep_dir/last_alive'
        fi" > /dev/null 2>&1 &
    echo "sweep running in the background (pid $pid); log: $sweep_dir/sweep.log"
    ;;
stop)
    # SIGTERM to the sweep and its workers: each run keeps its last checkpoint; `start` resumes.
    if pkill -TERM -f "$sweep_pattern"; then
        rm -f "$sweep_dir/last_alive"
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
    # Time left at the running runs' recent pace: their "update U ... S s" log lines over the last
    # ~500 updates give seconds per update; the updates left are the running runs' rest plus a full
    # cap per run not started.
    cap=$(sed -n 's/^max_updates = \([0-9]*\)$/\1/p' "$sweep_dir/reduced.toml")
    running=$( (grep -lx running "$sweep_dir"/runs/*/status 2>/dev/null || true) | xargs -r -n1 dirname | xargs -r -n1 basename)
    awk -v cap="$cap" -v jobs="$jobs" -v not_started="$((total - started))" -v running="$running" '
        BEGIN { n = split(running, ids, "\n"); for (i = 1; i <= n; i++) if (ids[i] != "") want[ids[i] ":"] = 1 }
        $1 in want && $2 == "update" && $NF == "s" {
            m = ++count[$1]; u[$1, m] = $3; t[$1, m] = $(NF - 1)
        }
        END {
            left = not_started * cap; rate = 0; k = 0
            for (id in count) {
                m = count[id]; first = (m > 10) ? m - 10 : 1
                if (m < 2 || u[id, m] <= u[id, first]) continue
                left += cap - u[id, m]; rate += (t[id, m] - t[id, first]) / (u[id, m] - u[id, first]); k++
            }
            if (k == 0) { print "  time left: unknown (no run is training)"; exit }
            rate /= k
            printf "  time left: ~%.1f h at %.3f s per update on %d job(s) (%d updates)\n", left * rate / jobs / 3600, rate, jobs, left
        }' "$sweep_dir/sweep.log"
    running_time
    cat "$sweep_dir/sessions.log" 2>/dev/null || true
    ;;
rebuild)
    if pgrep -f "$sweep_pattern" > /dev/null; then
        echo "error: the sweep is running; stop it first ($0 stop)" >&2
        exit 2
    fi
    if [ -n "$(git status --porcelain)" ]; then
        echo "error: the checkout has uncommitted changes; the new build must be a commit" >&2
        exit 2
    fi
    record_finished
    old=$(cat "$sweep_dir/COMMIT")
    discarded=""
    for dir in "$sweep_dir"/runs/*/; do
        id=$(basename "$dir")
        if ! grep -q "^$id	" "$sweep_dir/trained_by.tsv"; then
            rm -rf "$dir"
            discarded="$discarded $id"
        fi
    done
    mv "$sweep_dir/bin" "$sweep_dir/bin-${old:0:12}"
    finished=$(wc -l < "$sweep_dir/trained_by.tsv")
    echo "$(date -u +%FT%TZ) rebuild (${2:-by hand}): $finished finished runs recorded in trained_by.tsv (build $old, kept in bin-${old:0:12}); unfinished runs deleted, to be trained again by the new build:${discarded:- none}" >> "$sweep_dir/sessions.log"
    echo "recorded $finished finished runs; deleted:${discarded:- none}; now run: $0 start"
    ;;
collect)
    log_last_alive
    collect_into "$root/results/reduced" docs/reproduction.md
    ;;
verify)
    # The proof, run as CI runs it: the tables and docs/reproduction.md regenerate byte for byte.
    bash scripts/check_reduced_results.sh
    ;;
preview)
    collect_into "${2:-/tmp/reduced-preview}" "${2:-/tmp/reduced-preview}/reproduction.md"
    ;;
*)
    sed -n '2,/^set -euo/p' "$0" | sed '$d'
    exit 2
    ;;
esac
