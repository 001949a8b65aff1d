#!/bin/bash
# The longer interruption proof on the real smoke sweep, configs/sweeps/smoke.toml
# (cargo's crates/trainer/tests/sweep.rs proves the same on a tiny sweep in seconds):
#   1. `trainer sweep --jobs 2` on the smoke sweep; kill -9 its parent (not the workers) while some
#      run is training, ROUNDS times, restarting the sweep after each kill;
#   2. check that each kill's workers stop on their own (their parent is gone) within 10 s;
#   3. restart to the end and check that every run has a final status, metrics.parquet and
#      curves.parquet; that each run validated "update 0" exactly once over all the sweeps' logs
#      (a second start from scratch would log a second one); that at least one run resumed
#      ("resuming at update N"); that no lock or temporary file is left; and that the second and
#      later sweeps skipped the runs finished before them.
# Usage: bash scripts/sweep_interrupt_test.sh   (from anywhere; builds the release trainer)
# Environment: ROUNDS (kills, default 3), KEEP=1 keeps the temp folder.
# Prints one line per check and "N passed, N failed"; exits non-zero if any check failed.
set -euo pipefail

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
rounds=${ROUNDS:-3}
sweep="$repo/configs/sweeps/smoke.toml"
work=$(mktemp -d /tmp/sweep-interrupt-test.XXXXXX)
parent=""
cleanup() {
    local code=$?
    [ -n "$parent" ] && kill -9 "$parent" 2>/dev/null || true
    if [ "$code" = 0 ] && [ "${KEEP:-0}" != 1 ]; then rm -rf "$work"; else echo "kept $work" >&2; fi
    exit "$code"
}
trap cleanup EXIT

passed=0
failed=0
check() {
    local what=$1
    shift
    if "$@"; then passed=$((passed + 1)); echo "ok: $what"; else failed=$((failed + 1)); echo "FAILED: $what"; fi
}

(cd "$repo" && cargo build --release --quiet -p trainer)
# A private copy, so a rebuild of the checkout during the test cannot swap the binary.
trainer="$work/trainer"
cp "$repo/target/release/trainer" "$trainer"
out="$work/runs"
mapfile -t ids < <("$trainer" sweep --config "$sweep" --list 2>/dev/null | cut -f2)
echo "smoke sweep: ${#ids[@]} runs into $out"

# Whether some run is training in this round: status `running` and a validation after update 0
# in this round's log (older logs would trigger a kill before the round made any progress).
some_run_training() { # some_run_training LOG
    local id
    for id in "${ids[@]}"; do
        [ "$(cat "$out/$id/status" 2>/dev/null)" = running ] || continue
        grep -q "^$id: update [1-9][0-9]* val" "$1" 2>/dev/null && return 0
    done
    return 1
}

# Whether any process named in a lock file still exists.
lock_holders_alive() {
    local lock pid
    for lock in "$out"/*/lock; do
        [ -e "$lock" ] || continue
        pid=$(awk '{print $1}' "$lock" 2>/dev/null || true)
        [ -n "$pid" ] && [ -e "/proc/$pid" ] && return 0
    done
    return 1
}

finished_count() {
    local id n=0
    for id in "${ids[@]}"; do
        case $(cat "$out/$id/status" 2>/dev/null || true) in done | early_stopped | diverged) n=$((n + 1)) ;; esac
    done
    echo "$n"
}

for round in $(seq "$rounds"); do
    before=$(finished_count)
    [ "$before" -lt "${#ids[@]}" ] || { echo "round $round: every run already finished; no more kills"; break; }
    "$trainer" sweep --config "$sweep" --jobs 2 --out "$out" 2>"$work/sweep-$round.log" &
    parent=$!
    start=$SECONDS
    until some_run_training "$work/sweep-$round.log"; do
        if ! kill -0 "$parent" 2>/dev/null; then break; fi
        [ $((SECONDS - start)) -lt 300 ] || { echo "round $round: no run seen training in 300 s"; break; }
        sleep 0.05
    done
    if kill -9 "$parent" 2>/dev/null; then
        wait "$parent" 2>/dev/null || true
        echo "round $round: killed the sweep parent with $(finished_count) of ${#ids[@]} runs finished"
        start=$SECONDS
        while lock_holders_alive && [ $((SECONDS - start)) -lt 10 ]; do sleep 0.1; done
        stopped=yes
        lock_holders_alive && stopped=no
        check "round $round: the workers stopped within 10 s of their parent's death" test "$stopped" = yes
    else
        wait "$parent" 2>/dev/null || true
        echo "round $round: the sweep ended before it could be killed"
    fi
    parent=""
    check "round $round: the sweep skipped the $before runs finished before it" \
        grep -q "${#ids[@]} runs, $before finished already" "$work/sweep-$round.log"
done

final=$((rounds + 1))
before=$(finished_count)
check "the final sweep exits 0" "$trainer" sweep --config "$sweep" --jobs 2 --out "$out" 2>"$work/sweep-$final.log"
check "the final sweep skipped the $before runs finished before it" \
    grep -q "${#ids[@]} runs, $before finished already" "$work/sweep-$final.log"

all_logs() { cat "$work"/sweep-*.log; }
bad_status=0
for id in "${ids[@]}"; do
    case $(cat "$out/$id/status" 2>/dev/null || echo missing) in
        done | early_stopped | diverged) ;;
        *) bad_status=1; echo "  $id: status $(cat "$out/$id/status" 2>/dev/null || echo missing)" ;;
    esac
done
check "every run has a final status" test "$bad_status" = 0
missing=0
for id in "${ids[@]}"; do
    for f in metrics.parquet curves.parquet; do [ -s "$out/$id/$f" ] || { missing=1; echo "  $id: no $f"; }; done
done
check "every run has metrics.parquet and curves.parquet" test "$missing" = 0
twice=0
for id in "${ids[@]}"; do
    n=$(all_logs | grep -c "^$id: update 0 val" || true)
    [ "$n" = 1 ] || { twice=1; echo "  $id: $n 'update 0' validations over all logs"; }
done
check "every run validated update 0 exactly once over all sweeps (trained from scratch once)" test "$twice" = 0
resumed=$(all_logs | grep -c ": resuming at update [1-9]" || true)
check "at least one run resumed from a checkpoint after update 0 ($resumed resumed)" test "$resumed" -ge 1
leftovers=$(find "$out" \( -name lock -o -name '*.tmp' \) | wc -l)
check "no lock or temporary file left ($leftovers found)" test "$leftovers" = 0

echo "resumes:"
all_logs | grep ": resuming at update" | sed 's/^/  /' || true
echo "$passed passed, $failed failed"
[ "$failed" = 0 ]
