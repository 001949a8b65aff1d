#!/bin/bash
# Prove the SLURM path on a real single-node SLURM on this machine:
#   1. install Debian's slurm-wlm and munge (apt-get update first) unless both are present;
#   2. start munged, configure one node on localhost in a temp folder (SLURM_CONF points there: the
#      machine's /etc/slurm is not touched; cgroup plugins off: they do not work in this sandbox),
#      start slurmctld and slurmd and wait for the node to be idle;
#   3. submit configs/sweeps/smoke.toml through scripts/slurm/submit.sh, wait (bounded) for the array
#      and the aggregation, and check that every run of the sweep has a final status, metrics.parquet,
#      curves.parquet, no lock or temporary file, every task ended COMPLETED with exit code 0, and the
#      merged results (metrics.parquet, curves.parquet, table1.md) exist;
#   3b. the same sweep with max_updates 12 and EXTEND_FROM=the first sweep's runs: every run
#      continues from its 6-update counterpart (extended_from, "resuming at update 6", no update 0);
#   4. requeue: submit a 2-run sweep of longer runs, and while each is training, stop task 0 the way
#      its time limit would (SIGUSR1 to the batch script, which passes it on to the trainer and then
#      requeues the task) and requeue task 1 as a preemption would (scontrol requeue: SIGTERM); check
#      that each trainer checkpointed and stopped on its signal (exit code 5), that both tasks ran
#      twice, resumed from their checkpoints ("resuming at update N", and a single "update 0"
#      validation each) and finished, and that their results (metrics, trajectories, best
#      parameters) equal byte for byte those of the same two runs trained without interruption;
#   5. print a summary; the daemons this script started are stopped on exit (trap).
# Usage (as root, from anywhere): bash scripts/slurm/test-local-cluster.sh
# Environment: TIMEOUT (seconds per wait, default 900), KEEP=1 keeps the temp folder on success.
# Prints one line per check and "N passed, N failed"; exits non-zero if any check failed.
set -euo pipefail

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
timeout=${TIMEOUT:-900}
[ "$(id -u)" = 0 ] || { echo "test-local-cluster.sh: run as root (it installs packages and starts daemons)" >&2; exit 2; }

log() { echo "[$(date +%H:%M:%S)] $*"; }
passed=0
failed=0
check() { # check DESCRIPTION COMMAND...
    local what=$1
    shift
    if "$@"; then
        passed=$((passed + 1))
        echo "ok: $what"
    else
        failed=$((failed + 1))
        echo "FAILED: $what"
    fi
}

# 1. Packages.
if command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v munged >/dev/null; then
    log "slurm-wlm and munge already installed"
else
    log "installing slurm-wlm and munge"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi
log "$(slurmctld -V), $(munged -V 2>&1 | head -1)"

if pgrep -x slurmctld >/dev/null || pgrep -x slurmd >/dev/null; then
    echo "test-local-cluster.sh: a slurmctld or slurmd is already running here; stop it first" >&2
    exit 2
fi

