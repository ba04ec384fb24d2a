#!/usr/bin/env bash
# Set up and start SOE on its embedded defaults (SQLite, in-memory channel layer), with the
# demo data loaded. Ctrl-C stops it. HOST and PORT choose the address (default 127.0.0.1:8000).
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
python manage.py demo_data
echo
echo "SOE is starting at http://${HOST}:${PORT}/  (health: http://${HOST}:${PORT}/healthz, admin: /admin/)"
echo "Press Ctrl-C to stop."
exec daphne -b "$HOST" -p "$PORT" lms.asgi:application
