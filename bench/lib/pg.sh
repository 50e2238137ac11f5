# A throwaway PostgreSQL cluster for the benches (sourced, not run): `pg_start DIR [ARGS]`
# makes a cluster in DIR/pg (DIR owned by `postgres`; fsync on, trust login on loopback),
# starts it on a free port with ARGS (`-c name=value` settings) and waits until it
# answers; sets PGBIN and PGPORT and defines `psql`. `pg_stop DIR` stops it (fast
# shutdown) and waits for it. The benches run as root (runuser), like the tests.
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

PGBIN=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort | tail -1)
[ -x "${PGBIN:-}/postgres" ] || { echo "PostgreSQL is not installed (apt-get install postgresql)"; exit 1; }

pg_start() {
  local dir=$1; shift
  chown postgres "$dir"
  PGPORT=$(free_port)
  runuser -u postgres -- "$PGBIN/initdb" -D "$dir/pg" -A trust -U postgres -E UTF8 >/dev/null
  runuser -u postgres -- "$PGBIN/postgres" -D "$dir/pg" -h 127.0.0.1 -p "$PGPORT" -k "$dir" "$@" \
      > "$dir/pg.log" 2>&1 &
  for _ in $(seq 100); do
    runuser -u postgres -- "$PGBIN/pg_isready" -q -h 127.0.0.1 -p "$PGPORT" && return 0
    sleep 0.1
  done
  echo "PostgreSQL did not start:"; cat "$dir/pg.log"; exit 1
}

psql() { runuser -u postgres -- "$PGBIN/psql" -q -h 127.0.0.1 -p "$PGPORT" -U postgres "$@"; }

pg_stop() {
  local dir=$1
  [ -f "$dir/pg/postmaster.pid" ] && kill -INT "$(head -1 "$dir/pg/postmaster.pid")" 2>/dev/null
  for _ in $(seq 100); do [ -f "$dir/pg/postmaster.pid" ] || break; sleep 0.1; done
}
