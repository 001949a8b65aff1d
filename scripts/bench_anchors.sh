#!/usr/bin/env bash
# Times one training update (docs/protocol.md §3: reach + hold batch of 128, 100 steps each, 10-step
# truncated BPTT, clipping, Adam) of ours and of both anchors side by side, on one pinned core, for
# all three models, and prints the table with the ratios (docs/performance.md).
#
#   ANCHORS=DIR PYTHON=VENV/bin/python scripts/bench_anchors.sh
#   UPDATES=10 WARMUP=2 CORE=0 DELAY=5 MODELS="monolithic bilateral bilateral_cc" ANCHORS=DIR PYTHON=… scripts/bench_anchors.sh
#   BUILD=optimised ANCHORS=DIR PYTHON=… scripts/bench_anchors.sh
#
# The anchors are not part of this repository: they are the two reference implementations the
# project's performance is measured against (PyTorch + MotorNet, and JAX/XLA), each one training
# update in a Python script. Both variables are required: ANCHORS, the folder holding
# torch_reference.py and jax_reference.py, and PYTHON, the interpreter of a venv with torch,
# motornet 0.3.0 and jax. Nothing else in the project needs them.
# - ours:  `cargo bench -p trainer --bench update` (built first, then its executable run pinned);
#          BUILD=optimised builds it as the sweep drivers build the trainer (fat LTO, one codegen
#          unit, scripts/lib/optimised_build.sh, into target/optimised), BUILD=release (the
#          default) with the plain profile of `cargo run --release`
# - torch: $ANCHORS/torch_reference.py --threads 1 (PyTorch + MotorNet, eager)
# - jax:   $ANCHORS/jax_reference.py with XLA limited to one thread (its compile time is
#          excluded by the script itself)
# Each runs under `taskset -c $CORE` (ours and torch twice, see `measure`). Reported: each
# program's own median wall `ms_per_update` (1 + $UPDATES timed updates after $WARMUP warm-up
# updates), for ours and torch the on-CPU ms per update from the difference of the two runs' CPU
# times, and the peak resident set (GNU time's %M). Runs are sequential, model by model (ours, torch, jax), so all three see the
# same machine load; the load average is printed before and after. Never gate CI on these timings.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
UPDATES="${UPDATES:-10}"
WARMUP="${WARMUP:-2}"
CORE="${CORE:-0}"
DELAY="${DELAY:-5}"
MODELS="${MODELS:-monolithic bilateral bilateral_cc}"
ANCHORS="${ANCHORS:-}"
PYTHON="${PYTHON:-}"
for script in torch_reference.py jax_reference.py; do
    if [[ -z "$ANCHORS" || ! -f "$ANCHORS/$script" ]]; then
        echo "bench_anchors.sh: set ANCHORS to the folder holding torch_reference.py and" \
            "jax_reference.py (the performance anchors, not part of this repository);" \
            "${ANCHORS:+$ANCHORS/$script does not exist}" >&2
        exit 2
    fi
done
if [[ -z "$PYTHON" ]] || ! "$PYTHON" -c "import torch, motornet, jax" 2>/dev/null; then
    echo "bench_anchors.sh: set PYTHON to a Python with torch, motornet 0.3.0 and jax" \
        "(${PYTHON:-PYTHON is unset}${PYTHON:+ cannot import them})" >&2
    exit 2
fi
LOG="${LOG:-$(mktemp -d)}"
mkdir -p "$LOG"

BUILD="${BUILD:-release}"
source "$here/scripts/lib/optimised_build.sh"
case "$BUILD" in
    release) build_bench() { cargo bench "$@"; } ;;
    optimised) build_bench() { optimised_bench_build "$here/target/optimised" "$@"; } ;;
    *)
        echo "bench_anchors.sh: BUILD must be release or optimised, got '$BUILD'" >&2
        exit 2
        ;;
esac
echo "ours: the $BUILD build"
exe="$(build_bench -p trainer --bench update --no-run 2>&1 |
    sed -n 's/.*Executable benches\/update.rs (\(.*\))/\1/p' | tail -n 1)"
if [[ -z "$exe" || ! -x "$exe" ]]; then
    echo "could not build or find the update bench executable" >&2
    exit 1
fi

