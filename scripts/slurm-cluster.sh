#!/usr/bin/env bash
# A real single-node Slurm cluster on this machine, for the tests and local runs of the Slurm job
# array (issue 13). Debian's slurm-wlm + munge (scripts/install-deps.sh installs them).
#
#   scripts/slurm-cluster.sh start  [STATE_DIR]   # idempotent; prints `export SLURM_CONF=...`
#   scripts/slurm-cluster.sh stop   [STATE_DIR]   # cancels its jobs, kills the daemons it started
#   scripts/slurm-cluster.sh status [STATE_DIR]   # prints up/down; exit 0 when up
#   eval "$(scripts/slurm-cluster.sh start)"; sbatch --wrap true; squeue -t all
#
# STATE_DIR defaults to $PR_SLURM_DIR or /tmp/pr-slurm. Everything lives there: slurm.conf, env
# (the line start prints), munge/ (own munged: key made by mungekey, socket, pid, log), ctld/
# (StateSaveLocation), spool/ (SlurmdSpoolDir), run/ (pid files), log/ (slurmctld.log,
# slurmd.log, jobcomp.txt; log.prev/ is the run before). Nothing is written to /etc and no system
# service is used. Ports: $PR_SLURM_PORT (default 6817, slurmctld) and +1 (slurmd). Clients need
# only SLURM_CONF (munge's socket is in slurm.conf: AuthInfo=socket=...). A start that finds the
# cluster down (or half up) starts afresh: ctld/ and spool/ wiped, so no earlier job comes back.
# A start while it is up changes nothing. start/stop are serialised by a lock (ctest -j).
#
# Facts, verified on this machine (Debian 12 bookworm, a Firecracker VM: 2 cores, root, no systemd):
# - Slurm 22.05.8 (slurm-wlm 22.05.8-4+deb12u3), munge 0.5.15. The packages' services do not start
#   on install (policy-rc.d); the munge package makes /etc/munge/munge.key, unused here.
# - These settings work: proctrack/linuxproc, task/none, select/cons_tres + CR_Core,
#   jobacct_gather/none, accounting_storage/none, SlurmUser=root. Also tried: proctrack/cgroup +
#   task/cgroup work here too (cgroup v1 hybrid, root) but leave /sys/fs/cgroup/*/slurm_<node>
#   behind and fail in unprivileged containers, so they are not used. munged refuses a socket
#   folder without execute for all ("Socket is inaccessible"): munge/ is 0755, the key 0600.
#   Harmless log lines: "mpi/pmix_v4: can not load PMIx library", "Could not open ... state file".
#   PID 1 reaps dead daemons late, so zombies count as gone here.
# - Timing: a fresh start (daemons, node idle, one `srun true`) takes 1.5-3 s. The first batch job
#   after a fresh start begins ~2-3 s after sbatch (the scheduler's first pass); later a job
#   begins 0.2-1 s after sbatch, the next tasks of an array 1-3 s after a CPU frees, an afterok
#   job ~1 s after the last task ends. 2 CPUs, CR_Core: 2 one-CPU tasks run at once.
#   `sbatch --wait` returns ~10 s after even a 0 s job (it polls slowly): poll squeue instead.
# - Without slurmdbd, `sacct` does NOT work: "Slurm accounting storage is disabled", exit 1.
#   sbatch, srun, squeue, sinfo, scancel, `scontrol show job`, `scontrol requeue` all work.
#   The wrapper should read states with `squeue -h -r -t all -j ID -o '%i %T'` (-t all: finished
#   jobs too, plain squeue hides them; -r: one line per array task, "7_1 COMPLETED") or
#   `scontrol -o show job ID` (JobState=, Reason=, ExitCode=status:signal, Restarts=). Ended jobs
#   stay visible for MinJobAge=3600 s. log/jobcomp.txt has a line per ended job/task, but its
#   ExitCode is 0:0 for cancelled tasks: do not rely on it.
# - How tasks end (scontrol JobState / Reason / ExitCode; squeue %T is the same state):
#     exit 0                                -> COMPLETED  None               0:0
#     exit 3                                -> FAILED     NonZeroExitCode    3:0
#     script killed itself (kill -9 $$)     -> FAILED     JobLaunchFailure   0:9
#     `scancel --signal=KILL A_T`, running  -> CANCELLED  None               0:15
#   The killed task's output ends "*** JOB n ON vm CANCELLED AT ... ***"; the other tasks go on;
#   it is not requeued by itself (--requeue only acts on node failure). TRAP: `scancel
#   --signal=KILL A_T` of a task still PENDING cancels the whole array's pending tasks; plain
#   `scancel A_T` cancels just that task. Signal only tasks that squeue shows RUNNING.
# - Requeue (`sbatch --requeue`, also `--array=0-3 --requeue`): `scontrol requeue ID` works on a
#   running (output: "CANCELLED ... DUE TO JOB REQUEUE"), COMPLETED, FAILED or CANCELLED job or
#   array task: it goes PENDING (Reason=BeginTime), keeps its id, Restarts=1, and the rerun sees
#   SLURM_RESTART_COUNT=1. It may start only cred_expire+1 s later (AuthInfo cred_expire: 20 s
#   here, 120 s by default on real clusters): here it reruns ~21-25 s after the requeue. It fails
#   (exit 1, "Job is pending execution") while a named task is still pending, e.g.
#   `scontrol requeue ARRAYID` with pending tasks: requeue task by task. Output is truncated on
#   the rerun unless sbatch --open-mode=append.
# - Dependencies: `--dependency=afterok:ARRAYID` waits for every task and runs only if all ended
#   COMPLETED. If one FAILED or was CANCELLED the dependent stays PENDING forever
#   (Reason=DependencyNeverSatisfied, Dependency=afterok:A_*(failed)); with sbatch
#   --kill-on-invalid-dep=yes it is CANCELLED instead, 1-5 s after the last task ends. A dependency
#   once failed stays failed: requeuing the task (even at once, while the others still run) and
#   its rerun succeeding does not revive it, nor does `scontrol update Dependency=` with the same
#   value, and even a NEW job with afterok:ARRAYID never runs once any task of that array failed.
#   What works: after the requeued tasks succeed, (re)submit the dependent job with one entry per
#   task, `--dependency=afterok:A_0:A_1:A_2:A_3` (verified), or have the wrapper wait itself.
set -euo pipefail
export PATH="$PATH:/usr/sbin:/sbin"  # the daemons live in /usr/sbin

