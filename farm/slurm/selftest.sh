#!/usr/bin/env bash
# The Slurm self-test: brings up a one-node Slurm cluster on this machine, renders
# the quickstart with farm/slurm/render.sbatch as job arrays, and checks that every
# frame is byte-identical to a single-process render. Run it as root on a Debian or
# Ubuntu machine from the repository:
#
#   sudo farm/slurm/selftest.sh
#
# What it does, in order:
#   1. installs Debian's slurm-wlm (slurmctld, slurmd, the clients) and munge with
#      apt-get when any of them is missing;
#   2. writes a minimal slurm.conf and a munge key into a new temporary folder, and
#      starts munged, slurmctld and slurmd from it (non-default ports and sockets, so
#      that a Slurm or munge already on the machine is left alone);
#   3. renders the quickstart with one process (`--threads 1`), the reference;
#   4. submits render.sbatch as an array of 4 tasks with `--shard auto`; once task 1
#      has finished a frame, `scontrol requeue` kills it in the middle of its next one
#      and puts it back in the queue; the requeued task resumes (`--resume`) and
#      finishes its frames;
#   5. submits render.sbatch as an array of 4 tasks with `--claim`, and `scancel`s
#      the first task that finished a frame in the middle of its next one: the other
#      tasks take its claim over;
#   6. checks after each array that every task ended as it should, that the folder
#      holds exactly the reference's frames, byte for byte, no temporary file and no
#      claim, and that `snowfall status` says complete (exit 0);
#   7. stops exactly the daemons it started, and removes the temporary folder (kept
#      on failure, for its logs).
#
# Environment:
#   SNOWFALL                 the binary to test (default: cargo build --release)
#   SNOWFALL_REQUIRE_SLURM=1 fail instead of skipping when the test cannot run here
#                            (not root, no apt-get); .ci/run sets it
#   SNOWFALL_SLURM_PORT      slurmctld's port (default 16817; slurmd takes the next)
#   SNOWFALL_SLURM_FRAMES    frames of the quickstart to render (default: all 48)
#   SNOWFALL_SLURM_BENCH=1   also time arrays of 1, 2 and 4 tasks (1 thread each)
#   SNOWFALL_SLURM_KEEP=1    keep the temporary folder
#
# Exit: 0 passed (or skipped, saying why), 1 failed.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
SBATCH_SCRIPT="$ROOT/farm/slurm/render.sbatch"
CONFIG="$ROOT/configs/quickstart.toml"
START=$(date +%s)

say() { echo "slurm self-test: $*"; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }
fail() {
  echo "slurm self-test: FAILED: $*" >&2
  exit 1
}
skip() {
  if [ -n "${SNOWFALL_REQUIRE_SLURM:-}" ]; then
    fail "cannot run here: $* (SNOWFALL_REQUIRE_SLURM is set)"
  fi
  say "skipped: $*"
  exit 0
}

[ "$(id -u)" = 0 ] || skip "it must run as root (it installs slurm-wlm and munge with apt-get and starts their daemons)"

# 1. The packages.
have_slurm() {
  command -v slurmctld && command -v slurmd && command -v sbatch && command -v munged
} >/dev/null 2>&1
if ! have_slurm; then
  command -v apt-get >/dev/null 2>&1 || skip "slurm-wlm and munge are not installed and there is no apt-get to install them"
  say "installing slurm-wlm and munge with apt-get"
  export DEBIAN_FRONTEND=noninteractive
  APT_LOG=$(mktemp /tmp/snowfall-slurm-apt.XXXXXX.log)
  if ! apt-get install -y -q --no-install-recommends slurm-wlm munge >"$APT_LOG" 2>&1; then
    apt-get update -q >>"$APT_LOG" 2>&1 || true
    apt-get install -y -q --no-install-recommends slurm-wlm munge >>"$APT_LOG" 2>&1 ||
      fail "apt-get install slurm-wlm munge failed; its log: $APT_LOG"
  fi
  rm -f "$APT_LOG"
  have_slurm || fail "slurm-wlm is installed but slurmctld, slurmd, sbatch or munged is not on PATH"
fi
say "$(slurmctld -V), $(munged -V 2>&1 | head -1)"

# The binary under test.
if [ -z "${SNOWFALL:-}" ]; then
  (cd "$ROOT" && cargo build --release --quiet --bin snowfall)
  SNOWFALL="${CARGO_TARGET_DIR:-$ROOT/target}/release/snowfall"
