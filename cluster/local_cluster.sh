#!/usr/bin/env bash
# A single-node Slurm cluster under one temporary folder, for testing the sharded evaluation on a real scheduler.
#
#   cluster/local_cluster.sh install        install Debian's slurm-wlm and munge if missing (needs root; exit
#                                           code 3 when they are missing and cannot be installed)
#   cluster/local_cluster.sh start DIR      write DIR/slurm.conf, start munged, slurmctld and slurmd in DIR;
#                                           prints `export SLURM_CONF=DIR/slurm.conf` for the client commands
#   cluster/local_cluster.sh stop DIR       stop the three daemons started in DIR (by their pid files), remove DIR
#
# Nothing outside DIR is written: the munge key, sockets, pid files, spool and state folders and the logs all live
# there, and the ports are chosen free at start, so the cluster neither needs nor touches a system Slurm or munge.
# The node is this machine with its own core count (nproc) and memory; jobs run as the user who started it.
set -euo pipefail

die() { echo "local_cluster: $*" >&2; exit 1; }

install_packages() {
    local missing=()
    for p in slurm-wlm munge; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
    [ ${#missing[@]} -eq 0 ] && return 0
    if [ "$(id -u)" != 0 ]; then
        echo "local_cluster: missing Debian packages: ${missing[*]}, and not root to install them (sudo apt-get install ${missing[*]})" >&2
        exit 3
    fi
    echo "local_cluster: installing ${missing[*]}" >&2
    # policy-rc.d stops the packages from starting the system daemons; the lists are updated only when needed
    local prc=/usr/sbin/policy-rc.d created=0
    if [ ! -e "$prc" ]; then printf '#!/bin/sh\nexit 101\n' > "$prc"; chmod +x "$prc"; created=1; fi
    local rc=0
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null 2>&1 ||
        { apt-get update -qq >/dev/null 2>&1 &&
          DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null; } ||
        rc=$?
    [ "$created" = 1 ] && rm -f "$prc"
    if [ "$rc" != 0 ]; then echo "local_cluster: apt-get could not install ${missing[*]}" >&2; exit 3; fi
}

# a TCP port nobody listens on
free_port() {
    python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()'
}

start() {
    local dir=$1
    for b in munged slurmctld slurmd sinfo; do command -v "$b" >/dev/null || die "$b not found (local_cluster.sh install)"; done
    mkdir -p "$dir"
    dir=$(cd "$dir" && pwd)
    chmod 700 "$dir"
    mkdir -p "$dir"/{munge,state,spool,log,run}
    chmod 700 "$dir/munge"
    # munge: a fresh key, and everything else under DIR
    dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
    chmod 400 "$dir/munge/munge.key"
    munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
        --pid-file="$dir/munge/munged.pid" --log-file="$dir/log/munged.log" --seed-file="$dir/munge/munged.seed"
    local host cpus mem user ctld_port d_port
    host=$(hostname -s)
    cpus=$(nproc)
    mem=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)
    user=$(id -un)
    ctld_port=$(free_port)
    d_port=$(free_port)
    cat > "$dir/slurm.conf" <<EOF
# written by cluster/local_cluster.sh: a single-node test cluster, everything under $dir
ClusterName=pixtrack-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$d_port
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool/slurmd-%n
SlurmctldPidFile=$dir/run/slurmctld.pid
SlurmdPidFile=$dir/run/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmdTimeout=60
InactiveLimit=0
KillWait=5
MinJobAge=300
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
    export SLURM_CONF="$dir/slurm.conf"
    slurmctld -f "$SLURM_CONF" -i
    slurmd -f "$SLURM_CONF"
    # ready when the node takes jobs
    local i state=""
    for i in $(seq 1 100); do
        state=$(sinfo -h -n "$host" -o %t 2>/dev/null || true)
        case "$state" in idle*|mix*|alloc*) break ;; esac
        sleep 0.2
    done
    case "$state" in idle*|mix*|alloc*) ;;
        *) tail -n 20 "$dir"/log/*.log >&2 || true; stop "$dir" keep; die "the node did not come up (state '$state'; logs above, in $dir/log)" ;;
    esac
    echo "local_cluster: node $host up ($cpus CPUs), ports $ctld_port/$d_port, in $dir" >&2
    echo "export SLURM_CONF=$SLURM_CONF"
}

stop() {
    local dir=$1 keep=${2:-}
    [ -d "$dir" ] || return 0
    local f pid
    for f in "$dir/run/slurmd.pid" "$dir/run/slurmctld.pid" "$dir/munge/munged.pid"; do
        [ -f "$f" ] || continue
        pid=$(cat "$f")
        kill "$pid" 2>/dev/null || continue
        for _ in $(seq 1 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -9 "$pid" 2>/dev/null || true
    done
    [ "$keep" = keep ] || rm -rf "$dir"
}

case "${1:-}" in
    install) install_packages ;;
    start) [ $# -eq 2 ] || die "usage: $0 start DIR"; start "$2" ;;
    stop) [ $# -ge 2 ] || die "usage: $0 stop DIR"; stop "$2" "${3:-}" ;;
    *) die "usage: $0 install | start DIR | stop DIR" ;;
esac
