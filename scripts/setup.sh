# Shared set-up for scripts/run.sh and scripts/test.sh (sourced, not run).
# Creates .venv with Python 3.11 and installs the project with the pinned versions of
# constraints.txt. A stamp file per extras skips the install when nothing changed since the
# last one; the test install also serves the system, so run.sh after test.sh installs nothing.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"

soe_python() {
    for candidate in python3.11 python3; do
        if command -v "$candidate" >/dev/null 2>&1 &&
            "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
            echo "$candidate"
            return 0
        fi
    done
    echo "SOE needs Python 3.11 (python3.11 or python3 on PATH)" >&2
    return 1
}

# soe_installed HASH EXTRAS: whether .venv holds the install of EXTRAS pinned by HASH. Every
# install with extras includes the base one, so for no extras any stamp of HASH will do.
soe_installed() {
    local hash=$1 extras=$2
    if [ -n "$extras" ]; then
        [ -f ".venv/.soe-installed-${hash}-${extras}" ]
    else
        compgen -G ".venv/.soe-installed-${hash}-*" >/dev/null
    fi
}

# soe_setup EXTRAS: EXTRAS is "" for the system, "test" for the test suite.
soe_setup() {
    local extras=$1
    if [ ! -x .venv/bin/python ]; then
        echo "== creating .venv"
        "$(soe_python)" -m venv .venv
    fi
    local spec="."
    [ -n "$extras" ] && spec=".[${extras}]"
    # One stamp per extras, named after the hash of what pins the install:
    # .venv/.soe-installed-HASH-EXTRAS ("base" for none).
    local hash stamp
    hash=$(cat pyproject.toml constraints.txt | sha256sum | cut -c1-16)
    stamp=".venv/.soe-installed-${hash}-${extras:-base}"
    if ! soe_installed "$hash" "$extras"; then
        echo "== installing dependencies (${spec}, pinned by constraints.txt)"
        .venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
        .venv/bin/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e "${spec}"
        # stamps of another hash are stale; the other extras' stamps of this hash still hold
        local old
        for old in .venv/.soe-installed-*; do
            [ -e "$old" ] || continue
            case "$old" in
                ".venv/.soe-installed-${hash}-"*) ;;
                *) rm -f "$old" ;;
            esac
        done
        touch "$stamp"
    fi
    # shellcheck disable=SC1091
    source .venv/bin/activate
}

# soe_apt PACKAGE COMMAND: install a Debian package when COMMAND is missing (root only).
soe_apt() {
    local package=$1 command=$2
    command -v "$command" >/dev/null 2>&1 && return 0
    if [ "$(id -u)" -ne 0 ]; then
        echo "== $command is missing: install the Debian package '$package' (needs root)" >&2
        return 1
    fi
    echo "== installing $package"
    if ! DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$package" >/dev/null 2>&1; then
        apt-get update -qq >/dev/null
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$package" >/dev/null
    fi
}