work=$(mktemp -d /tmp/slurm-local-test.XXXXXX)
started_munged=0
cleanup() {
    local code=$?
    for daemon in slurmd slurmctld; do
        local pidfile="$work/run/$daemon.pid"
        if [ -s "$pidfile" ]; then
            local pid
            pid=$(cat "$pidfile")
            kill "$pid" 2>/dev/null || true
            for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
            kill -9 "$pid" 2>/dev/null || true
        fi
    done
    if [ "$started_munged" = 1 ] && [ -s /run/munge/munged.pid ]; then
        kill "$(cat /run/munge/munged.pid)" 2>/dev/null || true
    fi
    if [ "$code" = 0 ] && [ "${KEEP:-0}" != 1 ]; then
        rm -rf "$work"
    else
        echo "test-local-cluster.sh: logs and runs kept in $work" >&2
    fi
    exit "$code"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# 2a. munge.
if [ ! -s /etc/munge/munge.key ]; then
    log "creating /etc/munge/munge.key"
    if command -v mungekey >/dev/null; then mungekey --create --force; else dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none; fi
    chown munge:munge /etc/munge/munge.key
    chmod 0400 /etc/munge/munge.key
fi
mkdir -p /run/munge
chown munge:munge /run/munge
chmod 0755 /run/munge
if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    log "munged already running"
else
    runuser -u munge -- /usr/sbin/munged
    started_munged=1
    for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
fi
check "munge credential round trip (munge -n | unmunge)" bash -c 'munge -n | unmunge | grep -q "STATUS: *Success"'

# 2b. slurm.conf for one node on localhost, everything under $work.
host=$(hostname -s)
cpus=$(nproc)
mem_mib=$(($(awk '/^MemTotal:/ {print $2}' /proc/meminfo) / 1024 * 9 / 10))
mkdir -p "$work/etc" "$work/state" "$work/spool" "$work/run" "$work/log"
export SLURM_CONF="$work/etc/slurm.conf"
cat >"$SLURM_CONF" <<EOF
# Written by scripts/slurm/test-local-cluster.sh: one node on localhost.
ClusterName=localtest
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/run/slurmctld.pid
SlurmdPidFile=$work/run/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
KillWait=5
MinJobAge=3600
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mib State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
log "slurm.conf: node $host, $cpus CPUs, ${mem_mib} MiB, in $work/etc"

# 2c. Daemons.
slurmctld -f "$SLURM_CONF"
for _ in $(seq 100); do scontrol ping 2>/dev/null | grep -q UP && break; sleep 0.2; done
slurmd -f "$SLURM_CONF"
node_state=""
for _ in $(seq 150); do
    node_state=$(sinfo -h -n "$host" -o %T 2>/dev/null || true)
    [ "$node_state" = idle ] && break
    sleep 0.2
done
check "node $host is idle (sinfo: ${node_state:-nothing})" test "$node_state" = idle
if [ "$node_state" != idle ]; then
    tail -n 20 "$work/log/slurmctld.log" "$work/log/slurmd.log" >&2 || true
    echo "$passed passed, $failed failed"
    exit 1
fi
sinfo

# Waits (bounded) until none of the given jobs is queued or running.
wait_jobs() {
    local jobs=$1 start=$SECONDS last=-1 left
    while :; do
        left=$(squeue -h -j "$jobs" -o %i 2>/dev/null | wc -l)
        [ "$left" = 0 ] && return 0
        if [ $((SECONDS - start)) -ge "$timeout" ]; then
            log "jobs $jobs still queued after ${timeout}s:"
            squeue -j "$jobs" >&2 || true
            return 1
        fi
        if [ $(((SECONDS - start) / 15)) != "$last" ]; then
            last=$(((SECONDS - start) / 15))
            log "waiting: $left job(s) or task(s) of $jobs in the queue"
        fi
        sleep 1
    done
}

# Task states of an array job as "TaskId State ExitCode" lines (from slurmctld's memory).
task_states() {
    scontrol show job -o "$1" | tr ' ' '\n' | awk -F= '
        $1 == "ArrayTaskId" {t = $2} $1 == "JobState" {s = $2} $1 == "ExitCode" {print t, s, $2}'
}

# Checks one sweep's runs under OUT: final status, results, nothing left behind (listing the runs
# with the binary submit.sh snapshotted into OUT, which a rebuild of the checkout cannot remove).
check_runs() { # check_runs CONFIG OUT
    local config=$1 out=$2 ids id status bad=0
    ids=$("$out/slurm/bin/trainer" sweep --config "$config" --list 2>/dev/null | cut -f2)
    for id in $ids; do
        status=$(cat "$out/$id/status" 2>/dev/null || echo missing)
        case $status in
            done | early_stopped | diverged) ;;
            *) echo "  $id: status $status"; bad=1 ;;
        esac
        for f in metrics.parquet curves.parquet config.toml; do
            [ -s "$out/$id/$f" ] || { echo "  $id: no $f"; bad=1; }
        done
        if [ -n "$(find "$out/$id" \( -name lock -o -name '*.tmp' \) 2>/dev/null)" ]; then
            echo "  $id: lock or temporary file left"
            bad=1
        fi
    done
    return "$bad"
}

# 3. The smoke sweep through submit.sh.
smoke="$repo/configs/sweeps/smoke.toml"
runs_dir="$work/smoke/runs"
results_dir="$work/smoke/results"
log "submitting $smoke"
submitted=$(RESULTS="$results_dir" MAX_CONCURRENT="${MAX_CONCURRENT:-$cpus}" bash "$repo/scripts/slurm/submit.sh" "$smoke" "$runs_dir")
array_job=$(sed -n 's/^array_job=//p' <<<"$submitted")
aggregate_job=$(sed -n 's/^aggregate_job=//p' <<<"$submitted")
log "array job $array_job, aggregation job $aggregate_job"
squeue
smoke_start=$SECONDS
check "smoke sweep and its aggregation left the queue within ${timeout}s" wait_jobs "$array_job,$aggregate_job"
smoke_seconds=$((SECONDS - smoke_start))
n_runs=$("$runs_dir/slurm/bin/trainer" sweep --config "$smoke" --list 2>/dev/null | wc -l)
states=$(task_states "$array_job")
echo "$states" | sed 's/^/  task /'
check "all $n_runs array tasks COMPLETED with exit code 0:0" \
    test "$(grep -c ' COMPLETED 0:0$' <<<"$states")" = "$n_runs"
