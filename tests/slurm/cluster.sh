#!/usr/bin/env bash
# A one-node SLURM cluster on this machine, with real accounting, for the tests and for a user who
# wants to try `hydra/launcher=slurm` on a laptop (Debian/Ubuntu, as root: the daemons run as root).
#
#   tests/slurm/cluster.sh up   DIR   install what is missing, write DIR/slurm.conf, start
#                                      munged, mariadbd, slurmdbd, slurmctld, slurmd; prints
#                                      `export SLURM_CONF=DIR/slurm.conf` for the clients
#   tests/slurm/cluster.sh down DIR   stop the processes `up` started (their PIDs in DIR/pids)
#
# Everything lives under DIR (config, state, spool, logs, the database) but munge's key (a temp
# folder the munge user can reach) and socket, at its default path (slurm's clients look nowhere
# else): a munged already running there is used, not restarted. Nothing under /etc is changed
# and no daemon of the machine's own is touched. Ports (loopback):
# SLURM_PORT_BASE (6817: slurmctld, +1 slurmd, +2 slurmdbd) and MYSQL_PORT (3306); SLURM_CPUS, the
# node's CPUs (default: nproc).
# Facts it relies on: submitit reads job states with `sacct`, so accounting is real (slurmdbd +
# MariaDB; the cluster registers itself); a requeued job waits `cred_expire` seconds before it runs
# again (120 by default, 5 here).
set -euo pipefail

cmd=${1:?usage: cluster.sh up|down DIR}
dir=$(mkdir -p "${2:?usage: cluster.sh up|down DIR}" && cd "$2" && pwd)
base=${SLURM_PORT_BASE:-6817}
mysql_port=${MYSQL_PORT:-3306}
node=lrprl-node

die() { echo "cluster.sh: $*" >&2; exit 1; }

down() {
  [[ -f $dir/pids ]] || return 0
  local alive=()
  while read -r name pid; do  # only a process that is still the daemon it was
    if kill -0 "$pid" 2>/dev/null && grep -q "$name" "/proc/$pid/comm" 2>/dev/null; then
      kill "$pid" 2>/dev/null && alive+=("$pid")
    fi
  done <"$dir/pids"
  for _ in $(seq 50); do
    local left=0
    for pid in "${alive[@]}"; do kill -0 "$pid" 2>/dev/null && left=1; done
    ((left)) || break
    sleep 0.1
  done
  for pid in "${alive[@]}"; do kill -9 "$pid" 2>/dev/null || true; done
  rm -f "$dir/pids"
  [[ -f $dir/munge_dir ]] && rm -rf "$(cat "$dir/munge_dir")" "$dir/munge_dir"
  return 0
}

