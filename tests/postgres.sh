#!/usr/bin/env bash
# A throw-away PostgreSQL cluster for the tests (tests/db_backends.py), no service needed.
#
#   eval "$(tests/postgres.sh start)"     # prints the exports: HIERCTL_TEST_POSTGRES_URL, ...
#   .venv/bin/python -m pytest -q tests/app/test_store.py
#   tests/postgres.sh restart             # a restart (an outage of a second or two)
#   tests/postgres.sh stop                # stops it and deletes its files
#
# The cluster lives in a fresh directory under /tmp, listens on 127.0.0.1 on a free port and
# on a socket in that directory, trusts local connections, and has a login role `hierctl`
# that may CREATE DATABASE (each test database is created and dropped by the fixtures).
# initdb refuses root: as root it runs as the `postgres` system user (created if missing).
# The binaries are found on PATH or in Debian's /usr/lib/postgresql/*/bin (not on PATH).
set -euo pipefail

pg_bindir() {
  # resolved: a PATH entry may be a lone symlink to initdb, without psql beside it
  if command -v initdb >/dev/null 2>&1; then dirname "$(readlink -f "$(command -v initdb)")"; return; fi
  local d
  d=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1)
  [ -n "$d" ] && [ -x "$d/initdb" ] || { echo "postgres.sh: no initdb found" >&2; return 1; }
  echo "$d"
}

# run CMD as the cluster's owner: ourselves, or `postgres` when we are root
as_owner() {
  # from /: the postgres user may not be allowed into the current directory (/root/...)
  if [ "$(id -u)" -eq 0 ]; then (cd / && runuser -u postgres -- "$@"); else "$@"; fi
}

free_port() {
  python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

start() {
  local bin dir port
  bin=$(pg_bindir)
  if [ "$(id -u)" -eq 0 ] && ! id postgres >/dev/null 2>&1; then
    useradd --system --no-create-home --shell /usr/sbin/nologin postgres
  fi
  dir=$(mktemp -d /tmp/hierctl-pg.XXXXXX)
  chmod 755 "$dir"
  [ "$(id -u)" -ne 0 ] || chown postgres: "$dir"
  port=$(free_port)
  # a failed start leaves nothing behind
  trap "as_owner '$bin/pg_ctl' -D '$dir/data' -m immediate stop >/dev/null 2>&1 || true; rm -rf '$dir'" EXIT
  as_owner "$bin/initdb" -D "$dir/data" -A trust -E UTF8 --locale=C.UTF-8 >"$dir/initdb.log" 2>&1 \
    || as_owner "$bin/initdb" -D "$dir/data" -A trust -E UTF8 --no-locale >"$dir/initdb.log" 2>&1 \
    || { cat "$dir/initdb.log" >&2; exit 1; }
  # fsync off: a test cluster need not survive a power cut, and commits get much cheaper
  as_owner "$bin/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 60 \
    -o "-h 127.0.0.1 -p $port -k $dir -c fsync=off -c synchronous_commit=off -c full_page_writes=off -c max_connections=200" \
    start >/dev/null || { cat "$dir/server.log" >&2; exit 1; }
  as_owner "$bin/psql" -q -h "$dir" -p "$port" -d postgres -v ON_ERROR_STOP=1 \
    -c "CREATE ROLE hierctl LOGIN CREATEDB" >/dev/null
  trap - EXIT
  echo "$dir" >/tmp/hierctl-pg.last
  echo "export HIERCTL_TEST_POSTGRES_DIR=$dir"
  echo "export HIERCTL_TEST_POSTGRES_URL=postgresql+psycopg://hierctl@127.0.0.1:$port/postgres"
  echo "export HIERCTL_REQUIRE_POSTGRES=1"
}

stop() {
  local dir=${1:-${HIERCTL_TEST_POSTGRES_DIR:-$(cat /tmp/hierctl-pg.last 2>/dev/null || true)}}
  [ -n "$dir" ] && [ -d "$dir/data" ] || { echo "postgres.sh: no cluster to stop" >&2; return 0; }
  as_owner "$(pg_bindir)/pg_ctl" -D "$dir/data" -m fast -w stop >/dev/null || true
  rm -rf "$dir"
  if [ "$(cat /tmp/hierctl-pg.last 2>/dev/null || true)" = "$dir" ]; then rm -f /tmp/hierctl-pg.last; fi
}

# restart the cluster (the options of its start): what a test of an outage does
restart() {
  local dir=${1:-${HIERCTL_TEST_POSTGRES_DIR:-$(cat /tmp/hierctl-pg.last 2>/dev/null || true)}}
  [ -n "$dir" ] && [ -d "$dir/data" ] || { echo "postgres.sh: no cluster to restart" >&2; return 1; }
  as_owner "$(pg_bindir)/pg_ctl" -D "$dir/data" -l "$dir/server.log" -m fast -w -t 60 restart >/dev/null
}

case "${1:-}" in
  start) start ;;
  stop) stop "${2:-}" ;;
  restart) restart "${2:-}" ;;
  bindir) pg_bindir ;;
  *) echo "usage: $0 start|stop [DIR]|restart [DIR]|bindir" >&2; exit 2 ;;
esac
