#!/usr/bin/env bash
# One run of the face-descriptor benchmark beside dlib: dlib's timing, our criterion
# bench, dlib's timing again (the machine is shared: report ratios from one run).
# Needs the venv of tools/dlib_reference.sh (tools/.venv-dlib); without it only ours runs.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
py="$here/.venv-dlib/bin/python"
dlib() {
    if [ -x "$py" ]; then OMP_NUM_THREADS=1 "$py" "$here/dlib_descriptor_speed.py" --runs 5; else echo "dlib venv absent: run tools/dlib_reference.sh first" >&2; fi
}
dlib
cd "$here/.." && cargo bench -p hifihead-face --bench descriptor -- --warm-up-time 1 --measurement-time 3 2>&1 | grep -E "^descriptor|time:"
dlib