install_missing() {
  local need=()
  for pair in slurmctld:slurmctld slurmd:slurmd slurmdbd:slurmdbd sbatch:slurm-client \
              munged:munge mariadbd:mariadb-server; do
    command -v "${pair%%:*}" >/dev/null 2>&1 || [[ -x /usr/sbin/${pair%%:*} ]] || need+=("${pair#*:}")
  done
  if ((${#need[@]})); then
    [[ $(id -u) == 0 ]] || die "missing ${need[*]}: install them (apt-get install ${need[*]}) or run as root"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${need[@]}" >"$dir/apt.log" 2>&1 \
      || { apt-get update -q >>"$dir/apt.log" 2>&1 && DEBIAN_FRONTEND=noninteractive \
           apt-get install -y -q --no-install-recommends "${need[@]}" >>"$dir/apt.log" 2>&1; } \
      || die "apt-get install ${need[*]} failed (see $dir/apt.log)"
  fi
}

started() { echo "$1 $2" >>"$dir/pids"; }

wait_for() {  # wait_for WHAT SECONDS COMMAND...
  local what=$1 s=$2; shift 2
  for _ in $(seq $((s * 5))); do timeout 5 "$@" >/dev/null 2>&1 && return 0; sleep 0.2; done
  die "$what did not come up within ${s}s (logs in $dir/log)"
}

up() {
  [[ $(id -u) == 0 ]] || die "run as root: slurmd starts jobs as their users"
  install_missing
  down
  trap 'down >/dev/null 2>&1' EXIT  # a failed start leaves nothing running
  mkdir -p "$dir"/{log,state,spool,db,run}
  PATH=/usr/sbin:$PATH

  # munge: slurm's clients (sacctmgr among them) use munge's default socket whatever AuthInfo
  # says, so a munged already answering there is used as it is; else ours is started there
  local sock=/run/munge/munge.socket.2
  if ! { munge -n -S "$sock" | unmunge -S "$sock"; } >/dev/null 2>&1; then
    # its key and logs where the munge user can reach them (DIR may sit inside a private folder)
    local m
    m=$(mktemp -d /tmp/lrprl-munge.XXXXXX) && echo "$m" >"$dir/munge_dir"
    mkdir -p /run/munge && chown munge: /run/munge "$m" && chmod 700 "$m"
    dd if=/dev/urandom of="$m/munge.key" bs=128 count=1 status=none
    chown munge: "$m/munge.key" && chmod 400 "$m/munge.key"
    su -s /bin/sh munge -c "munged --key-file=$m/munge.key --socket=$sock --pid-file=$m/munged.pid \
        --log-file=$m/munged.log --seed-file=$m/munged.seed --force" </dev/null >"$dir/log/munged.out" 2>&1 \
      || die "munged did not start: $(tail -n 3 "$dir/log/munged.out" "$m/munged.log" 2>/dev/null)"
    wait_for munged 10 test -S "$sock"
    started munged "$(cat "$m/munged.pid")"
  fi

  # MariaDB for slurmdbd: its own datadir, loopback only
  if [[ ! -d $dir/db/mysql ]]; then
    mariadb-install-db --datadir="$dir/db" --user=root --auth-root-authentication-method=socket \
      --skip-test-db >"$dir/log/mariadb-install.log" 2>&1 || die "mariadb-install-db failed ($dir/log/mariadb-install.log)"
  fi
  mariadbd --no-defaults --datadir="$dir/db" --user=root --bind-address=127.0.0.1 --port="$mysql_port" \
    --socket="$dir/run/mysqld.sock" --pid-file="$dir/run/mysqld.pid" --log-error="$dir/log/mariadb.log" \
    --skip-name-resolve </dev/null >>"$dir/log/mariadb.out" 2>&1 &
  started mariadbd $!
  wait_for mariadbd 30 mariadb --no-defaults --socket="$dir/run/mysqld.sock" -e "select 1"
  mariadb --no-defaults --socket="$dir/run/mysqld.sock" -e \
    "CREATE USER IF NOT EXISTS 'slurm'@'127.0.0.1' IDENTIFIED BY 'slurm';
     GRANT ALL ON slurm_acct_db.* TO 'slurm'@'127.0.0.1'; FLUSH PRIVILEGES;"

  local cpus mem auth
  cpus=${SLURM_CPUS:-$(nproc)}  # more than the cores oversubscribes them (the tests: short jobs side by side)
  mem=$(( $(awk '/MemAvailable/ {print $2}' /proc/meminfo) / 1024 * 8 / 10 ))  # MB, under what is free
  auth="AuthType=auth/munge
AuthInfo=cred_expire=5"
  cat >"$dir/slurmdbd.conf" <<EOF
$auth
DbdHost=localhost
DbdAddr=127.0.0.1
DbdPort=$((base + 2))
SlurmUser=root
LogFile=$dir/log/slurmdbd.log
PidFile=$dir/run/slurmdbd.pid
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=$mysql_port
StorageUser=slurm
StoragePass=slurm
StorageLoc=slurm_acct_db
EOF
  chmod 600 "$dir/slurmdbd.conf"
  cat >"$dir/slurm.conf" <<EOF
ClusterName=lrprl
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$base
SlurmdPort=$((base + 1))
SlurmUser=root
$auth
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool/%n
SlurmctldPidFile=$dir/run/slurmctld.pid
SlurmdPidFile=$dir/run/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
SchedulerParameters=batch_sched_delay=0,sched_interval=1,bf_interval=1
JobRequeue=1
ReturnToService=2
SlurmdParameters=config_overrides
KillWait=10
MinJobAge=300
SlurmctldTimeout=30
SlurmdTimeout=30
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
AccountingStoragePort=$((base + 2))
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
NodeName=$node NodeAddr=127.0.0.1 NodeHostname=$(hostname -s) CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
  export SLURM_CONF=$dir/slurm.conf

  slurmdbd -D </dev/null >>"$dir/log/slurmdbd.out" 2>&1 &
  started slurmdbd $!
  wait_for slurmdbd 30 sacctmgr -n show cluster
  sacctmgr -i add cluster lrprl >/dev/null 2>&1 || true
  slurmctld -D -f "$dir/slurm.conf" </dev/null >>"$dir/log/slurmctld.out" 2>&1 &
  started slurmctld $!
  wait_for slurmctld 30 scontrol ping
  slurmd -D -N "$node" -f "$dir/slurm.conf" </dev/null >>"$dir/log/slurmd.out" 2>&1 &
  started slurmd $!
  wait_for "slurmd (node $node idle)" 30 sh -c "sinfo -h -n $node -o %t | grep -q idle"
  trap - EXIT
  echo "export SLURM_CONF=$dir/slurm.conf"
}

case $cmd in
  up) up ;;
  down) down ;;
  *) die "unknown command $cmd (up|down)" ;;
esac
