#!/usr/bin/env bash
# A single-node SLURM cluster on this machine, for the tests and for trying Hydra's
# submitit_slurm launcher locally (docs/experiments.md, "On a cluster").
#
#   eval "$(bash scripts/local_slurm.sh start)"   # installs slurm-wlm + munge if missing, starts
#                                                 # munged, slurmctld, slurmd; prints export SLURM_CONF=...
#   sbatch --wrap hostname; squeue; sinfo
#   bash scripts/local_slurm.sh status
#   bash scripts/local_slurm.sh stop              # cancels the jobs, stops the three daemons
#
# Needs root (apt-get, and slurmd starts jobs as their user) and Debian/Ubuntu's packages.
# Everything lives in LOCAL_SLURM_DIR (default /tmp/local_slurm): slurm.conf (written from
# nproc and the memory), a munge key and socket of its own, state, spool, logs, pid files. No
# system file is changed, and a system munged or slurm, if any, is left alone. One partition,
# "debug", holds the node; accounting is off (sacct fails: see the docs for SUBMITIT_LOG_LEVEL).
# LOCAL_SLURM_PORT (default 6817) is slurmctld's port, slurmd listens on the next one.
# Log lines go to stderr; stdout is only the export line, for eval. Exit status: 0 up, 1 failed,
# 3 SLURM unavailable here (not root, no apt-get, or the packages could not be installed).
set -euo pipefail

DIR=${LOCAL_SLURM_DIR:-/tmp/local_slurm}
PORT=${LOCAL_SLURM_PORT:-6817}
CONF=$DIR/slurm.conf

log() { echo "local_slurm: $*" >&2; }
die() { log "$*"; exit 1; }
unavailable() { log "$*"; exit 3; }  # exit status 3: SLURM cannot be had here (the tests skip on it)

alive() {  # alive PIDFILE: the daemon recorded there is running
    [[ -s $1 ]] && kill -0 "$(cat "$1")" 2>/dev/null
}

install_packages() {
    local missing=()
    command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v sbatch >/dev/null \
        || missing+=(slurm-wlm)
    command -v munged >/dev/null || missing+=(munge)
    ((${#missing[@]})) || return 0
    [[ $(id -u) == 0 ]] || unavailable "${missing[*]} missing: install them (apt-get install slurm-wlm munge) or run as root"
    command -v apt-get >/dev/null || unavailable "${missing[*]} missing and no apt-get to install them"
    log "installing ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    # policy-rc.d keeps the packages' own services from starting (this script runs its own daemons)
    apt-get install -y -q --no-install-recommends "${missing[@]}" >&2 \
        || { apt-get update -q >&2 && apt-get install -y -q --no-install-recommends "${missing[@]}" >&2; } \
        || unavailable "could not install ${missing[*]} with apt-get"
}

write_conf() {
    local host cpus mem_mb
    host=$(hostname -s)
    cpus=$(nproc)
    # slurmd drains a node whose RealMemory exceeds what it finds: leave a tenth out
    mem_mb=$(awk '/^MemTotal:/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)
    cat > "$CONF.tmp" <<EOF
# written by scripts/local_slurm.sh: one node, $cpus CPUs, $mem_mb MB
ClusterName=local
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$DIR/munge/munge.socket
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.pid
SlurmdPidFile=$DIR/slurmd.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
MpiDefault=none
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=60
InactiveLimit=0
KillWait=10
MinJobAge=60
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    mv "$CONF.tmp" "$CONF"
}

start() {
    install_packages
    [[ $(id -u) == 0 ]] || unavailable "start needs root: slurmd runs the jobs as their users"
    if alive "$DIR/slurmctld.pid" || alive "$DIR/slurmd.pid" || alive "$DIR/munge/munged.pid"; then
        die "a cluster already runs in $DIR: 'bash $0 stop' first"
    fi
    mkdir -p "$DIR"/{state,spool,log,munge}
    chmod 700 "$DIR/munge"
    [[ -s $DIR/munge/munge.key ]] || mungekey --create --keyfile="$DIR/munge/munge.key" 2>/dev/null \
        || dd if=/dev/urandom of="$DIR/munge/munge.key" bs=1024 count=1 status=none
    chmod 400 "$DIR/munge/munge.key"
    write_conf
    export SLURM_CONF=$CONF
    # --force: the socket's folder lies under /tmp, which munged finds too open by default
    munged --force --key-file="$DIR/munge/munge.key" --socket="$DIR/munge/munge.socket" \
        --pid-file="$DIR/munge/munged.pid" --log-file="$DIR/log/munged.log" \
        --seed-file="$DIR/munge/munged.seed" 2>>"$DIR/log/munged.log" \
        || die "munged did not start: $(tail -3 "$DIR/log/munged.log")"
    slurmctld -f "$CONF" || die "slurmctld did not start: $(tail -5 "$DIR/log/slurmctld.log")"
    slurmd -f "$CONF" || die "slurmd did not start: $(tail -5 "$DIR/log/slurmd.log")"
    local i
    for i in $(seq 120); do  # until the node is idle and takes jobs (usually a few seconds)
        if [[ $(sinfo -h -N -o %t 2>/dev/null) == idle ]]; then
            log "up: partition debug, $(nproc) CPUs; state in $DIR"
            echo "export SLURM_CONF=$CONF"
            return 0
        fi
        alive "$DIR/slurmctld.pid" || die "slurmctld stopped: $(tail -5 "$DIR/log/slurmctld.log")"
        alive "$DIR/slurmd.pid" || die "slurmd stopped: $(tail -5 "$DIR/log/slurmd.log")"
        sleep 0.5
    done
    die "the node did not become idle in 60 s: $(sinfo -N 2>&1); see $DIR/log/"
}

stop() {
    export SLURM_CONF=$CONF
    if alive "$DIR/slurmctld.pid"; then  # the jobs first: slurmd's job steps outlive slurmd
        scancel --quiet $(squeue -h -o %i 2>/dev/null) 2>/dev/null || true
        local i
        for i in $(seq 60); do
            [[ -z $(squeue -h -o %i 2>/dev/null) ]] && break
            sleep 0.5
        done
    fi
    local name pidfile pid
    for name in slurmd slurmctld munge/munged; do
        pidfile=$DIR/$name.pid
        alive "$pidfile" || continue
        pid=$(cat "$pidfile")
        kill "$pid"
        for i in $(seq 100); do
            kill -0 "$pid" 2>/dev/null || break
            sleep 0.1
        done
        kill -0 "$pid" 2>/dev/null && { log "$name (pid $pid) ignored SIGTERM: killing it"; kill -9 "$pid"; }
        log "stopped $name (pid $pid)"
    done
    rm -f "$DIR"/slurmctld.pid "$DIR"/slurmd.pid "$DIR"/munge/munged.pid
}

status() {
    local name up=0
    for name in munge/munged slurmctld slurmd; do
        if alive "$DIR/$name.pid"; then
            log "$name running (pid $(cat "$DIR/$name.pid"))"
            up=1
        else
            log "$name not running"
        fi
    done
    ((up)) && SLURM_CONF=$CONF sinfo >&2
    ((up))
}

case ${1:-} in
    start) start ;;
    stop) stop ;;
    status) status ;;
    *) echo "usage: $0 start|stop|status   (LOCAL_SLURM_DIR=$DIR, LOCAL_SLURM_PORT=$PORT)" >&2; exit 2 ;;
esac
