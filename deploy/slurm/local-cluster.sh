#!/usr/bin/env bash
# Single-node throwaway Slurm cluster on localhost, for tests and CI.
#
#   local-cluster.sh start DIR   # prints "export SLURM_CONF=DIR/slurm.conf" on stdout; eval it
#   local-cluster.sh stop DIR    # idempotent
#
# Everything (config, state, spool, logs, pid files) lives under DIR, so several
# clusters never share state and `rm -rf DIR` is a full cleanup. Needs root:
# slurmd must run as root to launch jobs, and apt-get installs slurm-wlm if
# missing (Debian 12 ships 22.05). No systemd needed: daemons fork themselves.
# Env: SLURMCTLD_PORT (16817), SLURMD_PORT (16818), SLURM_START_TIMEOUT (60 s).
set -euo pipefail

usage() { echo "usage: $0 start|stop DIR" >&2; exit 2; }
[ $# -eq 2 ] || usage
cmd=$1
mkdir -p "$2"
dir=$(cd "$2" && pwd) # absolute: slurm.conf paths must not depend on cwd
conf=$dir/slurm.conf

log() { echo "local-cluster: $*" >&2; } # stderr, so stdout stays eval-able

# True if DIR/NAME.pid names a live NAME started with our slurm.conf (pids
# get reused, and another cluster's daemons must never be touched).
running() {
    local pid args
    pid=$(cat "$dir/$1.pid" 2>/dev/null) && [ -n "$pid" ] || return 1
    args=$({ tr '\0' ' ' <"/proc/$pid/cmdline"; } 2>/dev/null) || return 1
    [[ $args == *"$1 "*"-f $conf "* ]]
}

stop() {
    # Cancel leftover jobs first and give slurmd a moment to kill them: job
    # processes are not children of slurmd and would outlive it otherwise.
    if running slurmctld; then
        export SLURM_CONF=$conf
        timeout 10 scancel --quiet $(timeout 5 squeue -h -o %A 2>/dev/null) 2>/dev/null || true
        for _ in $(seq 20); do
            [ -z "$(timeout 5 squeue -h -o %A 2>/dev/null)" ] && break
            sleep 0.5
        done
    fi
    local d pid
    for d in slurmd slurmctld; do
        if running $d; then
            pid=$(cat "$dir/$d.pid")
            kill "$pid" 2>/dev/null || true
            for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
            kill -9 "$pid" 2>/dev/null || true
        fi
        rm -f "$dir/$d.pid"
    done
}

install_slurm() {
    command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v sbatch >/dev/null && return
    log "installing slurm-wlm"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q >&2
    apt-get install -y -q --no-install-recommends slurm-wlm >&2
}

write_conf() {
    local host cpus
    host=$(hostname -s) # slurmd finds its NodeName from the short hostname
    cpus=$(nproc)
    cat >"$conf" <<EOF
ClusterName=winddriver
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=${SLURMCTLD_PORT:-16817}
SlurmdPort=${SLURMD_PORT:-16818}
SlurmUser=root
SlurmdUser=root
# No munge daemon needed: 22.05 still ships auth/none and cred/none.
AuthType=auth/none
CredType=cred/none
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
# Empty plugstack so /etc/slurm/plugstack.conf (SPANK plugins) is not picked up.
PlugStackConfig=$dir/plugstack.conf
# No cgroups (containers/CI often lack a usable hierarchy), no accounting daemon.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
# Per-core allocation so array tasks with 1 CPU each run side by side.
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
# Keep finished jobs visible to scontrol for 5 min (no accounting to ask later).
MinJobAge=300
# Cancel jobs whose dependency can never be met instead of leaving them pending.
DependencyParameters=kill_invalid_depend
# No mail on this box; the default /usr/bin/mail is usually absent.
MailProg=/bin/true
# Schedule right after submit/finish instead of the default 3 s batching.
SchedulerParameters=batch_sched_delay=0
# Don't drain the node if the detected hardware differs from what we declare.
SlurmdParameters=config_overrides
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=1024 State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    : >"$dir/plugstack.conf"
}

dump_logs() {
    local f
    for f in "$dir"/slurmctld.log "$dir"/slurmd.log; do
        [ -f "$f" ] && { echo "===== $f" >&2; tail -n 50 "$f" >&2; }
    done
    return 0
}

fail() { log "$*; logs follow"; dump_logs; stop; exit 1; }

start() {
    install_slurm
    stop # a previous run with the same DIR must not leak daemons or state
    local port
    for port in "${SLURMCTLD_PORT:-16817}" "${SLURMD_PORT:-16818}"; do
        # A daemon of another cluster on our port would answer sinfo for us.
        if (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
            log "port $port already in use (set SLURMCTLD_PORT/SLURMD_PORT)"
            exit 1
        fi
    done
    rm -rf "$dir/state" "$dir/spool" "$dir"/*.log
    mkdir -p "$dir/state" "$dir/spool"
    write_conf
    export SLURM_CONF=$conf
    # -c: start from clean state; both daemons fork and write their pid files.
    slurmctld -c -f "$conf" || fail "slurmctld failed to start"
    slurmd -f "$conf" || fail "slurmd failed to start"
    local host deadline state d
    host=$(hostname -s)
    deadline=$((SECONDS + ${SLURM_START_TIMEOUT:-60}))
    until state=$(sinfo -h -n "$host" -o %T 2>/dev/null) && [ "$state" = idle ]; do
        for d in slurmctld slurmd; do
            # Daemon died after forking (bad config, port taken): fail fast.
            [ ! -f "$dir/$d.pid" ] || running $d || { log "$d exited"; state=dead; }
        done
        if [ "$state" = dead ] || [ $SECONDS -ge $deadline ]; then
            fail "node $host not idle (state: ${state:-?})"
        fi
        sleep 1
    done
    log "cluster up (node $host idle)"
    printf 'export SLURM_CONF=%q\n' "$conf"
}

case $cmd in
    start) start ;;
    stop) stop ;;
    *) usage ;;
esac
