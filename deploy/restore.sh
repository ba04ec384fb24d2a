#!/usr/bin/env bash
# Restore an SOE backup made by deploy/backup.sh: the database and the files.
#
#   deploy/restore.sh BACKUP_DIR
#
# Stop every SOE service first (systemctl stop 'soe-asgi@*' 'soe-worker@*'). The database of
# DATABASE_URL is replaced by the backup's (objects dropped and made again, in one
# transaction); MEDIA_ROOT and the badge key folder are replaced by the backup's, the former
# ones kept beside them as *.before-restore-TIME. Settings as for backup.sh (SOE_ENV_FILE).
# Checks the backup's SHA256SUMS before it changes anything.
set -euo pipefail

backup=${1:?usage: deploy/restore.sh BACKUP_DIR}
# shellcheck source=deploy/settings.sh
. "$(dirname "$0")/settings.sh"

for file in database.dump media.tar.gz SHA256SUMS; do
    [ -f "$backup/$file" ] || { echo "$backup has no $file: not a backup of deploy/backup.sh" >&2; exit 2; }
done
(cd "$backup" && sha256sum --check --quiet SHA256SUMS) || { echo "$backup is damaged: SHA256SUMS do not match" >&2; exit 2; }

stamp=$(date -u +%Y%m%dT%H%M%SZ)
pg_restore --clean --if-exists --no-owner --no-privileges --single-transaction --exit-on-error \
    --dbname="$DATABASE_URL" "$backup/database.dump"

umask 077
mkdir -p "$data_dir"
if [ -e "$data_dir/media" ]; then
    mv "$data_dir/media" "$data_dir/media.before-restore-$stamp"
fi
tar -C "$data_dir" -xzf "$backup/media.tar.gz"
if [ -f "$backup/badge-keys.tar.gz" ]; then
    if [ -e "$key_dir" ]; then
        mv "$key_dir" "$key_dir.before-restore-$stamp"
    fi
    mkdir -p "$key_dir"
    tar -C "$key_dir" -xzf "$backup/badge-keys.tar.gz"
fi
echo "restored $backup into $(basename "${DATABASE_URL%%\?*}") and $data_dir"
