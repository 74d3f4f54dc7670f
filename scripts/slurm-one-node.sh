#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for running campaigns through sbatch and for the
# Slurm test (tests/tests/campaign_slurm.rs). Needs Debian's slurm-wlm and munge
# (apt-get install slurm-wlm munge) and root (slurmd runs as root).
#
#   scripts/slurm-one-node.sh start DIR   # writes DIR/slurm.conf, starts munged (unless one
#                                         # answers already), slurmctld and slurmd; prints
#                                         # the SLURM_CONF line to export
#   scripts/slurm-one-node.sh stop DIR    # stops the daemons that start started, removes DIR
#
# DIR holds the configuration, the daemons' state, pid and log files. The daemons and the
# clients (sbatch, squeue) read SLURM_CONF, so nothing is written to /etc/slurm; only
# /etc/munge/munge.key is created when it is missing.
set -euo pipefail

die() {
    echo "slurm-one-node.sh: $*" >&2
    exit 1
}

usage() {
    echo "usage: $0 start DIR | stop DIR" >&2
    exit 2
}

[ $# -eq 2 ] || usage
cmd="$1"
dir="$2"

start() {
    [ "$(id -u)" = 0 ] || die "start needs root (slurmd runs as root); try: sudo $0 start $dir"
    local missing=()
    for c in munged munge unmunge slurmctld slurmd sbatch squeue sinfo; do
        command -v "$c" >/dev/null || missing+=("$c")
    done
    [ ${#missing[@]} -eq 0 ] ||
        die "not installed: ${missing[*]} (apt-get install slurm-wlm munge)"
    mkdir -p "$dir"
    dir="$(cd "$dir" && pwd)"
    mkdir -p "$dir/state" "$dir/spool" "$dir/log"

    # munge: a key of 1024 random bytes owned by munge, mode 400; munged as the munge user.
    if [ ! -s /etc/munge/munge.key ]; then
        install -d -o munge -g munge -m 700 /etc/munge
        dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
        chown munge:munge /etc/munge/munge.key
        chmod 400 /etc/munge/munge.key
    fi
    if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
        echo "munged: already running, kept"
    else
        install -d -o munge -g munge -m 755 /run/munge
        install -d -o munge -g munge -m 700 /var/lib/munge /var/log/munge
        runuser -u munge -- munged
        pgrep -u munge -n -x munged >"$dir/munged.pid" || die "munged did not start (see /var/log/munge/munged.log)"
        for _ in $(seq 50); do
            munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break
            sleep 0.1
        done
        munge -n | unmunge >/dev/null || die "munged does not answer (see /var/log/munge/munged.log)"
    fi

    local host cpus
    host="$(hostname -s)"
    cpus="$(nproc --all)"
    cat >"$dir/slurm.conf" <<EOF
# One-node cluster written by scripts/slurm-one-node.sh.
ClusterName=onenode
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/affinity
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SchedulerType=sched/backfill
NodeName=$host CPUs=$cpus State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    export SLURM_CONF="$dir/slurm.conf"
    slurmctld || die "slurmctld did not start (see $dir/log/slurmctld.log)"
    slurmd || die "slurmd did not start (see $dir/log/slurmd.log)"
    # Ready when the node takes jobs.
    local state=""
    for _ in $(seq 300); do
        state="$(sinfo -h -N -o '%t' 2>/dev/null | head -n1)"
        case "$state" in idle | mix | alloc) break ;; esac
        sleep 0.1
    done
    case "$state" in
    idle | mix | alloc) ;;
    *) die "the node is not ready (sinfo says '${state:-nothing}'; see $dir/log/)" ;;
    esac
    echo "slurm: one node ($host, $cpus CPUs) is up"
    echo "export SLURM_CONF=$dir/slurm.conf"
}

stop_pid() {
    local file="$1" pid
    [ -s "$file" ] || return 0
    pid="$(cat "$file")"
    kill "$pid" 2>/dev/null || return 0
    for _ in $(seq 100); do
        kill -0 "$pid" 2>/dev/null || return 0
        sleep 0.1
    done
    kill -9 "$pid" 2>/dev/null || true
}

stop() {
    [ -d "$dir" ] || return 0
    [ -f "$dir/slurm.conf" ] || die "$dir/slurm.conf: not a folder made by '$0 start'"
    stop_pid "$dir/slurmd.pid"
    stop_pid "$dir/slurmctld.pid"
    stop_pid "$dir/munged.pid"
    rm -rf "$dir"
    echo "slurm: stopped"
}

case "$cmd" in
start) start ;;
stop) stop ;;
*) usage ;;
esac
