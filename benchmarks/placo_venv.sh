#!/usr/bin/env bash
# A separate virtual environment for PlaCo, the peer benchmarks/step_time.py times beside pink.
#
# `placo` from PyPI pins `pin==3.8.0`, which conflicts with this project's Pinocchio, so it
# lives in a venv of its own (default benchmarks/.venv-placo, or $HYBRID_QP_PLACO_VENV) and
# benchmarks/placo_harness.py runs there in a subprocess. Idempotent: an existing venv that
# already imports placo is left as it is. Prints the venv's python on the last line.
#
#   bash benchmarks/placo_venv.sh            # then: python benchmarks/step_time.py ...
#   PYTHON=python3.11 bash benchmarks/placo_venv.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${HYBRID_QP_PLACO_VENV:-$here/.venv-placo}"
base_python="${PYTHON:-python3}"
py="$venv/bin/python"
if [ ! -x "$py" ]; then
    echo "creating $venv with $("$base_python" --version 2>&1)" >&2
    "$base_python" -m venv "$venv"
fi
if ! "$py" -c "import placo, numpy" >/dev/null 2>&1; then
    "$py" -m pip install --quiet --upgrade pip >&2
    "$py" -m pip install --quiet placo numpy >&2
fi
"$py" -c "import importlib.metadata as m, pinocchio; print('placo', m.version('placo'), 'with pinocchio', pinocchio.__version__)" >&2
echo "$py"