cmd="${1:-}"
S="${2:-${PR_SLURM_DIR:-/tmp/pr-slurm}}"
PORT="${PR_SLURM_PORT:-6817}"
NODE="$(hostname -s 2>/dev/null || hostname)"
CONF="$S/slurm.conf"
MUNGE_SOCK="$S/munge/munge.socket.2"

log() { echo "slurm-cluster: $*" >&2; }
die() { log "$*"; exit 1; }

case "$cmd" in start|stop|status) ;; *) die "usage: $0 {start|stop|status} [STATE_DIR]" ;; esac
case "$S" in /*) ;; *) S="$PWD/$S"; CONF="$S/slurm.conf"; MUNGE_SOCK="$S/munge/munge.socket.2" ;; esac

installed() { command -v munged && command -v slurmctld && command -v slurmd && command -v sinfo; } >/dev/null 2>&1
if ! installed; then
  # Nothing of ours can be running without the binaries: stop and status have nothing to do.
  [ "$cmd" != start ] || die "slurm-wlm/munge not installed: run scripts/install-deps.sh"
  [ "$cmd" != status ] || { echo down; exit 1; }
  exit 0
fi

mkdir -p "$S"
chmod 755 "$S"
# One start/stop at a time (ctest runs test processes in parallel).
# status does not wait for a start in progress. Daemons are started with 9>&- so they do not
# keep the lock.
exec 9>"$S/.lock"
if [ "$cmd" != status ]; then flock -w 120 9 || die "another start/stop holds $S/.lock"; fi

export SLURM_CONF="$CONF"

# The pid in a pid file (munged.pid, slurmctld.pid, slurmd.pid) if that process is still the daemon
# of that name (a stale file whose pid was reused names nobody).
pid_of() {
  local p name
  name="$(basename "$1" .pid)"
  p="$(cat "$1" 2>/dev/null || true)"
  [ -n "$p" ] && [ "$(cat "/proc/$p/comm" 2>/dev/null)" = "$name" ] && echo "$p"
  return 0
}
# A live process (a zombie left to a PID 1 that does not reap counts as gone).
running() { kill -0 "$1" 2>/dev/null && [ "$(awk '{print $3}' "/proc/$1/stat" 2>/dev/null)" != Z ]; }
alive() { local p; p="$(pid_of "$1")"; [ -n "$p" ] && running "$p"; }
daemons_alive() { alive "$S/munge/munged.pid" && alive "$S/run/slurmctld.pid" && alive "$S/run/slurmd.pid"; }
# Up: the three daemons alive, slurmctld answering and the node responding and usable (idle,
# mixed, allocated, completing, planned, ... but not down, drained, failed or "*": not responding).
is_up() {
  daemons_alive && scontrol ping 2>/dev/null | grep -q 'is UP' &&
    case "$(node_state)" in "" | *down* | *drain* | *fail* | *'*'* | unknown* | future*) false ;; *) true ;; esac
}
node_state() { sinfo -h -n "$NODE" -o %T 2>/dev/null | head -n1; }
node_idle() { [ "$(node_state)" = idle ]; }

print_env() {
  echo "export SLURM_CONF=$CONF" >"$S/env"
  cat "$S/env"
}

# Waits up to $1 seconds for the command in "$@" to succeed.
wait_for() {
  local t="$1"; shift
  local end=$((SECONDS + t))
  until "$@"; do
    [ "$SECONDS" -lt "$end" ] || return 1
    sleep 0.2
  done
}

# SIGTERM, then SIGKILL after 10 s, the daemons named by the pid files given.
kill_pidfiles() {
  local f p pids=()
  for f in "$@"; do
    p="$(pid_of "$f")"
    if [ -n "$p" ] && running "$p"; then kill "$p" 2>/dev/null || true; pids+=("$p"); fi
  done
  for p in "${pids[@]}"; do
    wait_for 10 running_not "$p" || { kill -9 "$p" 2>/dev/null || true; sleep 0.2; }
  done
  rm -f "$@"
}
running_not() { ! running "$1"; }

# slurmstepd processes of this cluster: they clear their environment, but keep our slurmd's
# working folder (slurmd chdirs to its log folder) and its log file open.
our_stepds() {
  local d cwd
  for d in /proc/[0-9]*; do
    [ "$(cat "$d/comm" 2>/dev/null)" = slurmstepd ] || continue
    cwd="$(readlink "$d/cwd" 2>/dev/null || true)"
    case "$cwd" in "$S" | "$S"/*) echo "${d#/proc/}" ;; esac
  done
  return 0
}

# The pids given and all their descendants.
with_descendants() {
  ps -eo pid=,ppid= | awk -v roots="$*" '
    { parent[$1] = $2 }
    END {
      n = split(roots, r, " "); for (i = 1; i <= n; i++) keep[r[i]] = 1
      do { grew = 0; for (p in parent) if (!(p in keep) && (parent[p] in keep)) { keep[p] = 1; grew = 1 } } while (grew)
      for (p in keep) print p
    }'
}

# Writes slurm.conf (or the file given).
write_conf() {
  local out="${1:-$CONF}"
  # The node as slurmd sees it (CPUs, sockets, cores, threads, RealMemory), so it never drains
  # for "low socket*core count" or "low RealMemory"; falls back to nproc / MemTotal.
  local hw
  hw="$(slurmd -C 2>/dev/null | head -n1 | sed -e 's/^NodeName=[^ ]* //' -e 's/ UpTime=.*//')" || true
  case "$hw" in *CPUs=*RealMemory=*) ;; *)
    hw="CPUs=$(nproc) RealMemory=$(($(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024))" ;;
  esac
  : >"$S/plugstack.conf"
  cat >"$out" <<EOF
