#!/usr/bin/env bash
# A one-node Slurm of its own in one folder, on 127.0.0.1 only: munged, slurmctld and slurmd (Debian's
# munge and slurm-wlm), for the load test and for trying the array scripts by hand. Not a cluster's setup.
#
#   local-slurm.sh start DIR [CTLD_PORT [WATCH_PID [LIFETIME_S]]]   # prints: export SLURM_CONF=DIR/slurm.conf
#   local-slurm.sh stop DIR
#
# Everything lives in DIR but for the sockets: munge's and slurmd's spool (where its steps' sockets are) are
# in a folder of its own under /tmp, since a socket's path has at most 108 bytes (DIR/runtime names it).
# In DIR: the munge key, slurm.conf, state, spool, logs and pid files; the
# daemons run as the calling user (root in a container: SlurmUser=root). Ports CTLD_PORT (default 16817)
# and CTLD_PORT+1 (slurmd), both bound to 127.0.0.1 (CommunicationParameters=NoInAddrAny,NoCtldInAddrAny).
# The node has the host's cores; ProctrackType=proctrack/linuxproc and TaskPlugin=task/none (no cgroups),
# no accounting. `start` waits (at most 30 s) until the node is idle, and stops what it started otherwise.
# `stop` kills the daemons of DIR by their pid files only, and waits (at most 10 s) until they are gone.
# WATCH_PID (a test's process): a watcher of its own session stops the daemons as soon as that process is
# gone, however it ended (killed by a timeout too), or after LIFETIME_S seconds (default 600) at the latest.
set -euo pipefail

usage() {
  echo "usage: $0 start DIR [CTLD_PORT] | stop DIR" >&2
  exit 2
}
[ $# -ge 2 ] || usage
cmd=$1
mkdir -p "$2"
dir=$(cd "$2" && pwd)

stop() {
  local pids=() f pid
  for f in "$dir/slurmd.pid" "$dir/slurmctld.pid" "$dir/munge/munged.pid"; do
    [ -s "$f" ] || continue
    pid=$(cat "$f")
    if kill -0 "$pid" 2>/dev/null; then
      kill "$pid" 2>/dev/null || true
      pids+=("$pid")
    fi
  done
  for _ in $(seq 100); do
    local alive=0
    for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ $alive -eq 0 ] && break
    sleep 0.1
  done
  for pid in "${pids[@]}"; do kill -9 "$pid" 2>/dev/null || true; done
  rm -f "$dir/slurmd.pid" "$dir/slurmctld.pid" "$dir/munge/munged.pid"
  if [ -s "$dir/runtime" ]; then
    rm -rf "$(cat "$dir/runtime")"
    rm -f "$dir/runtime"
  fi
  # The watcher, unless it is the one stopping.
  if [ -s "$dir/watcher.pid" ]; then
    pid=$(cat "$dir/watcher.pid")
    if [ "$pid" != "$PPID" ]; then kill "$pid" 2>/dev/null || true; fi
    rm -f "$dir/watcher.pid"
  fi
}

case $cmd in
  stop)
    stop
    exit 0
    ;;
  start) ;;
  *) usage ;;
esac

port=${3:-16817}
watch=${4:-}
lifetime=${5:-600}
for b in munged slurmctld slurmd; do
  command -v "$b" >/dev/null 2>&1 || [ -x "/usr/sbin/$b" ] ||
    { echo "$0: $b is not installed (Debian: munge, slurm-wlm)" >&2; exit 3; }
done
PATH=$PATH:/usr/sbin
node=moura-node
mkdir -p "$dir/munge" "$dir/state" "$dir/log"
chmod 755 "$dir"
chmod 711 "$dir/munge"
if [ ! -s "$dir/munge/munge.key" ]; then
  dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
  chmod 600 "$dir/munge/munge.key"
fi
user=$(id -un)
runtime=$(mktemp -d /tmp/moura-slurm.XXXXXX)
chmod 711 "$runtime"
mkdir -p "$runtime/spool"
echo "$runtime" >"$dir/runtime"
socket=$runtime/munge.sock
cat >"$dir/slurm.conf" <<CONF
ClusterName=moura-local
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
AuthInfo=socket=$socket
CredType=cred/munge
CommunicationParameters=NoInAddrAny,NoCtldInAddrAny
StateSaveLocation=$dir/state
SlurmdSpoolDir=$runtime/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/builtin
SchedulerParameters=sched_interval=1,batch_sched_delay=0,sched_min_interval=0
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
NodeName=$node NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=local Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$dir/slurm.conf

fail() {
  echo "$0: $1" >&2
  for f in "$dir"/log/*.log; do
    [ -f "$f" ] && { echo "--- $f" >&2; tail -n 15 "$f" >&2; }
  done
  stop
  exit 1
}
if [ -n "$watch" ]; then
  # Started before the daemons, so that it stops what did start even if this script is killed midway.
  # shellcheck disable=SC2016 # the watcher's own script
  setsid bash -c 'end=$((SECONDS + $3)); while kill -0 "$2" 2>/dev/null && [ $SECONDS -lt $end ]; do sleep 1; done
                  "$1" stop "$4"' watcher "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/$(basename "$0")" \
    "$watch" "$lifetime" "$dir" </dev/null >/dev/null 2>&1 &
  echo $! >"$dir/watcher.pid"
fi
munged -f --socket="$socket" --key-file="$dir/munge/munge.key" --log-file="$dir/log/munged.log" \
  --pid-file="$dir/munge/munged.pid" --seed-file="$dir/munge/munged.seed" --num-threads=2 ||
  fail "munged did not start"
slurmctld -c -i || fail "slurmctld did not start"
slurmd -N "$node" || fail "slurmd did not start"
for _ in $(seq 300); do
  state=$(sinfo -h -n "$node" -o %T 2>/dev/null || true)
  [ "$state" = idle ] && { echo "export SLURM_CONF=$dir/slurm.conf"; exit 0; }
  sleep 0.1
done
fail "the node is not idle after 30 s (sinfo: ${state:-no answer})"
