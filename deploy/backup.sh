#!/usr/bin/env bash
# Back up SOE: the database (pg_dump, custom format) and the files (MEDIA_ROOT: session logs,
# thickness fields and maps, reports, exports; and the badge signing keys) into one new folder,
# DEST/soe-YYYYMMDDTHHMMSSZ, with SHA256SUMS. Keeps the newest KEEP backups (default 14).
#
#   deploy/backup.sh [DEST]        DEST defaults to /var/backups/soe
#
# Settings come from the environment file SOE_ENV_FILE (default /etc/soe/soe.env) when it
# exists, else from the environment: DATABASE_URL, SOE_DATA_DIR, SOE_BADGES_KEY_DIR.
# Safe while SOE runs: the dump is one consistent snapshot, taken before the files, so every
# file a record of the dump names is already on disk when the files are archived.
set -euo pipefail

# shellcheck source=deploy/settings.sh
. "$(dirname "$0")/settings.sh"
dest_root=${1:-/var/backups/soe}
keep=${KEEP:-14}
case "$keep" in '' | *[!0-9]* | 0) echo "KEEP must be a whole number of at least 1, not '$keep'" >&2; exit 2 ;; esac

umask 077
mkdir -p "$dest_root"
name="soe-$(date -u +%Y%m%dT%H%M%SZ)"
partial="$dest_root/.$name.partial"
rm -rf "$partial"
mkdir "$partial"
trap 'rm -rf "$partial"' EXIT

pg_dump --format=custom --no-owner --no-privileges --dbname="$DATABASE_URL" --file="$partial/database.dump"
mkdir -p "$data_dir/media"
tar -C "$data_dir" -czf "$partial/media.tar.gz" media
if [ -d "$key_dir" ]; then
    tar -C "$key_dir" -czf "$partial/badge-keys.tar.gz" .
fi
(cd "$partial" && sha256sum -- * > SHA256SUMS)
mv "$partial" "$dest_root/$name"
trap - EXIT

# the newest $keep stay (names sort by time)
find "$dest_root" -maxdepth 1 -name 'soe-*' -type d | sort | head -n "-$keep" | while read -r old; do
    rm -rf -- "$old"
done
echo "$dest_root/$name"