# Written by scripts/slurm-cluster.sh; rewritten at every fresh start.
ClusterName=primereach
SlurmctldHost=$NODE(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# cred_expire: also how long a requeued job waits before it may start again (default 120 s).
AuthInfo=socket=$MUNGE_SOCK,cred_expire=20
StateSaveLocation=$S/ctld
SlurmdSpoolDir=$S/spool
SlurmctldPidFile=$S/run/slurmctld.pid
SlurmdPidFile=$S/run/slurmd.pid
SlurmctldLogFile=$S/log/slurmctld.log
SlurmdLogFile=$S/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
PlugStackConfig=$S/plugstack.conf
MailProg=/bin/true
# No cgroups: they are not usable in containers/sandboxes.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
# Test all pending jobs (eligible again after a requeue, dependencies) every 5 s, not 60/30 s.
SchedulerParameters=sched_interval=5,bf_interval=5
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
# Without slurmdbd, sacct does not work; ended jobs are kept for squeue/scontrol MinJobAge s
# and written one line each to jobcomp.txt.
JobCompType=jobcomp/filetxt
JobCompLoc=$S/log/jobcomp.txt
MinJobAge=3600
JobRequeue=1
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=30
MessageTimeout=10
InactiveLimit=0
KillWait=5
Waittime=0
NodeName=$NODE NodeAddr=127.0.0.1 $hw State=UNKNOWN
PartitionName=main Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
}