# run NAME UPDATES CMD...: runs `CMD --updates UPDATES` pinned under GNU time; prints
# "ms_per_update cpu_seconds rss_mib" (the program's own median, the process's user + sys time,
# its peak resident set).
run() {
    local name="$1" updates="$2"
    shift 2
    local out="$LOG/$name.u$updates.log"
    if ! /usr/bin/time -f "time_cpu_s=%U+%S peak_rss_kib=%M" taskset -c "$CORE" "$@" \
        --updates "$updates" >"$out" 2>&1; then
        echo "$name failed, see $out" >&2
        echo "nan nan nan"
        return
    fi
    local ms cpu rss
    ms="$(grep -o 'ms_per_update=[0-9.]*' "$out" | tail -n 1 | cut -d= -f2)"
    cpu="$(grep -o 'time_cpu_s=[0-9.+]*' "$out" | tail -n 1 | cut -d= -f2 | bc -l)"
    rss="$(grep -o 'peak_rss_kib=[0-9]*' "$out" | tail -n 1 | cut -d= -f2)"
    echo "${ms:-nan} ${cpu:-nan} $(awk -v k="${rss:-0}" 'BEGIN { printf "%.0f", k / 1024 }')"
}

# measure NAME CMD...: two runs, with 1 and 1 + $UPDATES timed updates (same warm-up). Prints
# "wall_ms cpu_ms rss_mib": the long run's median wall ms/update, and the on-CPU ms per update
# from the difference of the two runs' CPU times (start-up, compilation and warm-up cancel), which
# a loaded machine disturbs much less than wall time.
measure() {
    local name="$1"
    shift
    local ms1 cpu1 rss1 ms2 cpu2 rss2
    read -r ms1 cpu1 rss1 < <(run "$name" 1 "$@")
    read -r ms2 cpu2 rss2 < <(run "$name" $((1 + UPDATES)) "$@")
    awk -v w="$ms2" -v c1="$cpu1" -v c2="$cpu2" -v n="$UPDATES" -v r="$rss2" \
        'BEGIN { printf "%s %.1f %s\n", w, 1000 * (c2 - c1) / n, r }'
}

echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores; pinned to core $CORE"
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "updates=$UPDATES warmup=$WARMUP delay=$DELAY (bilateral_cc) logs in $LOG"
rows=()
for model in $MODELS; do
    read -r ours ours_cpu ours_rss < <(measure "ours_$model" "$exe" --model "$model" \
        --delay "$DELAY" --warmup "$WARMUP" --threads 1)
    read -r torch torch_cpu torch_rss < <(measure "torch_$model" env OMP_NUM_THREADS=1 \
        MKL_NUM_THREADS=1 "$PYTHON" "$ANCHORS/torch_reference.py" --model "$model" \
        --delay "$DELAY" --warmup "$WARMUP" --threads 1)
    # One run for JAX: its compile time (~20 s, varying by seconds between runs) would swamp
    # the CPU-time difference, so it has no on-CPU figure.
    read -r jax _ jax_rss < <(run "jax_$model" $((1 + UPDATES)) env \
        XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" \
        "$PYTHON" "$ANCHORS/jax_reference.py" --model "$model" --delay "$DELAY" \
        --warmup "$WARMUP")
    rows+=("$model $ours $torch $jax $ours_cpu $torch_cpu $ours_rss $torch_rss $jax_rss")
    echo "  done $model: wall ours $ours, torch $torch, jax $jax ms; on-CPU ours $ours_cpu, torch $torch_cpu ms ($(cut -d' ' -f1 /proc/loadavg) load)"
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
echo
echo "| model | wall ms/update: ours / PyTorch / JAX | wall ratio PyTorch÷ours, JAX÷ours | on-CPU ms/update: ours / PyTorch | on-CPU ratio PyTorch÷ours | peak RSS MiB: ours / PyTorch / JAX |"
echo "|---|---|---|---|---|---|"
for row in "${rows[@]}"; do
    # shellcheck disable=SC2086
    set -- $row
    awk -v m="$1" -v o="$2" -v t="$3" -v j="$4" -v co="$5" -v ct="$6" \
        -v ro="$7" -v rt="$8" -v rj="$9" 'BEGIN {
        printf "| %s | %.1f / %.1f / %.1f | %.2f×, %.2f× | %.1f / %.1f | %.2f× | %s / %s / %s |\n",
            m, o, t, j, t / o, j / o, co, ct, ct / co, ro, rt, rj
    }'
done
