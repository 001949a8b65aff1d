#!/usr/bin/env bash
# A sweep that outlives working sessions and machines: configs/sweeps/NAME.toml trained in the
# background on this machine, its progress landed in the repository as it goes, so that a fresh
# clone on another machine resumes it where the last commit left it.
#
#   scripts/long_sweep.sh NAME start      # resume (or begin) the sweep in the background
#   scripts/long_sweep.sh NAME stop [WHY] # stop it (runs keep their checkpoints), logged
#   scripts/long_sweep.sh NAME status     # runs per status, time used, time left
#   scripts/long_sweep.sh NAME land [--checkpoints]
#                                         # copy the finished runs into results/NAME/runs/ and
#                                         # commit them (with --checkpoints also the unfinished
#                                         # runs' latest checkpoints: do it before work stops);
#                                         # landed runs that differ from the working copy are
#                                         # landed again, other changes it did not write (and a
#                                         # detached HEAD) are refused
#   scripts/long_sweep.sh NAME collect    # merge results/NAME/runs into results/NAME: tables,
#                                         # verdicts, figures (for `regime` its figures only), then
#                                         # every generated page from the committed files
#                                         # (`analysis report`: docs/reproduction.md, docs/regime.md…)
#   scripts/long_sweep.sh NAME preview [DIR]  # the same from the runs finished so far, into DIR
#                                         # (default /tmp/NAME-preview) with its reproduction page
#                                         # DIR/report.md, nothing in the checkout
#   scripts/long_sweep.sh NAME rebuild WHY    # (stopped) train the rest with a new build, below
#
# Where things live:
# - The working copy: SWEEP_DIR (default /work/sweeps/NAME), outside the checkout so that a new
#   checkout on the same machine loses nothing: bin/ (the snapshotted binaries), runs/ (the
#   trainer's --out), sweep.log, runs.tsv (`trainer sweep --list`), last_alive (a heartbeat).
# - The landed copy, in the repository: results/NAME/runs/<run_id>/ holds each finished run's
#   config.toml, status, metrics.parquet, curves.parquet, best.safetensors (and extended_from if
#   any; trajectories.parquet only for the runs the figures draw), and after `land --checkpoints`
#   each unfinished run's config.toml, status and checkpoint.safetensors. It is a directory that
#   `trainer sweep --out` resumes from: finished runs are skipped, unfinished ones continue from the
#   landed checkpoint. Beside it: build_commit (the build that trains the sweep now),
#   trained_by.tsv (run id, commit: the one build that trained each finished run) and
#   sessions.log (every start, stop, pause and heartbeat-detected end).
#
# `start` on a machine without SWEEP_DIR (a fresh clone) seeds it from the landed copy and builds
# the binaries of build_commit from `git archive` (so every run is trained by one build from its
# first update to its last, across machines), then runs `trainer sweep --jobs JOBS`. On a machine
# that still has SWEEP_DIR, landed runs it lacks (or holds unfinished) are copied in first.
# A sweep that has never started takes the current checkout (committed and clean) as its build.
#
# A set collected from other sweeps, never trained as one: configs/sweeps/NAME.parts lists its
# parts (sweep names, one a line) and configs/sweeps/NAME.toml names exactly their runs (a cargo
# test checks it). Only `status`, `collect` and `preview` apply to it; they read each part's landed
# runs, results/PART/runs, in place (nothing is copied), and its trained_by.tsv is the parts' ledgers.
#
# `rebuild WHY` switches the rest of a stopped sweep to the current checkout (committed and clean):
# it records the finished runs with their build, deletes the unfinished ones (here and landed; they
# are trained again from the start) and makes HEAD the build. EXTEND_FROM=DIR with `start` passes
# --extend-from DIR (runs of the same configs trained to a lower cap continue from there).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

