#!/usr/bin/env bash
# Set up and start SOE on its embedded defaults (SQLite, in-memory channel layer), with the
# demo data loaded, one job worker (docs/jobs.md) and one demo station program (headless, on
# autopilot) connected to it, so that the demo student can start an assignment and watch it run
# live. Ctrl-C stops them all.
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

daphne -b "$HOST" -p "$PORT" lms.asgi:application &
SERVER=$!
# The job worker: verification replays, reports and certificates run there, beside the server,
# on the same database (docs/jobs.md).
python manage.py jobs_worker &
WORKER=$!
RUNNING=("$SERVER" "$WORKER")
STATION=""
if [ "${DEMO_STATION:-1}" != "0" ]; then
    # The demo station: what a training centre runs on the PC beside the remote, here headless
    # with the autopilot at the controls (docs/stations.md). It connects as soon as the server
    # listens.
    python -m simulator station --server "http://${HOST}:${PORT}" --key-file "$DEMO_STATION_DIR/key" \
        --device autopilot --headless --data-dir "$DEMO_STATION_DIR" &
    STATION=$!
    RUNNING+=("$STATION")
fi
# Background jobs of a script ignore Ctrl-C (SIGINT), so each is told with SIGTERM, which each
# takes as "stop cleanly": the station ends a running session into its outbox first, the worker
# finishes the job it is running.
stop() {
    for pid in $STATION $WORKER $SERVER; do
        kill -TERM "$pid" 2>/dev/null || true
        wait "$pid" 2>/dev/null || true
    done
}
trap stop INT TERM
# Any one ending ends the demo: a server that cannot start leaves nothing for the others.
wait -n "${RUNNING[@]}" || true
stop