check "every smoke run has a final status, metrics.parquet, curves.parquet, no lock or .tmp" \
    check_runs "$smoke" "$runs_dir"
agg_state=$(scontrol show job -o "$aggregate_job" | tr ' ' '\n' | sed -n 's/^JobState=//p')
check "aggregation job COMPLETED (state $agg_state)" test "$agg_state" = COMPLETED
for f in metrics.parquet curves.parquet trajectories.parquet table1.md; do
    check "merged $f exists and is non-empty" test -s "$results_dir/$f"
done
agg_log=$(ls "$runs_dir"/slurm/logs/bm-smoke-aggregate_*.out 2>/dev/null | head -1 || true)
check "merge found all $n_runs runs, none missing" \
    grep -q "^missing runs (expected by the sweep): 0" "$agg_log"

# 3b. A higher cap through submit.sh with EXTEND_FROM: the smoke sweep at 12 updates continues each
#     run from its 6-update counterpart instead of training it again.
longer_sweep="$work/longer.toml"
sed 's/^max_updates = 6$/max_updates = 12/' "$smoke" >"$longer_sweep"
longer_runs="$work/longer/runs"
log "submitting $longer_sweep with EXTEND_FROM=$runs_dir"
submitted=$(RESULTS="$work/longer/results" EXTEND_FROM="$runs_dir" MAX_CONCURRENT="${MAX_CONCURRENT:-$cpus}" \
    bash "$repo/scripts/slurm/submit.sh" "$longer_sweep" "$longer_runs")
longer_job=$(sed -n 's/^array_job=//p' <<<"$submitted")
longer_aggregate=$(sed -n 's/^aggregate_job=//p' <<<"$submitted")
check "the extended sweep (max_updates 12) and its aggregation left the queue within ${timeout}s" \
    wait_jobs "$longer_job,$longer_aggregate"
check "every extended run has a final status, results, no lock or .tmp" check_runs "$longer_sweep" "$longer_runs"
extended_all() {
    local id bad=0
    for id in $("$longer_runs/slurm/bin/trainer" sweep --config "$longer_sweep" --list 2>/dev/null | cut -f2); do
        [ -s "$longer_runs/$id/extended_from" ] || { echo "  $id: no extended_from"; bad=1; }
    done
    return "$bad"
}
check "every extended run names its 6-update source (extended_from)" extended_all
resumed_at_6() {
    local logs resumed
    logs=$(cat "$longer_runs"/slurm/logs/bm-longer_"$longer_job"_*.out)
    resumed=$(grep -c ': resuming at update 6$' <<<"$logs" || true)
    echo "  $resumed of $n_runs runs resumed at update 6"
    [ "$resumed" = "$n_runs" ] && ! grep -q ': update 0 val' <<<"$logs"
}
check "the extended runs resumed at update 6 and none trained from update 0" resumed_at_6

# 4. Requeue: two longer runs, one stopped as by its time limit, one requeued as by preemption.
requeue_sweep="$work/requeue.toml"
cat >"$requeue_sweep" <<'EOF'
# Two runs long enough (about 10 s of training each) to be interrupted while they train.
[set]
batch_size = 16
validation_trials = 16
max_updates = 150
validate_every = 5
patience = 1000
reach_steps = 50
hold_steps = 50

[[variant]]
model = "bilateral"

[[variant]]
model = "bilateral_cc"
delay_steps = 5
EOF
requeue_runs="$work/requeue/runs"
log "submitting the requeue sweep"
submitted=$(RESULTS="$work/requeue/results" MAX_CONCURRENT=2 bash "$repo/scripts/slurm/submit.sh" "$requeue_sweep" "$requeue_runs")
rq_job=$(sed -n 's/^array_job=//p' <<<"$submitted")
rq_aggregate=$(sed -n 's/^aggregate_job=//p' <<<"$submitted")
mapfile -t rq_ids < <("$requeue_runs/slurm/bin/trainer" sweep --config "$requeue_sweep" --list 2>/dev/null | cut -f2)
rq_log() { echo "$requeue_runs/slurm/logs/bm-requeue_${rq_job}_$1.out"; }
# Interrupt task $1 with command $2... once its log shows a checkpointed validation after update 0.
interrupt_when_training() {
    local task=$1 id=${rq_ids[$1]} start=$SECONDS
    shift
    until grep -q "^$id: update 10 val" "$(rq_log "$task")" 2>/dev/null; do
        if [ $((SECONDS - start)) -ge "$timeout" ]; then return 1; fi
        sleep 0.2
    done
    if grep -q "^$id: training ended" "$(rq_log "$task")"; then return 1; fi
    log "task $task is training ($(grep -c "^$id: update .* val" "$(rq_log "$task")") validations): $*"
    "$@"
}
check "task 0 interrupted mid-training by SIGUSR1 to its batch script (the time-limit path)" \
    interrupt_when_training 0 scancel --batch --signal=USR1 "${rq_job}_0"