usage() {
    sed -n '2,/^set -euo/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'
    exit 2
}
[ $# -ge 2 ] || usage
name=$1
command=$2
shift 2
config=configs/sweeps/$name.toml
[ -e "$config" ] || { echo "error: no sweep file $config" >&2; exit 2; }
sweep_dir=${SWEEP_DIR:-/work/sweeps/$name}
landed=results/$name
parts=()
if [ -e "configs/sweeps/$name.parts" ]; then
    mapfile -t parts < <(sed -e 's/#.*//' -e 's/[[:space:]]//g' "configs/sweeps/$name.parts" | grep -v '^$')
    for part in "${parts[@]}"; do
        [ -e "configs/sweeps/$part.toml" ] || { echo "error: configs/sweeps/$name.parts names $part, which has no sweep file" >&2; exit 2; }
    done
    case "$command" in
    status | collect | preview) ;;
    *)
        echo "error: $name is collected from the sweeps ${parts[*]} (configs/sweeps/$name.parts), never trained as one; run \`$0 PART $command\` for each part" >&2
        exit 2
        ;;
    esac
fi
jobs=${JOBS:-2}
target=${CARGO_TARGET_DIR:-$root/target}
source "$root/scripts/lib/optimised_build.sh"
# The sweep's workers (and its parent), by command line.
sweep_pattern="$sweep_dir/bin/trainer sweep"

running() { pgrep -f "$sweep_pattern" > /dev/null; }
now() { date -u +%FT%TZ; }

# is_finished DIR: the run's status is final and its metrics exist (a status is final only then).
is_finished() {
    [ -e "$1/metrics.parquet" ] || return 1
    case "$(cat "$1/status" 2> /dev/null)" in
    done | early_stopped | diverged) return 0 ;;
    *) return 1 ;;
    esac
}

# record_finished: append every finished run of the working copy not yet in trained_by.tsv, with
# the current build.
record_finished() {
    local ledger="$sweep_dir/trained_by.tsv" commit dir id
    commit=$(cat "$sweep_dir/COMMIT")
    touch "$ledger"
    for dir in "$sweep_dir"/runs/*/; do
        [ -d "$dir" ] || continue
        dir=${dir%/}
        is_finished "$dir" || continue
        id=$(basename "$dir")
        grep -q "^$id	" "$ledger" || printf '%s\t%s\n' "$id" "$commit" >> "$ledger"
    done
}

# log_last_alive: a sweep killed from outside (a working session's end) logs nothing; its last
# heartbeat says when it was last alive, so sessions.log keeps every interval the sweep ran.
log_last_alive() {
    if [ -s "$sweep_dir/last_alive" ] && ! running; then
        echo "$(cat "$sweep_dir/last_alive") last alive (heartbeat; the sweep ended then)" \
            >> "$sweep_dir/sessions.log"
        rm -f "$sweep_dir/last_alive"
    fi
}

# seed_from_landed: copy into the working copy every landed run it lacks or holds unfinished while
# the landed one is finished, and the ledgers it lacks.
seed_from_landed() {
    mkdir -p "$sweep_dir/runs"
    local dir id local_dir
    for dir in "$landed"/runs/*/; do
        [ -d "$dir" ] || continue
        dir=${dir%/}
        id=$(basename "$dir")
        local_dir="$sweep_dir/runs/$id"
        if [ ! -d "$local_dir" ] || { is_finished "$dir" && ! is_finished "$local_dir"; }; then
            rm -rf "$local_dir"
            cp -r "$dir" "$local_dir"
            echo "seeded $id from $landed (status $(cat "$dir/status"))"
        fi
    done
    local file
    for file in trained_by.tsv sessions.log; do
        if [ -e "$landed/$file" ] && [ ! -s "$sweep_dir/$file" ]; then
            cp "$landed/$file" "$sweep_dir/$file"
        fi
    done
    if [ ! -s "$sweep_dir/COMMIT" ] && [ -s "$landed/build_commit" ]; then
        cp "$landed/build_commit" "$sweep_dir/COMMIT"
    fi
}

