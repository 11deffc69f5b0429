#!/usr/bin/env bash
# A single-node SLURM cluster on this machine for tests/test_slurm.py: Debian's slurm-wlm
# and munge, slurmctld and slurmd on localhost, one partition "debug" with every core, and
# job accounting (slurmdbd on a local MariaDB): submitit reads a job's state with sacct,
# and without accounting it never sees a cancelled job end and waits for it for ever.
# Run as root (CI does, from .ci/run). Idempotent: returns at once when the cluster
# already answers. The daemons run until the machine stops (tests only submit to them).
#
#   sudo bash .ci/setup_slurm.sh          # then: sinfo; nlsysid-run -m ... hydra/launcher=slurm
set -euo pipefail

log=/var/log/slurm
accounting() {
    scontrol show config 2>/dev/null | grep -q 'AccountingStorageType *= accounting_storage/slurmdbd'
}
up() { [ "$(sinfo -h -o %T 2>/dev/null | head -1)" = idle ] && accounting && sacct -n -X >/dev/null 2>&1; }

if command -v sinfo >/dev/null && up; then
    echo "setup_slurm: the cluster is up already"; exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "setup_slurm: must run as root (installs packages, starts daemons)" >&2; exit 1
fi
if ! command -v slurmdbd >/dev/null || ! command -v mariadbd-safe >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        slurm-wlm slurmdbd munge mariadb-server >/dev/null
fi
install -d -m 0755 /etc/slurm /var/spool/slurmctld /var/spool/slurmd "$log"

# munge: the authentication every SLURM daemon and client uses (the package made a key)
install -d -o munge -g munge -m 0755 /run/munge
[ -s /etc/munge/munge.key ] || runuser -u munge -- mungekey --create
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    runuser -u munge -- /usr/sbin/munged
fi

# the accounting database: MariaDB on localhost, with a local user for slurmdbd
install -d -o mysql -g mysql -m 0755 /run/mysqld
if ! mariadb-admin ping >/dev/null 2>&1; then
    (mariadbd-safe --user=mysql >/dev/null 2>&1 &)
    for _ in $(seq 60); do mariadb-admin ping >/dev/null 2>&1 && break; sleep 1; done
fi
mariadb -e "CREATE USER IF NOT EXISTS 'slurm'@'localhost' IDENTIFIED BY 'slurm';
            GRANT ALL ON slurm_acct_db.* TO 'slurm'@'localhost';"
cat >/etc/slurm/slurmdbd.conf <<EOF
AuthType=auth/munge
DbdHost=localhost
SlurmUser=root
StorageType=accounting_storage/mysql
StorageHost=localhost
StorageUser=slurm
StoragePass=slurm
StorageLoc=slurm_acct_db
LogFile=${log}/slurmdbd.log
PidFile=/run/slurmdbd.pid
EOF
chmod 0600 /etc/slurm/slurmdbd.conf  # slurmdbd refuses a readable password file
if ! pgrep -x slurmdbd >/dev/null; then
    slurmdbd
    for _ in $(seq 30); do sacctmgr -n list cluster >/dev/null 2>&1 && break; sleep 1; done
fi

# slurm.conf from what slurmd detects here (CPUs, sockets, memory); jobs run as their
# submitter, tracked by process (no cgroups in a container)
node=$(slurmd -C | head -1)
host=$(hostname -s)
cat >/etc/slurm/slurm.conf <<EOF
ClusterName=nlsysid
SlurmctldHost=${host}(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=${log}/slurmctld.log
SlurmdLogFile=${log}/slurmd.log
# a cancelled job gets SIGTERM, then SIGKILL this many seconds later (submitit ignores
# SIGTERM, so the job runs until SIGKILL: a short wait keeps a cancel quick)
KillWait=1
${node%% UpTime=*} NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
sacctmgr -i add cluster nlsysid >/dev/null 2>&1 || true # (already there: fine)

# a controller started before accounting was configured must start again to use it
if pgrep -x slurmctld >/dev/null && ! accounting; then
    scontrol shutdown slurmctld >/dev/null 2>&1 || true
    for _ in $(seq 30); do pgrep -x slurmctld >/dev/null || break; sleep 1; done
fi
pgrep -x slurmctld >/dev/null || slurmctld
pgrep -x slurmd >/dev/null || slurmd
for _ in $(seq 60); do
    up && { echo "setup_slurm: up ($(sinfo -h -o '%P %D node(s) %c CPUs %T'))"; exit 0; }
    scontrol update nodename="$host" state=resume >/dev/null 2>&1 || true
    sleep 1
done
echo "setup_slurm: the cluster did not come up; its logs:" >&2
tail -n 20 "$log"/slurmdbd.log "$log"/slurmctld.log "$log"/slurmd.log >&2 || true
exit 1
