#!/usr/bin/env bash
# Rebuild crates/morph/tests/data/scipy_fixture.mat with scipy in a throw-away venv
# (tools/.venv-scipy, gitignored). Exits 0 with a message when PyPI is unreachable.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv-scipy"
pkgs=(scipy==1.11.4 numpy==1.26.4)
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import scipy, numpy" 2>/dev/null; then
    python3 -m venv "$venv"
    if ! "$venv/bin/pip" install -q "${pkgs[@]}"; then
        echo "SKIP: could not install ${pkgs[*]}; fixture not rebuilt" >&2
        exit 0
    fi
fi
exec "$venv/bin/python" "$here/make_mat_fixture.py" "$@"
