#!/usr/bin/env bash
# Start what the tests use for real, as root, idempotently:
#   PostgreSQL (Debian's cluster) with a role `ablate` that may create databases;
#   a single-node SLURM cluster: munged, slurmctld and slurmd on localhost (conf in /etc/slurm).
# Usage: scripts/services.sh [postgres] [slurm]   (default: both)
set -euo pipefail
[ "$(id -u)" -eq 0 ] || { echo "services: run as root (it starts system daemons)" >&2; exit 1; }
want="${*:-postgres slurm}"
here="$(cd "$(dirname "$0")" && pwd)"

start_postgres() {
  local ver
  ver="$(ls /usr/lib/postgresql | sort -V | tail -1)"
  pg_lsclusters -h | grep -q "^$ver main" || pg_createcluster "$ver" main >/dev/null
  pg_lsclusters -h | grep -q "^$ver main .* online" || pg_ctlcluster "$ver" main start
  su postgres -c "psql -qtAc \"SELECT 1 FROM pg_roles WHERE rolname = 'ablate'\"" | grep -q 1 ||
    su postgres -c "psql -qc \"CREATE ROLE ablate LOGIN CREATEDB PASSWORD 'ablate'\""
  su postgres -c "psql -qtAc \"SELECT 1 FROM pg_database WHERE datname = 'ablate'\"" | grep -q 1 ||
    su postgres -c "createdb -O ablate ablate"
  echo "services: PostgreSQL $ver on 127.0.0.1:5432 (role ablate, password ablate)"
}

start_slurm() {
  mkdir -p /run/munge /var/log/munge /var/lib/munge /etc/munge
  chown munge:munge /run/munge /var/log/munge /var/lib/munge /etc/munge
  [ -s /etc/munge/munge.key ] || { dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null;
                                   chown munge:munge /etc/munge/munge.key; chmod 400 /etc/munge/munge.key; }
  pgrep -x munged >/dev/null || su -s /bin/sh munge -c munged
  mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
  chown slurm:slurm /var/spool/slurmctld /var/log/slurm
  cp "$here/slurm.conf" /etc/slurm/slurm.conf
  pgrep -x slurmctld >/dev/null || slurmctld
  pgrep -x slurmd >/dev/null || slurmd
  for _ in $(seq 50); do
    sinfo -h -o %T 2>/dev/null | grep -qE "idle|mix|alloc" && { echo "services: SLURM up ($(sinfo -h -o '%P %D %T'))"; return; }
    sleep 0.2
  done
  echo "services: SLURM did not come up; see /var/log/slurm/" >&2
  exit 1
}

for s in $want; do
  case "$s" in
    postgres) start_postgres ;;
    slurm) start_slurm ;;
    *) echo "services: unknown service $s (postgres, slurm)" >&2; exit 2 ;;
  esac
done
