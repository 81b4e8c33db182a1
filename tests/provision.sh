#!/usr/bin/env bash
# The services the fast suite talks to, on a machine that may have only Python and a package
# manager: Redis at 127.0.0.1:$REDIS_PORT, PostgreSQL at 127.0.0.1:$PG_PORT (user postgres, trust
# auth, database "test"), and Debian's Chromium for the browser tests. Whatever already answers is
# used as it is; what is missing is installed from the distribution's packages (never a browser a
# tool downloads) and started as a throwaway server under $NACRELAB_SERVICES_DIR (no data kept).
# Idempotent: `make test` runs it every time, and it returns at once when everything answers.
set -euo pipefail

REDIS_PORT="${REDIS_PORT:-6379}"
PG_PORT="${PG_PORT:-5432}"
DIR="${NACRELAB_SERVICES_DIR:-${TMPDIR:-/tmp}/nacrelab-test-services}"
mkdir -p "$DIR"

apt_install() {  # package names; needs root (the test machines of this project run as root)
  if ! command -v apt-get >/dev/null; then
    echo "provision: $* missing and no apt-get to install it" >&2
    return 1
  fi
  if [ ! -f "$DIR/.apt-updated" ]; then
    DEBIAN_FRONTEND=noninteractive apt-get update -q >/dev/null && touch "$DIR/.apt-updated"
  fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$@" >/dev/null
}

wait_for() {  # seconds, command...
  local n=$(( $1 * 5 )); shift
  for _ in $(seq "$n"); do "$@" >/dev/null 2>&1 && return 0; sleep 0.2; done
  "$@"
}

# --- Redis ---------------------------------------------------------------------------------------
redis_up() { redis-cli -h 127.0.0.1 -p "$REDIS_PORT" ping 2>/dev/null | grep -q PONG; }
if ! (command -v redis-cli >/dev/null && redis_up); then
  command -v redis-server >/dev/null || apt_install redis-server
  redis-server --daemonize yes --bind 127.0.0.1 --port "$REDIS_PORT" --save "" --appendonly no \
    --dir "$DIR" --logfile "$DIR/redis-$REDIS_PORT.log" --pidfile "$DIR/redis-$REDIS_PORT.pid"
  wait_for 10 redis_up
  echo "provision: started a throwaway Redis on 127.0.0.1:$REDIS_PORT"
fi

# --- PostgreSQL ----------------------------------------------------------------------------------
pg_bin() { ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1; }
pg_up() { "$(pg_bin)/psql" -h 127.0.0.1 -p "$PG_PORT" -U postgres -d test -Atc "select 1" 2>/dev/null | grep -q 1; }
if ! { [ -n "$(pg_bin)" ] && pg_up; }; then
  [ -n "$(pg_bin)" ] || apt_install postgresql
  BIN="$(pg_bin)"
  id postgres >/dev/null 2>&1 || useradd --system --home-dir "$DIR" postgres
  run_pg() { if [ "$(id -u)" = 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi; }
  DATA="$DIR/pg-$PG_PORT"
  if ! "$BIN/psql" -h 127.0.0.1 -p "$PG_PORT" -U postgres -d postgres -Atc "select 1" >/dev/null 2>&1; then
    rm -rf "$DATA"
    mkdir -p "$DATA"
    chown postgres "$DATA" "$DIR" 2>/dev/null || true
    run_pg "$BIN/initdb" -D "$DATA" -U postgres --auth=trust >/dev/null
    run_pg "$BIN/pg_ctl" -D "$DATA" -l "$DATA/server.log" -w \
      -o "-c listen_addresses=127.0.0.1 -p $PG_PORT -k $DATA -c fsync=off" start >/dev/null
    echo "provision: started a throwaway PostgreSQL on 127.0.0.1:$PG_PORT"
  fi
  "$BIN/psql" -h 127.0.0.1 -p "$PG_PORT" -U postgres -d postgres -Atc \
    "select 1 from pg_database where datname = 'test'" | grep -q 1 \
    || "$BIN/createdb" -h 127.0.0.1 -p "$PG_PORT" -U postgres test
  wait_for 10 pg_up
fi

# --- Chromium (the browser tests) -----------------------------------------------------------------
if [ "${PROVISION_CHROMIUM:-1}" = 1 ] && [ ! -x /usr/bin/chromium ]; then
  apt_install chromium
fi
