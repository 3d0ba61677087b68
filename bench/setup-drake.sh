#!/usr/bin/env bash
# Creates bench/.venv-drake (Python 3.11) for the optional Drake peer baseline
# (bench/drake_baseline.py) from bench/requirements-drake.txt; idempotent: a no-op when the
# stamp shows the same requirements. About 700 MB (the drake wheel ships SNOPT and IPOPT).
#
#   bash bench/setup-drake.sh        (make bench-drake runs it first)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="$HERE/.venv-drake"
REQ="$HERE/requirements-drake.txt"
STAMP="$VENV/.requirements.sha256"
want="$(sha256sum "$REQ" | cut -d' ' -f1)"
if [ -x "$VENV/bin/python" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
    exit 0
fi
PY=""
for cand in ${PYTHON:-} python3.11 python3; do
    if command -v "$cand" >/dev/null 2>&1 &&
        [ "$("$cand" -c 'import sys; print("%d.%d" % sys.version_info[:2])')" = 3.11 ]; then
        PY="$cand"; break
    fi
done
[ -n "$PY" ] || { echo "[setup-drake] Python 3.11 not found; set PYTHON=/path/to/python3.11" >&2; exit 1; }
# A guard inherited from .venv's ROS bootstrapper must not leak into this venv.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
echo "[setup-drake] installing $REQ into $VENV"
"$VENV/bin/python" -m pip install -q -r "$REQ"
"$VENV/bin/python" -c "from pydrake.solvers import SnoptSolver, IpoptSolver; \
assert SnoptSolver().available() and IpoptSolver().available(), 'SNOPT/IPOPT missing'"
echo "$want" > "$STAMP"
echo "[setup-drake] ok: $("$VENV/bin/python" -c 'from importlib.metadata import version; print("drake", version("drake"))')"
