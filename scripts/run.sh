#!/usr/bin/env bash
# Set up and start SOE on its embedded defaults (SQLite, in-memory channel layer), with the
# demo data loaded and one demo station program (headless, on autopilot) connected to it, so
# that the demo student can start an assignment and watch it run live. Ctrl-C stops both.
# HOST and PORT choose the address (default 127.0.0.1:8000); DEMO_STATION=0 leaves the station out.
source "$(dirname "$0")/setup.sh"
soe_setup ""

export DEBUG=${DEBUG:-1}
if [ -z "${SECRET_KEY:-}" ]; then
    mkdir -p var
    [ -s var/secret_key ] || python -c 'import secrets; print(secrets.token_urlsafe(50))' > var/secret_key
    SECRET_KEY=$(cat var/secret_key)
    export SECRET_KEY
fi
HOST=${HOST:-127.0.0.1}
PORT=${PORT:-8000}

python manage.py migrate --no-input -v 0
DEMO_STATION_DIR="${SOE_DATA_DIR:-var}/demo-station"
python manage.py demo_data --station-key-file "$DEMO_STATION_DIR/key"
echo
echo "SOE is starting at http://${HOST}:${PORT}/  (health: http://${HOST}:${PORT}/healthz, admin: /admin/)"
echo "Press Ctrl-C to stop."

if [ "${DEMO_STATION:-1}" = "0" ]; then
    exec daphne -b "$HOST" -p "$PORT" lms.asgi:application
fi
daphne -b "$HOST" -p "$PORT" lms.asgi:application &
SERVER=$!
# The demo station: what a training centre runs on the PC beside the remote, here headless with
# the autopilot at the controls (docs/stations.md). It connects as soon as the server listens.
python -m simulator station --server "http://${HOST}:${PORT}" --key-file "$DEMO_STATION_DIR/key" \
    --device autopilot --headless --data-dir "$DEMO_STATION_DIR" &
STATION=$!
# Background jobs of a script ignore Ctrl-C (SIGINT), so both are told with SIGTERM, which each
# takes as "stop cleanly": the station ends a running session into its outbox first.
stop() {
    kill -TERM "$STATION" 2>/dev/null || true
    wait "$STATION" 2>/dev/null || true
    kill -TERM "$SERVER" 2>/dev/null || true
    wait "$SERVER" 2>/dev/null || true
}
trap stop INT TERM
# Either one ending ends the demo: a server that cannot start leaves nothing for the station.
wait -n "$SERVER" "$STATION" || true
stop