fi
SNOWFALL=$(realpath "$SNOWFALL")
[ -x "$SNOWFALL" ] || fail "no snowfall binary at $SNOWFALL"
export SNOWFALL
say "binary $SNOWFALL ($("$SNOWFALL" --version))"

# 2. The cluster, in a temporary folder of its own.
T=$(mktemp -d /tmp/snowfall-slurm.XXXXXX)
chmod 700 "$T"
PIDS=()
JOBS=()
cleanup() {
  local rc=$?
  set +e
  for j in "${JOBS[@]}"; do scancel "$j" >/dev/null 2>&1; done
  [ ${#JOBS[@]} -gt 0 ] && sleep 1
  # Stop exactly the daemons this script started, newest first.
  for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
    kill "${PIDS[i]}" 2>/dev/null
    for _ in $(seq 50); do kill -0 "${PIDS[i]}" 2>/dev/null || break; sleep 0.1; done
    kill -9 "${PIDS[i]}" 2>/dev/null
    wait "${PIDS[i]}" 2>/dev/null
  done
  if [ $rc -ne 0 ] || [ -n "${SNOWFALL_SLURM_KEEP:-}" ]; then
    echo "slurm self-test: logs and frames kept in $T" >&2
  else
    rm -rf "$T"
  fi
  exit $rc
}
trap cleanup EXIT
trap 'exit 1' INT TERM

mkdir -p "$T/munge" "$T/ctld" "$T/spool" "$T/work/logs"
chmod 700 "$T/munge"
dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$T/munge/munge.key"
SOCKET="$T/munge/munge.socket"
munged --foreground --force --key-file="$T/munge/munge.key" --socket="$SOCKET" \
  --pid-file="$T/munge/munged.pid" --log-file="$T/munge/munged.log" \
  --seed-file="$T/munge/munged.seed" >"$T/munge/stdout.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 50); do [ -S "$SOCKET" ] && break; sleep 0.1; done
[ -S "$SOCKET" ] || fail "munged did not start: $(tail -3 "$T/munge/munged.log" 2>/dev/null)"

NODE=$(hostname -s)
PORT=${SNOWFALL_SLURM_PORT:-16817}
# The node as slurmd sees this machine (CPUs, sockets, cores, threads, memory).
HARDWARE=$(slurmd -C | head -1 | sed -e 's/^NodeName=[^ ]* //' -e 's/RealMemory=[0-9]*//')
CPUS=$(echo "$HARDWARE" | sed -n 's/.*CPUs=\([0-9]*\).*/\1/p')
export SLURM_CONF="$T/slurm.conf"
cat >"$SLURM_CONF" <<EOF
# A one-node cluster for snowfall's self-test (farm/slurm/selftest.sh).
ClusterName=snowfall-selftest
SlurmctldHost=$NODE(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$SOCKET
CredType=cred/munge
StateSaveLocation=$T/ctld
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
MpiDefault=none
ReturnToService=2
MinJobAge=600
KillWait=5
NodeName=$NODE NodeAddr=127.0.0.1 $HARDWARE State=UNKNOWN
PartitionName=selftest Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -D -i -f "$SLURM_CONF" >"$T/slurmctld.stdout" 2>&1 &
PIDS+=($!)
slurmd -D -f "$SLURM_CONF" -N "$NODE" >"$T/slurmd.stdout" 2>&1 &
PIDS+=($!)
node_ready() { sinfo -h -n "$NODE" -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; }
for _ in $(seq 60); do node_ready && break; sleep 0.5; done
node_ready || fail "the node did not come up: $(sinfo -h 2>&1 | head -2); slurmctld: $(tail -3 "$T/slurmctld.log" 2>/dev/null); slurmd: $(tail -3 "$T/slurmd.log" 2>/dev/null)"
say "cluster up in $(($(date +%s) - START)) s: node $NODE, $CPUS CPUs, partition selftest"

# 3. The reference: one process.
SET=()
if [ -n "${SNOWFALL_SLURM_FRAMES:-}" ]; then
  SET=(--set "output.frames=$SNOWFALL_SLURM_FRAMES")
fi
t0=$(date +%s.%N)
"$SNOWFALL" render "$CONFIG" --out "$T/reference" --threads 1 --quiet "${SET[@]}"
t1=$(date +%s.%N)
REFERENCE_S=$(elapsed "$t0" "$t1")
FRAMES=$(find "$T/reference" -name 'frame_*.png' | wc -l)
[ "$FRAMES" -gt 0 ] || fail "the reference render wrote no frame"
say "reference: $FRAMES frames with one process in ${REFERENCE_S} s"

# The state of every task of array job $1, one "TASK STATE EXITCODE RESTARTS" a line.
tasks_of() {
  scontrol -o show job "$1" 2>/dev/null | tr ' ' '\n' |
    awk -F= '$1=="ArrayTaskId"{t=$2} $1=="JobState"{s=$2} $1=="Restarts"{r=$2} $1=="ExitCode"{print t, s, $2, r}' |
    sort -n
}
# Waits until no task of array job $1 is pending or running (at most $2 seconds).
wait_array() {
  local deadline=$(($(date +%s) + $2))
  while squeue -h -j "$1" 2>/dev/null | grep -q .; do
    [ "$(date +%s)" -lt "$deadline" ] || fail "job $1 still running after $2 s: $(squeue -h -j "$1" | head -4)"
    sleep 0.5
  done
}
# Waits until the log $1 shows at least one rendered frame (at most $2 seconds).
wait_frame() {
  local deadline=$(($(date +%s) + $2))
  until [ -f "$1" ] && grep -q '^frame .* s -> ' "$1"; do
    [ "$(date +%s)" -lt "$deadline" ] || fail "no frame in $1 after $2 s"
    sleep 0.1
  done
}
# Checks the folder $1 against the reference.
check_frames() {
  local out=$1 n
  n=$(find "$out" -name 'frame_*.png' | wc -l)
  [ "$n" = "$FRAMES" ] || fail "$out holds $n frames, the reference $FRAMES"
  for f in "$T/reference"/frame_*.png; do
    cmp -s "$f" "$out/$(basename "$f")" || fail "$out/$(basename "$f") differs from the single-process render"
  done
  if find "$out" -name '*.partial' | grep -q .; then
    fail "temporary files left in $out: $(find "$out" -name '*.partial' | head -3)"
  fi
  if [ -d "$out/.claims" ] && find "$out/.claims" -type f | grep -q .; then
    fail "claims left in $out/.claims: $(ls -A "$out/.claims" | head -3)"
  fi
  "$SNOWFALL" status "$out" >"$T/status.txt" || fail "snowfall status $out exited $? ($(tail -2 "$T/status.txt"))"
}
submit() { # NAME MODE ARRAY -> job id
  SNOWFALL_MODE=$2 sbatch --parsable --chdir="$T/work" --array="$3" --job-name="$1" \
    "$SBATCH_SCRIPT" "$CONFIG" "$T/$1" "${SET[@]}" | cut -d';' -f1
}

# 4. Shards, with a task killed in the middle of a frame and requeued.
t0=$(date +%s.%N)
JOB=$(submit shards shard 0-3)
JOBS+=("$JOB")
say "shards: job $JOB, array 0-3, --shard auto --resume"
LOG="$T/work/logs/snowfall-${JOB}_1.log"
wait_frame "$LOG" 300
scontrol requeue "${JOB}_1"
say "shards: task 1 requeued after $(grep -c '^frame .* s -> ' "$LOG") frame(s), in the middle of the next"
# A requeued job waits for a begin time some two minutes away: let it start at once.
for _ in $(seq 50); do
  squeue -h -j "${JOB}_1" -o %T 2>/dev/null | grep -q PENDING && break
  sleep 0.1
done
scontrol update JobId="${JOB}_1" StartTime=now
wait_array "$JOB" 600
t1=$(date +%s.%N)
tasks_of "$JOB" >"$T/shards.tasks"
[ "$(wc -l <"$T/shards.tasks")" = 4 ] || fail "shards: expected 4 tasks: $(cat "$T/shards.tasks")"
while read -r task state code restarts; do
  [ "$state" = COMPLETED ] && [ "$code" = 0:0 ] || fail "shards: task $task ended $state with exit code $code"
  if [ "$task" = 1 ]; then
    [ "$restarts" -ge 1 ] || fail "shards: task 1 was not requeued (restarts $restarts)"
  fi
done <"$T/shards.tasks"
grep -q 'attempt 2' "$LOG" || fail "shards: the log of task 1 shows no second attempt"
KEPT=$(sed -n '/attempt 2/,$p' "$LOG" | grep -c 'complete, kept' || true)
[ "$KEPT" -ge 1 ] || fail "shards: the requeued task 1 kept none of the frames of its first attempt"
check_frames "$T/shards"
say "shards: passed in $(elapsed "$t0" "$t1") s (the requeued task kept $KEPT frame(s) of its first attempt)"

# 5. Claims, with a task cancelled in the middle of a frame.
t0=$(date +%s.%N)
JOB=$(submit claims claim 0-3)
JOBS+=("$JOB")
say "claims: job $JOB, array 0-3, --claim"
# The first task to render a frame (one of those the node runs first) is cancelled.
deadline=$(($(date +%s) + 300))
VICTIM=
until [ -n "$VICTIM" ]; do
  for LOG in "$T/work/logs/snowfall-${JOB}"_*.log; do
    if [ -f "$LOG" ] && grep -v 'complete, kept' "$LOG" | grep -q '^frame .* s -> '; then
      VICTIM=${LOG##*_}
      VICTIM=${VICTIM%.log}
      break
    fi
  done
  [ -n "$VICTIM" ] || [ "$(date +%s)" -lt "$deadline" ] || fail "claims: no task rendered a frame in 300 s"
  [ -n "$VICTIM" ] || sleep 0.1
done
scancel "${JOB}_$VICTIM"
say "claims: task $VICTIM cancelled after $(grep -c '^frame .* s -> ' "$LOG") frame(s), in the middle of the next"
wait_array "$JOB" 600
t1=$(date +%s.%N)
tasks_of "$JOB" >"$T/claims.tasks"
while read -r task state code _; do
  if [ "$task" = "$VICTIM" ]; then
    [ "$state" = CANCELLED ] || fail "claims: task $VICTIM ended $state, not CANCELLED"
  else
    [ "$state" = COMPLETED ] && [ "$code" = 0:0 ] || fail "claims: task $task ended $state with exit code $code"
  fi
done <"$T/claims.tasks"
check_frames "$T/claims"
# The frames rendered, by their progress lines (a kept frame's says so).
cat "$T"/work/logs/snowfall-"${JOB}"_*.log | grep '^frame .* s -> ' | grep -v 'complete, kept' |
  awk '{ print $2 }' | sort -n >"$T/claims.rendered"
TWICE=$(uniq -d "$T/claims.rendered" | tr '\n' ' ')
[ -z "$TWICE" ] || fail "claims: frame(s) $TWICE rendered twice, with no lease run out"
RENDERED=$(wc -l <"$T/claims.rendered")
# Each frame rendered once: the frame cut short printed no line and was rendered by
# the task that took its claim over. (Should the cancel land after the frame was in
# place but before its line, the frame has no line at all: one fewer.)
[ "$RENDERED" = "$FRAMES" ] || [ "$RENDERED" = $((FRAMES - 1)) ] ||
  fail "claims: $RENDERED frames rendered for $FRAMES"
say "claims: passed in $(elapsed "$t0" "$t1") s (no frame rendered twice: $RENDERED progress lines for $FRAMES frames; one more cut short)"

# Optional: the speed-up of arrays of 1, 2 and 4 tasks of one thread each against
# one process of one thread, timed again now (the machine's load changes), each from
# sbatch to the array's end. The node runs as many tasks at once as it has CPUs.
if [ -n "${SNOWFALL_SLURM_BENCH:-}" ]; then
  t0=$(date +%s.%N)
  "$SNOWFALL" render "$CONFIG" --out "$T/bench-one" --threads 1 --quiet "${SET[@]}"
  t1=$(date +%s.%N)
  ONE=$(elapsed "$t0" "$t1")
  say "bench: one process, 1 thread: $ONE s for $FRAMES frames (load average $(cut -d' ' -f1-3 /proc/loadavg))"
  # What the machine gives one process on all its CPUs now, for comparison.
  t0=$(date +%s.%N)
  "$SNOWFALL" render "$CONFIG" --out "$T/bench-threads" --threads "$CPUS" --quiet "${SET[@]}"
  t1=$(date +%s.%N)
  TOOK=$(elapsed "$t0" "$t1")
  say "bench: one process, $CPUS threads: $TOOK s, speed-up $(awk -v a="$ONE" -v b="$TOOK" 'BEGIN { printf "%.2f", a / b }')"
  for n in 1 2 4; do
    t0=$(date +%s.%N)
    JOB=$(submit "bench$n" shard "0-$((n - 1))")
    JOBS+=("$JOB")
    wait_array "$JOB" 900
    t1=$(date +%s.%N)
    check_frames "$T/bench$n"
    TOOK=$(elapsed "$t0" "$t1")
    say "bench: $n task(s) of 1 thread: $TOOK s from sbatch to the last frame, speed-up $(awk -v a="$ONE" -v b="$TOOK" 'BEGIN { printf "%.2f", a / b }') (at most $CPUS at once on this node; load average $(cut -d' ' -f1-3 /proc/loadavg))"
  done
fi

say "passed in $(($(date +%s) - START)) s"
