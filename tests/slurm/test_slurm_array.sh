#!/usr/bin/env bash
# A campaign on a real Slurm: starts a private munged, slurmctld and slurmd (Debian slurm-wlm and munge; recipe of
# TOOLCHAIN.md §5), submits `rheodem sweep --slurm --submit` as a 4-task array of tiny runs, and sends two tasks
# SIGTERM mid-run with scancel: one with --full (every process of the task, as at the time limit), one with --batch
# (the batch shell only, which passes it on). Each must write a checkpoint, requeue itself, run again and continue
# from the checkpoint to the end; then `rheodem collect` must give the expected table. The daemons are stopped at
# the end, whatever happens.
#
#   bash tests/slurm/test_slurm_array.sh RHEODEM SOURCE_DIR WORKDIR
#
# Isolation from a Slurm or munge already running on the machine: everything lives under WORKDIR (state, spool,
# logs, pid files) or a fresh /tmp directory (the munge socket, key and pid file), the controller and node daemon listen on free ports picked at start,
# and the client commands read this test's slurm.conf through SLURM_CONF. Exit status 77 (skipped) when not root:
# the daemons need it. Slurm delays a requeued job by about two minutes before it may start again; the test lifts
# that delay (scontrol update StartTime=now) so that it takes well under two minutes.
set -uo pipefail
RHEODEM=$1 SOURCE=$2 WORK=$3
if [ "$(id -u)" -ne 0 ]; then
  echo "SKIP: the Slurm test starts slurmctld, slurmd and munged, which needs root (this is uid $(id -u))"
  exit 77
fi
for tool in munged slurmctld slurmd sbatch squeue scontrol scancel; do
  command -v "$tool" >/dev/null || [ -x "/usr/sbin/$tool" ] || {
    echo "FAIL: $tool is missing: bash scripts/setup.sh installs slurm-wlm and munge"
    exit 1
  }
done
export PATH=$PATH:/usr/sbin
rm -rf "$WORK" && mkdir -p "$WORK"
SD=$WORK/slurm
export SLURM_CONF=$SD/slurm.conf
# munged refuses a socket or key under a directory others may write to; the build directory's parents are not ours
# to vouch for, so its files live in a fresh directory under /tmp (sticky, which munged accepts).
MUNGE=$(mktemp -d /tmp/rheodem-slurm-test.XXXXXX)
failures=()
fail() { failures+=("$*"); echo "FAIL: $*"; }
elapsed() { echo "$(( $(date +%s) - START ))s"; }
START=$(date +%s)

stop_daemons() {
  if [ -n "${JOB:-}" ]; then
    timeout 10 scancel "$JOB" 2>/dev/null
    for _ in $(seq 1 100); do [ -z "$(timeout 5 squeue -h -j "$JOB" 2>/dev/null)" ] && break; sleep 0.2; done
  fi
  for f in "$SD/run/slurmd.pid" "$SD/run/slurmctld.pid" "$MUNGE/munged.pid"; do
    [ -f "$f" ] || continue
    p=$(cat "$f")
    kill -TERM "$p" 2>/dev/null
    for _ in $(seq 1 100); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$p" 2>/dev/null
  done
  # A step daemon of ours still there (a job cut short): it works in our log directory.
  for p in $(pgrep -x slurmstepd); do
    [[ "$(readlink "/proc/$p/cwd" 2>/dev/null)" == "$SD"* ]] && kill -KILL "$p" 2>/dev/null
  done
  rm -rf "$MUNGE"
}
trap stop_daemons EXIT

free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

