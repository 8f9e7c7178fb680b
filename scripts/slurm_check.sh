#!/usr/bin/env bash
# The README's Slurm recipe, run for real on this one machine.
#
# Starts a single-node Slurm cluster (Debian's slurm-wlm + munge, as plain
# daemons: no systemd), submits a 2-task job array of `scage bench` (each task
# takes its shard from SLURM_ARRAY_TASK_ID/COUNT, as in the README), waits,
# runs `scage bench merge`, and checks that the merged report.md equals a
# one-machine run of the same bench byte for byte up to its compute section
# (wall-clock seconds per step, the only numbers that vary run to run). Stops everything it
# started, by pid, and removes its files, whatever happens.
#
#   usage: scripts/slurm_check.sh [path/to/scage]   (default: $SCAGE, else the
#          test build under ${CARGO_TARGET_DIR:-target}/debug/scage)
#
# Needs root (it writes a munge key only if none exists, and runs the daemons
# as root); installs slurm-wlm and munge with apt when missing. Exit 0 only
# when the reports match. Ports 16817/16818 keep it clear of a real cluster's
# daemons on 6817/6818.
set -euo pipefail

SCAGE="${1:-${SCAGE:-${CARGO_TARGET_DIR:-$(dirname "$0")/../target}/debug/scage}}"
fail() { echo "slurm_check: $*" >&2; exit 1; }
[ -x "$SCAGE" ] || fail "no scage binary at $SCAGE (build it with 'cargo test --locked --no-run', or pass its path)"
SCAGE="$(cd "$(dirname "$SCAGE")" && pwd)/$(basename "$SCAGE")"
[ "$(id -u)" = 0 ] || fail "run as root (the single-node cluster's daemons run as root)"

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  echo "slurm_check: installing slurm-wlm and munge"
  DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends slurm-wlm munge >/dev/null \
    || fail "could not install slurm-wlm and munge with apt-get"
fi