start_munged() {
  mkdir -p "$S/munge"
  chmod 755 "$S/munge"
  if [ ! -s "$S/munge/munge.key" ]; then
    if command -v mungekey >/dev/null 2>&1; then
      mungekey -c -k "$S/munge/munge.key"
    else
      dd if=/dev/urandom of="$S/munge/munge.key" bs=1 count=1024 status=none
    fi
  fi
  chmod 600 "$S/munge/munge.key"
  rm -f "$MUNGE_SOCK" "$MUNGE_SOCK.lock"
  munged --socket="$MUNGE_SOCK" --key-file="$S/munge/munge.key" --pid-file="$S/munge/munged.pid" \
    --log-file="$S/munge/munged.log" --seed-file="$S/munge/munged.seed" 9>&-
  wait_for 10 bash -c "munge -S '$MUNGE_SOCK' -n | unmunge -S '$MUNGE_SOCK' >/dev/null 2>&1" ||
    fail "munged did not come up" "$S/munge/munged.log"
}

no_active_jobs() { [ -z "$(squeue -h -t running,completing -o %A 2>/dev/null)" ]; }

do_stop() {
  if alive "$S/run/slurmctld.pid"; then
    local jobs
    jobs="$(squeue -h -o %A 2>/dev/null || true)"
    if [ -n "$jobs" ]; then
      # shellcheck disable=SC2086
      scancel $jobs 2>/dev/null || true
      wait_for 15 no_active_jobs || true
    fi
  fi
  kill_pidfiles "$S/run/slurmd.pid" "$S/run/slurmctld.pid"
  # Job steps left behind (slurmctld gone before it could cancel them): their whole process trees.
  local p stepds
  stepds="$(our_stepds)"
  if [ -n "$stepds" ]; then
    # shellcheck disable=SC2086
    for p in $(with_descendants $stepds); do kill -9 "$p" 2>/dev/null || true; done
  fi
  kill_pidfiles "$S/munge/munged.pid"
  rm -f "$MUNGE_SOCK" "$MUNGE_SOCK.lock"
}

# A failed start: says why, shows the log's end, and stops what it had started.
fail() {
  log "$1"
  [ -z "${2:-}" ] || { log "last lines of $2:"; grep -v pmix "$2" 2>/dev/null | tail -n 15 >&2 || true; }
  do_stop
  exit 1
}

do_start() {
  if is_up; then
    log "already up ($NODE: $(node_state))"
    write_conf "$S/slurm.conf.now"
    cmp -s "$S/slurm.conf.now" "$CONF" ||
      log "warning: the running cluster has an older slurm.conf; stop and start to apply the new one"
    rm -f "$S/slurm.conf.now"
    print_env
    return 0
  fi
  # Half up (a daemon died, the node is down) or down: start everything afresh.
  do_stop
  local port
  for port in "$PORT" $((PORT + 1)); do
    if (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
      die "port $port is in use (another Slurm?); set PR_SLURM_PORT to another base port"
    fi
  done
  rm -rf "$S/ctld" "$S/spool" "$S/log.prev"
  [ ! -d "$S/log" ] || mv "$S/log" "$S/log.prev"
  mkdir -p "$S/ctld" "$S/spool" "$S/run" "$S/log"
  write_conf
  start_munged
  local t0=$SECONDS
  slurmctld -f "$CONF" 9>&- || fail "slurmctld failed" "$S/log/slurmctld.log"
  wait_for 30 bash -c 'scontrol ping 2>/dev/null | grep -q "is UP"' ||
    fail "slurmctld not answering" "$S/log/slurmctld.log"
  slurmd -f "$CONF" 9>&- || fail "slurmd failed" "$S/log/slurmd.log"
  wait_for 30 node_idle || fail "node $NODE not idle (state: $(node_state))" "$S/log/slurmd.log"
  # One real job through the whole path (credential, slurmstepd, task launch).
  timeout 60 srun -N1 -n1 -t 1 -J pr-slurm-smoke true ||
    fail "smoke job (srun true) failed" "$S/log/slurmd.log"
  log "up in $((SECONDS - t0)) s: node $NODE $(sinfo -h -n "$NODE" -o '%c CPUs, %m MB'); slurm $(sinfo -V)"
  print_env
}

case "$cmd" in
  start) do_start ;;
  stop)
    do_stop
    log "stopped ($S)"
    ;;
  status)
    if is_up; then
      echo "up ($NODE: $(node_state); SLURM_CONF=$CONF)"
    else
      echo down
      exit 1
    fi
    ;;
esac