start_daemons() {
  mkdir -p "$SD"/{state,spool,log,run}
  chown munge:munge "$MUNGE" && chmod 0755 "$MUNGE"
  dd if=/dev/urandom of="$MUNGE/munge.key" bs=1024 count=1 status=none
  chown munge:munge "$MUNGE/munge.key" && chmod 0400 "$MUNGE/munge.key"
  local host node=rheodemtest ctld_port slurmd_port
  host=$(hostname -s) ctld_port=$(free_port) slurmd_port=$(free_port)
  cat > "$SLURM_CONF" <<CONF
ClusterName=rheodemtest
SlurmctldHost=${host}(127.0.0.1)
SlurmctldPort=${ctld_port}
SlurmdPort=${slurmd_port}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$MUNGE/munge.socket
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
SchedulerParameters=bf_interval=1
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MailProg=/bin/true
StateSaveLocation=$SD/state
SlurmdSpoolDir=$SD/spool
SlurmctldPidFile=$SD/run/slurmctld.pid
SlurmdPidFile=$SD/run/slurmd.pid
SlurmctldLogFile=$SD/log/slurmctld.log
SlurmdLogFile=$SD/log/slurmd.log
InactiveLimit=0
KillWait=10
MinJobAge=600
Waittime=0
NodeName=${node} NodeHostname=${host} NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=1000 State=UNKNOWN
PartitionName=rheodemtest Nodes=${node} Default=YES MaxTime=INFINITE State=UP
CONF
  runuser -u munge -- munged --socket="$MUNGE/munge.socket" --key-file="$MUNGE/munge.key" \
    --pid-file="$MUNGE/munged.pid" --log-file="$MUNGE/munged.log" --seed-file="$MUNGE/munged.seed" || return 1
  slurmctld -f "$SLURM_CONF" || return 1
  slurmd -f "$SLURM_CONF" -N "$node" || return 1
  for _ in $(seq 1 150); do
    [ "$(timeout 5 sinfo -h -o %T 2>/dev/null)" = idle ] && return 0
    sleep 0.2
  done
  return 1
}

if ! start_daemons; then
  echo "FAIL: the private Slurm did not come up"; tail -n 20 "$SD"/log/*.log "$MUNGE"/munged.log 2>/dev/null
  exit 1
fi
echo "slurm up on ports of $SLURM_CONF after $(elapsed)"

# 4 tasks, 2 at a time: 2 strains x 2 seeds. Tasks 0 and 1 (strain 5, about 2e5 steps) are the ones signalled
# mid-run; tasks 2 and 3 (strain 0.4) are short.
CAMP=$WORK/campaign
cat > "$WORK/sweep.toml" <<SWEEP
base = "$SOURCE/scenes/default.toml"
realisations = 2
[set]
particles.count = 150
run.discard_strain = 0.2
run.progress_seconds = 0
output.trajectory_every = 0
[axes]
run.strain = [5.0, 0.4]
SWEEP
out=$("$RHEODEM" sweep "$WORK/sweep.toml" --out "$CAMP" --slurm --submit --throttle 2) || { echo "$out"; exit 1; }
echo "$out"
JOB=$(echo "$out" | sed -n 's/.*submitted job array \([0-9]*\).*/\1/p')
[ -n "$JOB" ] || { echo "FAIL: no job id in the output"; exit 1; }
grep -q -- '--array=0-3%2' "$CAMP/array.sbatch" || fail "array.sbatch has no --array=0-3%2"

name_of() { awk -F'\t' -v t="$1" '$1 == t { print $2 }' "$CAMP/manifest.tsv"; }
# Waits until task $1's run is in its step loop (its log has a progress-free line after setup) for a while.
wait_running() {
  local log=$CAMP/runs/$(name_of "$1")/log.txt
  for _ in $(seq 1 600); do
    if grep -q "rheodem: output in" "$log" 2>/dev/null; then sleep 1; return 0; fi
    sleep 0.1
  done
  return 1
}
# Lifts Slurm's start delay of a requeued task once it is pending again. Not at once: the node revokes the old
# launch credential when the requeued job's first run is torn down, and a relaunch within that moment is refused
# ("Job credential revoked", the task then fails) — the race Slurm's own delay avoids; 3 s clear it.
release_when_requeued() {
  for _ in $(seq 1 300); do
    if scontrol show job "${JOB}_$1" 2>/dev/null | grep -q "JobState=PENDING.*" && \
       scontrol show job "${JOB}_$1" | grep -q "Restarts=1"; then
      sleep 3
      scontrol update JobId="${JOB}_$1" StartTime=now && return 0
    fi
    sleep 0.2
  done
  return 1
}

