#!/bin/bash
# One run of a sweep per SLURM array task: task N runs the N-th line of
# `trainer sweep --config CONFIG --list` (0-based, SLURM_ARRAY_TASK_ID), single-threaded.
#
# Usage (submit.sh does this, sizing the array and snapshotting the binary):
#   sbatch [--array=0-959%100] scripts/slurm/sweep.sbatch CONFIG OUT TRAINER [EXTEND_FROM]
#     CONFIG   the sweep file (absolute path: tasks may start in another directory)
#     OUT      the directory holding the run directories (OUT/<run_id>/...)
#     TRAINER  the release `trainer` binary, built once before submitting
#     EXTEND_FROM  optional: run directories of the same sweep with a lower max_updates; a new run
#              continues from its counterpart there (`trainer --extend-from`)
#
# Requeue-safe: a task that is preempted, requeued (`scontrol requeue`) or stopped near its time
# limit starts the same run again, and the trainer resumes it from its last checkpoint; a finished
# run is not trained again. Stopping is clean: five minutes before the time limit SLURM sends
# SIGUSR1 to this script (--signal below), which passes it on to the trainer; at preemption,
# `scancel` or `scontrol requeue` SLURM sends SIGTERM to every process of the job (and this script
# passes it on too). Either way the trainer finishes the update it is in, writes a checkpoint,
# releases the run's lock and exits with code 5 (docs/running.md, "Exit codes"); after SIGUSR1 this script
# then requeues its own task, so a run longer than one allocation still completes, and the next
# start resumes at that update with the results of an uninterrupted run. SLURM's KillWait (default
# 30 s) must exceed the time of one update plus one validation.
#
# Limits, from runs measured on this project's 2-core development machine (shared, load ~5, so
# wall times are about 2x CPU times), release build, one thread, docs/protocol.md defaults (batch
# 128, 100-step reach and hold trials, 256 validation trials per task):
#   peak RSS (GNU time, 20 updates + 3 validations + the full evaluation; `trainer --config
#   configs/M.toml --set max_updates=20 --set validate_every=10`, commit 9b7d9dd):
#     monolithic 80 MiB, bilateral 210 MiB, bilateral_cc (delay 20) 218 MiB (the bilateral models'
#     peak is their evaluation's lesion rollouts; training alone needs 70-90 MiB).
#   wall time per update including validations (curves.parquet wall_seconds, updates 0-20, the
#   other core busy): monolithic 0.31 s, bilateral 0.24 s, bilateral_cc (delay 20) 0.36 s
#     (0.72, 0.50 and 0.65 s with the code of the first SLURM test, before the speed-ups of
#     docs/performance.md).
#   extrapolated to max_updates = 5000: 5000 x 0.36 s = 1800 s = 0.5 h, plus about 2 s of evaluation.
# Hence 1 CPU, 1 GiB (4x the peak) and 3 h (6x, for slower nodes; early-stopped runs finish
# sooner). On still slower nodes the USR1 requeue carries a run across allocations instead of
# losing it.
#
#SBATCH --job-name=bilateral-sweep
#SBATCH --array=0-959
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --mem=1G
#SBATCH --time=03:00:00
#SBATCH --requeue
#SBATCH --signal=B:USR1@300
#SBATCH --open-mode=append
#SBATCH --output=slurm-%x_%A_%a.out

set -euo pipefail

if [ $# -lt 3 ] || [ $# -gt 4 ]; then
    echo "usage: sbatch sweep.sbatch CONFIG OUT TRAINER [EXTEND_FROM]" >&2
    exit 2
fi
config=$1
out=$2
trainer=$3
extend=()
if [ $# -eq 4 ]; then extend=(--extend-from "$4"); fi
index=${SLURM_ARRAY_TASK_ID:?sweep.sbatch runs as a SLURM array task (SLURM_ARRAY_TASK_ID unset)}
task="${SLURM_ARRAY_JOB_ID:-?}_${index}"

echo "$(date -Is) task $task (job ${SLURM_JOB_ID:-?}, restart ${SLURM_RESTART_COUNT:-0}) on $(hostname): run $index of $config -> $out"

# The trainer's exit code when a stop signal made it checkpoint and stop (docs/running.md, "Exit codes").
interrupted=5
pid=
time_limit=0
# Near the time limit: ask the trainer to checkpoint and stop, then (below) requeue this task.
on_usr1() {
    echo "$(date -Is) task $task: SIGUSR1 (time limit near): asking the trainer to checkpoint and stop, then requeueing"
    time_limit=1
    if [ -n "$pid" ]; then kill -USR1 "$pid" 2>/dev/null || true; fi
}
# Preemption, scancel, scontrol requeue: SLURM signals the trainer itself too; pass it on anyway.
on_term() {
    echo "$(date -Is) task $task: SIGTERM: asking the trainer to checkpoint and stop"
    if [ -n "$pid" ]; then kill -TERM "$pid" 2>/dev/null || true; fi
}
trap on_usr1 USR1
trap on_term TERM

export RAYON_NUM_THREADS=1
"$trainer" sweep --config "$config" --index "$index" --out "$out" --threads 1 ${extend[@]+"${extend[@]}"} &
pid=$!
# `wait` returns early when a trapped signal arrives; wait again until the trainer has exited.
status=0
while true; do
    wait "$pid" && status=0 || status=$?
    kill -0 "$pid" 2>/dev/null || break
done
echo "$(date -Is) task $task: trainer exited with status $status"
if [ "$time_limit" = 1 ] && [ "$status" = "$interrupted" ]; then
    echo "$(date -Is) task $task: requeueing; the run resumes from its checkpoint"
    scontrol requeue "$task"
fi
exit "$status"
