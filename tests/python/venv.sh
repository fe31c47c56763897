#!/usr/bin/env bash
# Creates (or refreshes) the Python venv of the SciPy cross-checks at
# $REPO/target/py-venv with the versions pinned in tests/python/requirements.txt.
#
# The venv is rebuilt when it is missing or when requirements.txt or the
# python3 interpreter changed (a hash stamp inside the venv records both).
# Needs only python3; if its venv/ensurepip support is missing (Debian's
# python3 without python3-venv), installs python3-venv with apt-get when
# running as root. Prints one short line on success.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
req="$here/requirements.txt"
venv="$repo/target/py-venv"
stamp="$venv/.requirements.stamp"
log="$repo/target/py-venv.log"

python="${PYTHON:-python3}"
if ! command -v "$python" >/dev/null 2>&1; then
    echo "venv.sh: $python not found; install Python 3.11 or newer" >&2
    exit 1
fi

want="$({ cat "$req"; "$python" -c 'import sys; print(sys.executable, sys.version)'; } | sha256sum | cut -d' ' -f1)"
if [[ -x "$venv/bin/python" && -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
    echo "py-venv: up to date ($venv)"
    exit 0
fi

mkdir -p "$repo/target"
: >"$log"

make_venv() {
    rm -rf "$venv"
    "$python" -m venv "$venv" >>"$log" 2>&1
}

if ! make_venv; then
    # Debian/Ubuntu split venv and ensurepip out of python3 into python3-venv.
    if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
        pyver="$("$python" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')"
        {
            apt-get update -q
            DEBIAN_FRONTEND=noninteractive apt-get install -y -q python3-venv \
                || DEBIAN_FRONTEND=noninteractive apt-get install -y -q "python${pyver}-venv"
        } >>"$log" 2>&1 || { cat "$log" >&2; echo "venv.sh: apt-get install python3-venv failed" >&2; exit 1; }
        make_venv || { cat "$log" >&2; echo "venv.sh: python3 -m venv failed" >&2; exit 1; }
    else
        cat "$log" >&2
        echo "venv.sh: '$python -m venv' failed; install python3-venv (needs root)" >&2
        exit 1
    fi
fi

export PIP_DISABLE_PIP_VERSION_CHECK=1
if ! "$venv/bin/python" -m pip install -q --no-input -r "$req" >>"$log" 2>&1; then
    cat "$log" >&2
    echo "venv.sh: pip install -r $req failed" >&2
    exit 1
fi
echo "$want" >"$stamp"
echo "py-venv: installed $(grep -E '^[A-Za-z0-9_.-]+==' "$req" | tr '\n' ' ')into $venv"