WORK="$(mktemp -d /tmp/scage-slurm.XXXXXX)"
PIDS=()
cleanup() {
  local rc=$?
  if [ -n "${JOB:-}" ]; then scancel "$JOB" 2>/dev/null || true; fi
  for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${PIDS[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2>/dev/null || true
  done
  if [ "$rc" != 0 ]; then
    for log in "$WORK"/*.log; do
      [ -f "$log" ] && { echo "--- $log (last lines)"; tail -n 15 "$log"; } >&2
    done
  fi
  rm -rf "$WORK"
  exit "$rc"
}
trap cleanup EXIT INT TERM

# munge: reuse a running munged (a real cluster's), else start one as the munge user.
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  mkdir -p /run/munge /var/log/munge /var/lib/munge /etc/munge
  chown munge:munge /run/munge /var/log/munge /var/lib/munge
  if [ ! -s /etc/munge/munge.key ]; then
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    chown munge:munge /etc/munge/munge.key
    chmod 400 /etc/munge/munge.key
  fi
  # The pid file lives where the munge user may write.
  MUNGE_PID=/run/munge/scage-check.pid
  rm -f "$MUNGE_PID"
  runuser -u munge -- /usr/sbin/munged --pid-file="$MUNGE_PID" \
    || fail "munged did not start"
  for _ in $(seq 50); do [ -s "$MUNGE_PID" ] && break; sleep 0.1; done
  [ -s "$MUNGE_PID" ] || fail "munged wrote no pid file"
  PIDS+=("$(cat "$MUNGE_PID")")
  munge -n | unmunge >/dev/null || fail "munge does not answer after starting munged"
fi

# A one-node slurm.conf: this host, as many CPUs as it has.
HOST="$(hostname -s)"
NODE="$(slurmd -C | head -n 1)"
case "$NODE" in NodeName=*) ;; *) fail "slurmd -C gave no node line: $NODE" ;; esac
mkdir -p "$WORK/state" "$WORK/spool"
cat > "$WORK/slurm.conf" <<EOF
ClusterName=scagecheck
SlurmctldHost=$HOST
SlurmUser=root
SlurmdUser=root
SlurmctldPort=16817
SlurmdPort=16818
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/slurmctld.pid
SlurmdPidFile=$WORK/slurmd.pid
SlurmctldLogFile=$WORK/slurmctld.log
SlurmdLogFile=$WORK/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
$NODE State=UNKNOWN
PartitionName=check Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$WORK/slurm.conf"

slurmctld -D -f "$SLURM_CONF" >"$WORK/slurmctld.out.log" 2>&1 &
PIDS+=("$!")
slurmd -D -f "$SLURM_CONF" >"$WORK/slurmd.out.log" 2>&1 &
PIDS+=("$!")
for _ in $(seq 60); do
  state="$(sinfo -h -n "$HOST" -o %T 2>/dev/null || true)"
  case "$state" in idle*|mix*|alloc*) break ;; esac
  sleep 1
done
case "${state:-}" in idle*|mix*|alloc*) ;; *) fail "Slurm did not start: node $HOST is '${state:-unreachable}' after 60 s" ;; esac
echo "slurm_check: single-node cluster up ($NODE)"

# A small bench: proc:tiny, two policies, two runs, few steps (4 episodes).
BENCH=(bench --suite "$WORK/suite.json" --policies frontier,scage --starts 1 --runs 2 --steps 10)
cat > "$WORK/suite.json" <<'EOF'
{ "name": "slurm-check", "scenes": [ { "scene": "proc:tiny" } ] }
EOF

# The README's recipe: an array job, each task a shard of its own folder.
cat > "$WORK/bench.sbatch" <<EOF
#!/bin/bash
#SBATCH --array=0-1 --output=$WORK/task_%a.log --time=00:30:00
"$SCAGE" ${BENCH[*]} --out "$WORK/shard_\$SLURM_ARRAY_TASK_ID"
EOF
JOB="$(sbatch --parsable "$WORK/bench.sbatch")" || fail "sbatch refused the job"
echo "slurm_check: submitted array job $JOB; waiting"
for _ in $(seq 1200); do
  [ -z "$(squeue -h -j "$JOB" 2>/dev/null)" ] && break
  sleep 1
done
[ -z "$(squeue -h -j "$JOB" 2>/dev/null)" ] || fail "job $JOB still queued or running after 20 min"
JOB=""
for t in 0 1; do
  [ -d "$WORK/shard_$t/episodes" ] || fail "array task $t wrote no episodes (see task_$t.log)"
done
n0=$(find "$WORK/shard_0/episodes" -name '*.json' ! -name '*.failed.json' | wc -l)
n1=$(find "$WORK/shard_1/episodes" -name '*.json' ! -name '*.failed.json' | wc -l)
[ "$n0" -ge 1 ] && [ "$n1" -ge 1 ] && [ $((n0 + n1)) = 4 ] \
  || fail "shards hold $n0 + $n1 episodes, expected a split of 4 with both non-empty"

"$SCAGE" bench merge "$WORK/shard_0" "$WORK/shard_1" --out "$WORK/merged" >"$WORK/merge.log" 2>&1 \
  || fail "scage bench merge failed (see merge.log)"
# The same bench on one machine, outside Slurm.
env -u SLURM_ARRAY_TASK_ID -u SLURM_ARRAY_TASK_COUNT \
  "$SCAGE" "${BENCH[@]}" --out "$WORK/single" >"$WORK/single.log" 2>&1 \
  || fail "the one-machine bench failed (see single.log)"
# Everything before the compute section (the only wall-clock numbers) must match exactly.
for r in single merged; do
  grep -q '^### Compute per step' "$WORK/$r/report.md" || fail "$r/report.md has no compute section"
done
results() { sed '/^### Compute per step/,$d' "$1"; }
if ! diff -u <(results "$WORK/single/report.md") <(results "$WORK/merged/report.md"); then
  fail "the merged report differs from the one-machine run's"
fi
echo "slurm_check: OK, array job shards $n0 + $n1 episodes; merged report.md equals the one-machine run's (results; compute seconds are wall-clock)"
