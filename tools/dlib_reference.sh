#!/usr/bin/env bash
# Build the throw-away dlib virtualenv (tools/.venv-dlib, gitignored) and write the
# reference JSON of crates/face/tests/reference/ (or, with --speed, print dlib timings).
# Exits 0 with a clear message when PyPI is unreachable and no venv is cached.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv-dlib"
# dlib-bin 20.0.1.post1 has a cp311 manylinux wheel (checked 2026-12); numpy/pillow latest.
pkgs=(dlib-bin==20.0.1.post1 numpy pillow)
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import dlib, numpy, PIL" 2>/dev/null; then
    python3 -m venv "$venv"
    if ! "$venv/bin/pip" install -q "${pkgs[@]}"; then
        echo "SKIP: could not install ${pkgs[*]} (PyPI unreachable?); reference JSON not rebuilt" >&2
        exit 0
    fi
fi
if [ "${1:-}" = "--speed" ]; then
    shift
    exec "$venv/bin/python" "$here/dlib_speed.py" "$@"
fi
exec "$venv/bin/python" "$here/dlib_reference.py" "$@"
