#!/usr/bin/env bash
# The restore drill: restore a backup into a scratch database and a scratch data folder, beside
# the live ones (which it does not touch), and check that it is whole (manage.py restorecheck:
# migrations applied, every file the records name present, the badge signing key present).
#
#   deploy/restore-drill.sh BACKUP_DIR
#
# Needs the right to create databases on the PostgreSQL server of DATABASE_URL. The scratch
# database (DRILL_DATABASE, default soe_restore_drill) and folder are removed afterwards.
# Exit status 0 when the backup restored whole. Run it from the SOE checkout (/opt/soe).
set -euo pipefail

backup=${1:?usage: deploy/restore-drill.sh BACKUP_DIR}
# shellcheck source=deploy/settings.sh
. "$(dirname "$0")/settings.sh"
here=$(cd "$(dirname "$0")/.." && pwd)
python=${PYTHON:-$here/.venv/bin/python}
drill_db=${DRILL_DATABASE:-soe_restore_drill}
case "$drill_db" in *[!a-z0-9_]* | '') echo "DRILL_DATABASE must be lower-case letters, digits and _" >&2; exit 2 ;; esac

# the same server and user, another database: postgres://user@host:port/NAME?options
base=${DATABASE_URL%%\?*}
query=${DATABASE_URL#"$base"}
server=${base%/*}
drill_url="$server/$drill_db$query"
scratch=$(mktemp -d "${TMPDIR:-/tmp}/soe-restore-drill.XXXXXX")
cleanup() {
    psql --quiet --dbname="$server/postgres$query" -c "DROP DATABASE IF EXISTS \"$drill_db\" WITH (FORCE)" >/dev/null || true
    rm -rf -- "$scratch"
}
trap cleanup EXIT

psql --quiet --dbname="$server/postgres$query" -c "DROP DATABASE IF EXISTS \"$drill_db\" WITH (FORCE)" >/dev/null
psql --quiet --dbname="$server/postgres$query" -c "CREATE DATABASE \"$drill_db\"" >/dev/null
SOE_ENV_FILE=/dev/null DATABASE_URL="$drill_url" SOE_DATA_DIR="$scratch" SOE_BADGES_KEY_DIR="$scratch/badge-keys" \
    "$here/deploy/restore.sh" "$backup"
cd "$here"
SOE_DATA_DIR="$scratch" SOE_BADGES_KEY_DIR="$scratch/badge-keys" DATABASE_URL="$drill_url" \
    "$python" manage.py restorecheck
echo "restore drill: $backup restores whole"