# Sends task $1 SIGTERM with scancel option $2 and waits for its run to stop. slurmctld 22.05 answers a signal to an
# array task while other tasks of the array are pending with "Job can not be altered now" although it delivers it,
# and scancel then retries every few seconds until the requeued task runs again, and signals it once more: so
# scancel runs in the background and is stopped once the run has taken the signal.
signal_task() {
  local log=$CAMP/runs/$(name_of "$1")/log.txt
  timeout 60 scancel "$2" --signal=TERM "${JOB}_$1" &
  local scancel_pid=$!
  for _ in $(seq 1 300); do grep -q "rheodem: stopped by" "$log" 2>/dev/null && break; sleep 0.1; done
  kill "$scancel_pid" 2>/dev/null
  wait "$scancel_pid" 2>/dev/null
  grep -q "rheodem: stopped by" "$log" || fail "task $1 did not stop at scancel $2 --signal=TERM"
}
wait_running 0 || fail "task 0 did not start"
signal_task 0 --full   # every process of the task, like the time limit
wait_running 1 || fail "task 1 did not start"
signal_task 1 --batch  # the batch shell alone
echo "signalled tasks 0 (--full) and 1 (--batch) after $(elapsed)"
release_when_requeued 0 || fail "task 0 was not requeued"
release_when_requeued 1 || fail "task 1 was not requeued"
for _ in $(seq 1 600); do
  [ -z "$(timeout 5 squeue -h -j "$JOB" 2>/dev/null)" ] && break
  sleep 0.2
done
[ -z "$(timeout 5 squeue -h -j "$JOB" 2>/dev/null)" ] || fail "the array did not finish"
echo "array finished after $(elapsed)"

python3 - "$CAMP" "$JOB" <<'PY' || fail "the campaign's records"
import json, os, subprocess, sys
camp, job = sys.argv[1], sys.argv[2]
manifest = json.load(open(os.path.join(camp, "manifest.json")))
bad = []
for run in manifest["runs"]:
    d = os.path.join(camp, "runs", run["name"])
    rec = json.load(open(os.path.join(d, "task.json")))
    summary = json.load(open(os.path.join(d, "summary.json")))
    log = open(os.path.join(d, "log.txt")).read()
    signalled = run["task"] in (0, 1)
    if not summary["completed"] or rec["state"] != "done":
        bad.append(f"task {run['task']}: not done: {rec}")
    if signalled:
        if rec["attempts"] != 2 or rec["action"] != "restart" or rec.get("slurm_restarts") != 1:
            bad.append(f"task {run['task']}: expected a second attempt from the checkpoint after a requeue: {rec}")
        if "stopped by SIGTERM" not in log or "rheodem: continuing from" not in log:
            bad.append(f"task {run['task']}: its log shows no checkpoint at SIGTERM and continuation:\n{log[-3000:]}")
        if log.count("stopped by") != 1:
            bad.append(f"task {run['task']}: stopped more than once")
        if not summary.get("restarted_from_step", 0) > 0:
            bad.append(f"task {run['task']}: summary.json has no restarted_from_step")
        slurm_log = open(os.path.join(camp, "logs", f"slurm-{job}_{run['task']}.out")).read()
        if "requeueing" not in slurm_log:
            bad.append(f"task {run['task']}: the batch script did not requeue:\n{slurm_log}")
        shown = subprocess.run(["scontrol", "show", "job", f"{job}_{run['task']}"], capture_output=True, text=True).stdout
        if "Restarts=1" not in shown or "JobState=COMPLETED" not in shown:
            bad.append(f"task {run['task']}: scontrol show job: {shown}")
    elif rec["attempts"] != 1:
        bad.append(f"task {run['task']}: ran {rec['attempts']} times")
print("\n".join(bad) if bad else "records: tasks 0 and 1 checkpointed, requeued once and finished; 2 and 3 ran once")
sys.exit(1 if bad else 0)
PY

"$RHEODEM" collect "$CAMP" || fail "rheodem collect failed"
python3 - "$CAMP" <<'PY' || fail "the flow curve"
import csv, os, sys
rows = list(csv.DictReader(open(os.path.join(sys.argv[1], "flow_curve.csv"))))
ok = [r["run.strain"] for r in rows] == ["5", "0.4"] and all(r["realisations"] == "2" for r in rows) and \
     all(float(r["sigma_xy"]) > 0 and float(r["sigma_xy_stderr"]) > 0 for r in rows)
print(f"flow_curve.csv: {len(rows)} rows" + ("" if ok else f": {rows}"))
sys.exit(0 if ok else 1)
PY
status=$("$RHEODEM" sweep "$CAMP" --status)
echo "$status"
echo "$status" | grep -q "done 4, running 0, failed 0" || fail "--status does not say done 4"

echo "slurm test took $(elapsed)"
if ((${#failures[@]})); then
  echo "FAILED:"; printf '  %s\n' "${failures[@]}"
  echo "--- slurmctld.log (tail)"; tail -n 30 "$SD/log/slurmctld.log"
  for f in "$CAMP"/logs/*.out; do echo "--- $f"; cat "$f"; done
  exit 1
fi
echo "slurm campaign: all checks passed"