check "task 1 interrupted mid-training by scontrol requeue (the preemption path)" \
    interrupt_when_training 1 scontrol requeue "${rq_job}_1"
rq_start=$SECONDS
check "requeue sweep and its aggregation left the queue within ${timeout}s" wait_jobs "$rq_job,$rq_aggregate"
rq_seconds=$((SECONDS - rq_start))
check "both requeued runs have a final status, results, no lock or .tmp" check_runs "$requeue_sweep" "$requeue_runs"
for task in 0 1; do
    id=${rq_ids[$task]}
    file=$(rq_log "$task")
    check "task $task ran twice (restart 0 and restart 1 in its log)" \
        bash -c "grep -q '(job .*, restart 0)' '$file' && grep -q '(job .*, restart 1)' '$file'"
    check "task $task resumed from its checkpoint ($(grep -o 'resuming at update [0-9]*' "$file" | head -1))" \
        grep -q "^$id: resuming at update [1-9]" "$file"
    check "task $task validated update 0 once (trained from scratch once)" \
        test "$(grep -c "^$id: update 0 val" "$file")" = 1
done
check "task 0's trap requeued it" grep -q "SIGUSR1 (time limit near).*requeueing" "$(rq_log 0)"
for task in 0 1; do
    signal=$([ "$task" = 0 ] && echo SIGUSR1 || echo SIGTERM)
    file=$(rq_log "$task")
    check "task $task's trainer checkpointed and stopped on $signal ($(grep -o "stopped by $signal at update [0-9]*" "$file" | head -1))" \
        grep -q "^${rq_ids[$task]}: stopped by $signal at update [0-9]*" "$file"
    check "task $task's trainer exited with status 5 (interrupted) once, then 0" \
        bash -c "grep -q 'trainer exited with status 5$' '$file' && grep -q 'trainer exited with status 0$' '$file'"
done
# The same two runs without interruption, outside SLURM, with the same binary.
rq_reference="$work/requeue/reference"
log "training the requeue sweep's runs without interruption into $rq_reference"
"$requeue_runs/slurm/bin/trainer" sweep --config "$requeue_sweep" --jobs 2 --out "$rq_reference" \
    >"$work/requeue/reference.log" 2>&1 || true
same_as_uninterrupted() {
    local id f bad=0
    for id in "${rq_ids[@]}"; do
        for f in metrics.parquet trajectories.parquet best.safetensors; do
            cmp -s "$requeue_runs/$id/$f" "$rq_reference/$id/$f" || { echo "  $id: $f differs"; bad=1; }
        done
    done
    return "$bad"
}
check "both interrupted runs' results equal the uninterrupted runs' byte for byte (metrics, trajectories, best parameters)" \
    same_as_uninterrupted

# 5. Summary.
echo
echo "=== summary ==="
echo "SLURM $(sinfo -V | awk '{print $2}'), node $host ($cpus CPUs), config $SLURM_CONF"
echo "smoke sweep: $n_runs runs, array job $array_job, aggregation job $aggregate_job, ${smoke_seconds}s from submission to an empty queue"
printf '  %-50s %s\n' run status
for id in $("$runs_dir/slurm/bin/trainer" sweep --config "$smoke" --list 2>/dev/null | cut -f2); do
    printf '  %-50s %s\n' "$id" "$(cat "$runs_dir/$id/status" 2>/dev/null || echo missing)"
done
echo "aggregation log ($agg_log):"
sed 's/^/  /' "$agg_log" | head -14 || true
echo "requeue sweep: array job $rq_job, ${rq_seconds}s from the interruptions to an empty queue"
for task in 0 1; do
    echo "  task $task log ($(rq_log "$task")):"
    grep -v ' val loss ' "$(rq_log "$task")" | sed 's/^/    /'
done
echo "$passed passed, $failed failed"
[ "$failed" = 0 ]
