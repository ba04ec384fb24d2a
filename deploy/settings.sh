# Sourced by backup.sh, restore.sh and restore-drill.sh: their settings. The environment file
# SOE_ENV_FILE (default /etc/soe/soe.env) is read when it exists, its variables exported, then
# DATABASE_URL must be set (there or in the environment); data_dir and key_dir are where
# MEDIA_ROOT and the badge signing keys live (SOE_DATA_DIR, SOE_BADGES_KEY_DIR).
env_file=${SOE_ENV_FILE:-/etc/soe/soe.env}
if [ -f "$env_file" ]; then
    set -a
    # shellcheck disable=SC1090
    . "$env_file"
    set +a
fi
: "${DATABASE_URL:?DATABASE_URL is not set (in $env_file or the environment)}"
data_dir=${SOE_DATA_DIR:-/var/lib/soe}
key_dir=${SOE_BADGES_KEY_DIR:-$data_dir/badge-keys}