# build_binaries: SWEEP_DIR/bin/{trainer,analysis} built from the commit in SWEEP_DIR/COMMIT, with
# whole-program optimisation (scripts/lib/optimised_build.sh).
build_binaries() {
    local commit src
    commit=$(cat "$sweep_dir/COMMIT")
    # The checkout builds the same binaries when its crates are those of the commit (landing
    # commits touch results/ only); otherwise the commit's tree is built on its own.
    if git diff --quiet "$commit" HEAD -- crates Cargo.toml Cargo.lock &&
        [ -z "$(git status --porcelain -- crates Cargo.toml Cargo.lock)" ]; then
        optimised_build "$target/optimised" -p trainer -p analysis
        cp "$target/optimised/release/trainer" "$target/optimised/release/analysis" "$sweep_dir/bin/"
    else
        src="$sweep_dir/src-${commit:0:12}"
        rm -rf "$src"
        mkdir -p "$src"
        git archive "$commit" | tar -x -C "$src"
        (cd "$src" && optimised_build "$sweep_dir/target" -p trainer -p analysis)
        cp "$sweep_dir/target/release/trainer" "$sweep_dir/target/release/analysis" "$sweep_dir/bin/"
    fi
    echo "$commit" > "$sweep_dir/bin/COMMIT"
}

# landed_files SRC [--checkpoint]: the names of the files of the working copy's run SRC that land
# (see the header), one a line; a checkpoint's landing also has a `status` (written, not copied).
landed_files() {
    local src=$1 file
    if [ "${2:-}" = --checkpoint ]; then
        for file in config.toml checkpoint.safetensors extended_from; do
            if [ -e "$src/$file" ]; then echo "$file"; fi
        done
        echo status
    else
        for file in config.toml metrics.parquet curves.parquet best.safetensors extended_from status; do
            if [ -e "$src/$file" ]; then echo "$file"; fi
        done
        # The figures draw the first run of each column by (λ, k, seed): scripts/figures.py's
        # figure_trajectory_runs picks, for this grid, the runs at λ = 0, k = 0, seed 0.
        case "$(basename "$src")" in
        *-lam0-k0-seed0-*) if [ -e "$src/trajectories.parquet" ]; then echo trajectories.parquet; fi ;;
        esac
    fi
}

# copy_run SRC DST [--checkpoint]: the files of a run that land (landed_files), replacing DST whole.
copy_run() {
    local src=$1 dst=$2 file
    rm -rf "$dst.tmp"
    mkdir -p "$dst.tmp"
    for file in $(landed_files "$src" "${3:-}"); do
        if [ "${3:-}" = --checkpoint ] && [ "$file" = status ]; then
            echo running > "$dst.tmp/status"
        else
            cp "$src/$file" "$dst.tmp/"
        fi
    done
    rm -rf "$dst"
    mv "$dst.tmp" "$dst"
}

# landed_as_copied SRC DST [--checkpoint]: whether DST is exactly what copy_run SRC DST would make:
# a real directory holding the files of landed_files and nothing else, each byte for byte SRC's
# (a checkpoint landing's status: `running`).
landed_as_copied() {
    local src=$1 dst=$2 file want have
    [ -d "$dst" ] && [ ! -L "$dst" ] || return 1
    want=$(landed_files "$src" "${3:-}" | sort)
    have=$(cd "$dst" && find . -mindepth 1 -printf '%P\n' | sort)
    [ "$want" = "$have" ] || return 1
    for file in $want; do
        [ -f "$dst/$file" ] && [ ! -L "$dst/$file" ] || return 1
        if [ "${3:-}" = --checkpoint ] && [ "$file" = status ]; then
            [ "$(cat "$dst/status")" = running ] || return 1
        else
            cmp -s "$src/$file" "$dst/$file" || return 1
        fi
    done
}

