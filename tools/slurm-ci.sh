#!/usr/bin/env bash
# CI step: a 4-point transient study as a Slurm job array on a
# single-node cluster started here (root, no systemd), collected and compared
# bit for bit with the same study run locally.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
t_start=$SECONDS

say() { echo "slurm-ci: $*"; }
fail() {
  echo "slurm-ci: FAILED: $*" >&2
  exit 1
}

if [[ $(id -u) -ne 0 ]]; then
  fail "must run as root (it installs packages and starts munged, slurmctld, slurmd)"
fi

# --- packages -----------------------------------------------------------------
if ! command -v sbatch >/dev/null 2>&1; then
  say "installing slurm-wlm and munge"
  apt-get update >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends slurm-wlm munge >/dev/null
fi

# The node name Slurm expects is the short host name (the kernel's, when the
# hostname tool is missing on a minimal image).
NODE=$(hostname -s 2>/dev/null || cut -d. -f1 /proc/sys/kernel/hostname)
STATE=/var/spool/slurm-usm-ci # ctld/ (state), d/ (slurmd spool), log/
LOG=$STATE/log
CONF=/etc/slurm/slurm.conf
WORK=$(mktemp -d /tmp/usm-slurm-ci.XXXXXX)
started_pids=()
jobid=""

cleanup() {
  local rc=$?
  set +e
  [[ -n $jobid ]] && scancel "$jobid" 2>/dev/null
  # Reverse order: slurmd, slurmctld, then munged.
  for ((i = ${#started_pids[@]} - 1; i >= 0; i--)); do
    kill "${started_pids[i]}" 2>/dev/null
  done
  for pid in "${started_pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2>/dev/null
  done
  rm -rf "$WORK"
  exit "$rc"
}
trap cleanup EXIT

show_logs() {
  for f in "$LOG"/*; do
    [[ -f $f ]] || continue
    echo "---- $f (last 60 lines)" >&2
    tail -n 60 "$f" >&2
  done
  [[ -f /var/log/munge/munged.log ]] && { echo "---- munged.log" >&2; tail -n 20 /var/log/munge/munged.log >&2; }
  return 0
}

# --- munge --------------------------------------------------------------------
mkdir -p /etc/munge /run/munge /var/log/munge /var/lib/munge
chown munge:munge /etc/munge /run/munge /var/log/munge /var/lib/munge
chmod 700 /etc/munge /var/log/munge
chmod 711 /var/lib/munge
chmod 755 /run/munge
if [[ ! -s /etc/munge/munge.key ]]; then
  say "creating /etc/munge/munge.key"
  mungekey --create --keyfile=/etc/munge/munge.key 2>/dev/null ||
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none
fi
chown munge:munge /etc/munge/munge.key
chmod 400 /etc/munge/munge.key

munge_ok() { munge -n 2>/dev/null | unmunge >/dev/null 2>&1; }
if munge_ok; then
  say "munged already running"
else
  setpriv --reuid=munge --regid=munge --init-groups munged -F >"$WORK/munged.out" 2>&1 &
  started_pids+=($!)
  for _ in $(seq 50); do munge_ok && break; sleep 0.1; done
  if ! munge_ok; then
    # As root if the munge user cannot.
    say "munged as munge failed ($(tail -n 1 "$WORK/munged.out")); trying --force as root"
    munged -F --force >"$WORK/munged.out" 2>&1 &
    started_pids+=($!)
    for _ in $(seq 50); do munge_ok && break; sleep 0.1; done
  fi
  munge_ok || { cat "$WORK/munged.out" >&2; show_logs; fail "munge -n | unmunge does not work"; }
  say "munged started"
fi

# --- slurm.conf -----------------------------------------------------------------
CPUS=$(nproc)
# free -m's total, from /proc (procps may be missing on a fresh machine).
MEM_MB=$(awk '/^MemTotal:/ {print int($2 / 1024)}' /proc/meminfo)
REAL_MB=$((MEM_MB * 9 / 10))
rm -rf "$STATE"
mkdir -p "$STATE/ctld" "$STATE/d" "$LOG" /etc/slurm
if [[ -f $CONF ]] && ! grep -q '^# usm slurm-ci' "$CONF"; then
  cp "$CONF" "$CONF.before-usm-ci"
  say "saved the existing $CONF as $CONF.before-usm-ci"
fi
cat >"$CONF" <<EOF
# usm slurm-ci: a single-node cluster for tools/slurm-ci.sh
ClusterName=usm-ci
SlurmctldHost=$NODE(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$LOG/slurmctld.log
SlurmdLogFile=$LOG/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$REAL_MB State=UNKNOWN
PartitionName=debug Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
say "wrote $CONF: node $NODE, $CPUS CPUs, RealMemory $REAL_MB MB (of $MEM_MB)"

# --- daemons ------------------------------------------------------------------
# Pids of processes named $1 (no pgrep: procps may be missing).
pids_of() {
  local f
  for f in /proc/[0-9]*/comm; do
    [[ $(cat "$f" 2>/dev/null) == "$1" ]] && { f=${f#/proc/}; echo -n "${f%/comm} "; }
  done
  return 0
}
running=$(pids_of slurmctld)$(pids_of slurmd)
[[ -z $running ]] || fail "a slurmctld or slurmd is already running (pids ${running% }); stop it first"
slurmctld -D >"$LOG/slurmctld.out" 2>&1 &
started_pids+=($!)
slurmd -D >"$LOG/slurmd.out" 2>&1 &
started_pids+=($!)

state=""
for _ in $(seq 60); do
  state=$(sinfo -h -N -n "$NODE" -o '%t' 2>/dev/null | head -n 1 || true)
  [[ $state == idle ]] && break
  # Refused by slurmctld (e.g. fewer CPUs or less memory than configured).
  [[ $state == inval* || $state == drain* ]] && break
  for pid in "${started_pids[@]}"; do
    kill -0 "$pid" 2>/dev/null || { show_logs; fail "a daemon (pid $pid) exited"; }
  done
  sleep 1
done
if [[ $state != idle ]]; then
  sinfo -R >&2 || true
  show_logs
  fail "node $NODE is not idle (state '${state:-none}', waited at most 60 s; reason and logs above)"
fi
say "cluster up: $(sinfo -h -o '%P %a %D %t %N')"

# --- usm ----------------------------------------------------------------------
# USM_PROFILE: the cargo profile to build (default release; CI gives test,
# whose binary `cargo test` has built already).
PROFILE=${USM_PROFILE:-release}
case $PROFILE in
  dev | test) PROFILE_DIR=debug ;;
  *) PROFILE_DIR=$PROFILE ;;
esac
t0=$SECONDS
cargo build --profile "$PROFILE" --quiet
say "usm built in $((SECONDS - t0)) s ($PROFILE profile)"
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
USM=$(realpath "$TARGET/$PROFILE_DIR/usm")
[[ -x $USM ]] || fail "no usm binary at $USM"

STUDY=$WORK/slurm-ci.toml
cat >"$STUDY" <<EOF
name = "slurm-ci"
description = "usr60-operation-400v, 0.1 ms from rest at four voltages"
base = "$ROOT/scenarios/usr60-operation-400v.toml"
engine = "transient"

[set]
duration_s = 1e-4

[[sweep]]
parameter = "voltage_v"
values = [250.0, 300.0, 350.0, 400.0]
EOF

OUT_SLURM=$WORK/out-slurm
OUT_LOCAL=$WORK/out-local
"$USM" study "$STUDY" --slurm "$WORK/slurm" --out "$OUT_SLURM"
grep -q "^exec '$USM' study" "$WORK/slurm/study.sbatch" ||
  fail "the batch script does not call $USM by its absolute path: $(grep '^exec' "$WORK/slurm/study.sbatch")"

t0=$SECONDS
out=$(sbatch --parsable --wait "$WORK/slurm/study.sbatch" 2>&1) || {
  echo "$out" >&2
  cat "$WORK"/slurm/logs/* >&2 2>/dev/null || true
  show_logs
  fail "sbatch --wait: the job array failed"
}
jobid=${out%%;*}
say "job array $jobid finished in $((SECONDS - t0)) s; task logs:"
cat "$WORK"/slurm/logs/*.out
jobid=""
"$USM" study "$STUDY" --collect --out "$OUT_SLURM"

t0=$SECONDS
"$USM" study "$STUDY" --jobs 2 --out "$OUT_LOCAL" --quiet
say "local run in $((SECONDS - t0)) s"

# summary.csv and summary.json hold no wall times and no paths (the
# per-point wall times are in points/*.json), so the whole files must match.
for f in summary.csv summary.json; do
  if ! cmp "$OUT_SLURM/$f" "$OUT_LOCAL/$f"; then
    diff "$OUT_SLURM/$f" "$OUT_LOCAL/$f" >&2 || true
    fail "$f of the Slurm run differs from the local run's"
  fi
done
rows=$(($(wc -l <"$OUT_SLURM/summary.csv") - 1))
[[ $rows -eq 4 ]] || fail "summary.csv has $rows rows, not 4"
say "summary.csv and summary.json identical (4 points); ok in $((SECONDS - t_start)) s"
