# Shared set-up for scripts/run.sh and scripts/test.sh (sourced, not run).
# Creates .venv with Python 3.11 and installs the project with the pinned versions of
# constraints.txt. A stamp file skips the install when nothing changed since the last one.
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

# soe_setup EXTRAS: EXTRAS is "" for the system, "test" for the test suite.
soe_setup() {
    local extras=$1
    if [ ! -x .venv/bin/python ]; then
        echo "== creating .venv"
        "$(soe_python)" -m venv .venv
    fi
    local spec="."
    [ -n "$extras" ] && spec=".[${extras}]"
    local stamp
    stamp=$(cat pyproject.toml constraints.txt | sha256sum | cut -c1-16)-${extras:-base}
    if [ ! -f ".venv/.soe-installed-${stamp}" ]; then
        echo "== installing dependencies (${spec}, pinned by constraints.txt)"
        .venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
        .venv/bin/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e "${spec}"
        rm -f .venv/.soe-installed-*
        touch ".venv/.soe-installed-${stamp}"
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