# land [--checkpoints]: the working copy's progress into results/NAME, committed. Each finished run
# already landed is verified against the working copy (landed_as_copied) and landed again when it
# differs (a deleted, damaged or added file); any other change under results/NAME/runs that this
# land did not write (a stray file, a damaged run the working copy cannot restore) is refused,
# committing nothing. Refused on a detached HEAD, where no branch would keep the commit.
land() {
    local with_checkpoints=${1:-} dir id dst finished=0 repaired=0 checkpoints=0
    if ! git symbolic-ref -q HEAD > /dev/null; then
        echo "error: HEAD is detached (at $(git rev-parse --short HEAD)): a land commit would be on no branch; check out a branch first" >&2
        exit 1
    fi
    record_finished
    mkdir -p "$landed/runs"
    local written=" "
    for dir in "$sweep_dir"/runs/*/; do
        [ -d "$dir" ] || continue
        dir=${dir%/}
        id=$(basename "$dir")
        dst="$landed/runs/$id"
        if is_finished "$dir"; then
            if ! landed_as_copied "$dir" "$dst"; then
                if is_finished "$dst" && cmp -s "$dir/metrics.parquet" "$dst/metrics.parquet"; then
                    repaired=$((repaired + 1))
                    echo "repairing $dst: it differs from the working copy's run"
                else
                    finished=$((finished + 1))
                fi
                copy_run "$dir" "$dst"
                written="$written$id "
            fi
        elif [ "$with_checkpoints" = --checkpoints ] && [ -e "$dir/checkpoint.safetensors" ]; then
            if ! landed_as_copied "$dir" "$dst" --checkpoint; then
                copy_run "$dir" "$dst" --checkpoint
                written="$written$id "
                checkpoints=$((checkpoints + 1))
            fi
        fi
    done
    # Every change under runs/ (against HEAD) must be in a run directory written just now.
    local entry path strays=""
    while IFS= read -r -d '' entry; do
        path=${entry:3}
        id=${path#"$landed/runs/"}
        id=${id%%/*}
        case "$written" in
        *" $id "*) ;;
        *) strays="$strays  $path"$'\n' ;;
        esac
    done < <(git status --porcelain -z --untracked-files=all --no-renames -- "$landed/runs")
    if [ -n "$strays" ]; then
        echo "error: land did not write these changes under $landed/runs (not runs of $sweep_dir/runs, or landed runs the working copy cannot restore); nothing committed. Remove or restore them (git checkout/clean), then land again:" >&2
        printf '%s' "$strays" >&2
        exit 1
    fi
    cp "$sweep_dir/COMMIT" "$landed/build_commit"
    cp "$sweep_dir/trained_by.tsv" "$landed/trained_by.tsv"
    cp "$sweep_dir/sessions.log" "$landed/sessions.log"
    git add -A -- "$landed/runs" "$landed/build_commit" "$landed/trained_by.tsv" "$landed/sessions.log"
    local total done_now
    total=$(wc -l < "$sweep_dir/runs.tsv")
    done_now=$(wc -l < "$landed/trained_by.tsv")
    if git diff --cached --quiet -- "$landed"; then
        echo "nothing new to land ($done_now of $total runs finished)"
        return
    fi
    local repairs=""
    [ "$repaired" -eq 0 ] || repairs=", $repaired repaired"
    git commit --quiet -m "$name sweep: $done_now of $total runs finished and landed (+$finished finished$repairs, $checkpoints checkpoint(s) of unfinished runs)" \
        -- "$landed/runs" "$landed/build_commit" "$landed/trained_by.tsv" "$landed/sessions.log"
    echo "landed: +$finished finished$repairs, $checkpoints checkpoint(s); $done_now of $total runs finished"
}

# collect_into OUT [PAGE]: merge the landed runs (a collected set's: its parts') into OUT, then the
# tables, the verdicts, the figures; then PAGE, OUT's reproduction page, if given (a preview), else
# every generated page from the committed files (`analysis report`).
collect_into() {
    local out=$1 page=${2:-} srcs=() part
    if [ ${#parts[@]} -gt 0 ]; then
        for part in "${parts[@]}"; do srcs+=("results/$part/runs"); done
    else
        srcs=("$landed/runs")
    fi
    [ "$out" = "$root/$landed" ] || { rm -rf "$out"; mkdir -p "$out"; }
    cargo build --release --quiet -p analysis -p trainer
    "$target/release/analysis" merge "${srcs[@]}" --out "$out" --sweep "$config"
    "$target/release/trainer" sweep --config "$config" --list > "$out/runs.tsv" 2> /dev/null
    if [ ${#parts[@]} -gt 0 ]; then
        for part in "${parts[@]}"; do cat "results/$part/trained_by.tsv" 2> /dev/null || true; done > "$out/trained_by.tsv.tmp"
        mv "$out/trained_by.tsv.tmp" "$out/trained_by.tsv"
    elif [ "$out" != "$root/$landed" ]; then
        cp "$landed/trained_by.tsv" "$out/trained_by.tsv"
    fi
    local python=${PYTHON:-}
    if [ -z "$python" ]; then
        # A fresh clone has no figures venv yet: make it, as the checks do.
        source "$root/scripts/lib/figures_venv.sh"
        ensure_figures_venv "$name"
        python=$VENV/bin/python
    fi
    if [ "$name" = regime ]; then
        # Its page is docs/regime.md, from the landed copy (the merged runs, open_loop.parquet,
        # NOTE.md); it draws no trajectory and judges no claim.
        rm -f "$out/trajectories.parquet"
        [ "$out" = "$root/$landed" ] || cp "$landed/open_loop.parquet" "$landed/NOTE.md" "$out/"
        "$python" scripts/regime_figures.py --results "$out"
    else
        "$target/release/analysis" table "$out"
        "$target/release/analysis" verdicts "$out" --label "${out#"$root"/}"
        "$python" scripts/trim_trajectories.py --results "$out"
        "$python" scripts/figures.py --results "$out"
    fi
    if [ -z "$page" ]; then
        "$target/release/analysis" report
        return
    fi
    [ "$name" != regime ] || return 0
    # The converged runs' page also sets each run beside its 2000-update counterpart, and the
    # grid's its verdicts beside those of its 2-λ part.
    local beside=()
    case "$name" in
    reduced_5000) beside=(--capped results/reduced) ;;
    reduced_grid) beside=(--capped results/reduced --subset results/reduced_5000) ;;
    esac
    "$target/release/analysis" reproduction-report "$out" --out "$page" \
        --runs "$out/runs.tsv" --sweep "$config" --figures "$out/figures" \
        --trained-by "$out/trained_by.tsv" "${beside[@]}"
}

# composed_status: per part, its landed runs by status; then the set's runs without a finished
# landed run.
composed_status() {
    local part dir n_finished total
    cargo build --release --quiet -p trainer
    total=$("$target/release/trainer" sweep --config "$config" --list 2> /dev/null | wc -l)
    echo "runs in the set: $total, collected from ${parts[*]} (configs/sweeps/$name.parts)"
    n_finished=0
    for part in "${parts[@]}"; do
        local finished=0 unfinished=0
        for dir in "results/$part"/runs/*/; do
            [ -d "$dir" ] || continue
            if is_finished "${dir%/}"; then finished=$((finished + 1)); else unfinished=$((unfinished + 1)); fi
        done
        echo "  $part: $finished finished and landed, $unfinished landed unfinished (checkpoints); $0 $part status for its sweep"
        n_finished=$((n_finished + finished))
    done
    echo "  not finished: $((total - n_finished))"
}

# running_time: the hours the sweep has run, summed over the intervals in sessions.log. An interval
# opens at "start" and closes at "stopped", "exited", "last alive" or the next "start" (then the
# sweep was killed at an unlogged time and the sum is an upper bound); pauses (SIGSTOP) are
# subtracted; an interval still open ends now, or at the last heartbeat.
running_time() {
    local end
    if running; then end=$(now); else end=$(cat "$sweep_dir/last_alive" 2> /dev/null || true); fi
    # A stopped sweep has no last_alive: no "end" line then (and no failing test in the pipeline).
    {
        cat "$sweep_dir/sessions.log" 2> /dev/null || true
        if [ -n "$end" ]; then echo "$end end"; fi
    } | while read -r stamp event _; do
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

case "$command" in
start)
    if running; then
        echo "the sweep is already running"
        exit 0
    fi
    mkdir -p "$sweep_dir/bin"
    seed_from_landed
    if [ ! -s "$sweep_dir/COMMIT" ]; then
        if [ -n "$(git status --porcelain -- crates Cargo.toml Cargo.lock)" ]; then
            echo "error: a new sweep's build is the checkout's commit; commit the crates first" >&2
            exit 2
        fi
        git rev-parse HEAD > "$sweep_dir/COMMIT"
    fi
    if [ ! -x "$sweep_dir/bin/trainer" ] || ! cmp -s "$sweep_dir/COMMIT" "$sweep_dir/bin/COMMIT"; then
        build_binaries
    fi
    [ -e "$sweep_dir/$name.toml" ] || cp "$config" "$sweep_dir/$name.toml"
    # The checkout's sweep file must name the same runs as the sweep's copy (comments may differ).
    if ! cmp -s <("$sweep_dir/bin/trainer" sweep --config "$config" --list 2> /dev/null) \
        <("$sweep_dir/bin/trainer" sweep --config "$sweep_dir/$name.toml" --list 2> /dev/null); then
        echo "error: $config names other runs than the sweep's copy $sweep_dir/$name.toml" >&2
        exit 2
    fi
    "$sweep_dir/bin/trainer" sweep --config "$sweep_dir/$name.toml" --list > "$sweep_dir/runs.tsv" 2> /dev/null
    log_last_alive
    echo "$(now) start (commit $(cat "$sweep_dir/COMMIT"), $(hostname))" >> "$sweep_dir/sessions.log"
    extend=()
    [ -n "${EXTEND_FROM:-}" ] && extend=(--extend-from "$EXTEND_FROM")
    cd "$sweep_dir"
    nohup "$sweep_dir/bin/trainer" sweep --config "$name.toml" --jobs "$jobs" --out "$sweep_dir/runs" \
        "${extend[@]}" >> "$sweep_dir/sweep.log" 2>&1 &
    pid=$!
    # The heartbeat; when the sweep exits on its own (all runs finished), it logs the exit.
    nohup bash -c "while kill -0 $pid 2> /dev/null; do date -u +%FT%TZ > '$sweep_dir/last_alive'; sleep 60; done
        if [ -e '$sweep_dir/last_alive' ]; then
            echo \"\$(date -u +%FT%TZ) exited (the sweep process ended by itself)\" >> '$sweep_dir/sessions.log'
            rm -f '$sweep_dir/last_alive'
        fi" > /dev/null 2>&1 &
    echo "sweep $name running in the background (pid $pid); log: $sweep_dir/sweep.log"
    ;;
stop)
    # SIGTERM to the sweep and its workers: each run keeps its last checkpoint; `start` resumes.
    if pkill -TERM -f "$sweep_pattern"; then
        rm -f "$sweep_dir/last_alive"
        echo "$(now) stopped (${1:-by hand})" >> "$sweep_dir/sessions.log"
        echo "sweep stopped"
    else
        echo "no sweep running"
    fi
    ;;
pause | resume)
    # For benchmarks: SIGSTOP/SIGCONT to the sweep's processes, logged so running_time subtracts it.
    signal=STOP
    event=paused
    [ "$command" = resume ] && { signal=CONT; event=resumed; }
    pkill "-$signal" -f "$sweep_pattern" || { echo "no sweep running"; exit 1; }
    echo "$(now) $event (${1:-benchmark})" >> "$sweep_dir/sessions.log"
    echo "sweep $event"
    ;;
status)
    if [ ${#parts[@]} -gt 0 ]; then
        composed_status
        exit 0
    fi
    total=$(wc -l < "$sweep_dir/runs.tsv")
    echo "runs in the sweep: $total"
    for status in done early_stopped diverged running; do
        n=$( (grep -lx "$status" "$sweep_dir"/runs/*/status 2> /dev/null || true) | wc -l)
        echo "  $status: $n"
    done
    started=$( (ls -d "$sweep_dir"/runs/*/ 2> /dev/null || true) | wc -l)
    echo "  not started: $((total - started))"
    landed_n=$( (ls -d "$landed"/runs/*/ 2> /dev/null || true) | wc -l)
    echo "  landed in $landed/runs: $landed_n"
    # Time left at the running runs' recent pace: their "update U ... S s" log lines over the last
    # ~500 updates give seconds per update; the updates left are the running runs' rest plus a full
    # cap per run not started (an upper bound: early stopping ends many runs sooner).
    cap=$(sed -n 's/^max_updates = \([0-9]*\)$/\1/p' "$sweep_dir"/runs/*/config.toml 2> /dev/null | head -1)
    cap=${cap:-5000}
    running_ids=$( (grep -lx running "$sweep_dir"/runs/*/status 2> /dev/null || true) | xargs -r -n1 dirname | xargs -r -n1 basename)
    awk -v cap="$cap" -v jobs="$jobs" -v not_started="$((total - started))" -v running="$running_ids" '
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
            printf "  time left: at most ~%.1f h at %.3f s per update on %d job(s) (%d updates at the cap)\n", left * rate / jobs / 3600, rate, jobs, left
        }' "$( [ -e "$sweep_dir/sweep.log" ] && echo "$sweep_dir/sweep.log" || echo /dev/null)"
    running_time
    cat "$sweep_dir/sessions.log" 2> /dev/null || true
    ;;
land)
    log_last_alive
    land "${1:-}"
    ;;
rebuild)
    if running; then
        echo "error: the sweep is running; stop it first ($0 $name stop)" >&2
        exit 2
    fi
    if [ -n "$(git status --porcelain -- crates Cargo.toml Cargo.lock)" ]; then
        echo "error: the checkout has uncommitted changes; the new build must be a commit" >&2
        exit 2
    fi
    record_finished
    old=$(cat "$sweep_dir/COMMIT")
    discarded=""
    for dir in "$sweep_dir"/runs/*/; do
        [ -d "$dir" ] || continue
        id=$(basename "$dir")
        if ! grep -q "^$id	" "$sweep_dir/trained_by.tsv"; then
            rm -rf "$dir" "$landed/runs/$id"
            discarded="$discarded $id"
        fi
    done
    rm -rf "$sweep_dir/bin"
    git rev-parse HEAD > "$sweep_dir/COMMIT"
    finished=$(wc -l < "$sweep_dir/trained_by.tsv")
    echo "$(now) rebuild (${1:-by hand}): $finished finished runs recorded in trained_by.tsv (build $old); unfinished runs deleted, to be trained again by $(git rev-parse HEAD):${discarded:- none}" >> "$sweep_dir/sessions.log"
    echo "recorded $finished finished runs; deleted:${discarded:- none}; now: $0 $name land && $0 $name start"
    ;;
collect)
    [ ${#parts[@]} -gt 0 ] || log_last_alive
    collect_into "$root/$landed"
    ;;
preview)
    out=${1:-/tmp/$name-preview}
    collect_into "$out" "$out/report.md"
    ;;
*)
    usage
    ;;
esac
