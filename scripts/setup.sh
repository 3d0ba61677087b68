#!/usr/bin/env bash
# One-command, idempotent set-up of the erm_planner development environment.
#
#   bash scripts/setup.sh        (or: make setup)
#
# (a) creates .venv/ (Python 3.11) if missing
# (b) pip-installs requirements.txt + requirements-build.txt + requirements-lint.txt
#     (ROS 2 Jazzy from PyPI wheels; ruff and mypy); skipped when the stamp shows the same requirements hash
# (c) patches the wheels' exported CMake files (build-machine include paths),
#     then builds msg_defs/ (erm_planner_msgs) with plain CMake into .venv;
#     skipped when msg_defs/ and the requirements are unchanged
# (d) pip install -e . (erm_planner, console scripts on .venv/bin) and links
#     the package's share/ files (package.xml, config/) into .venv/share
# (d2) npm ci in test/js (the TypeScript MCAP reader of the tests), when node is there
# (e) verifies the interfaces import and that an rclpy publisher can be made
#
# Environment: PYTHON (interpreter used to create .venv; default python3, then
# python3.11), SETUP_FORCE=1 (ignore all stamps), JOBS (build parallelism).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
VPY="$VENV/bin/python"
MSG_SRC="$ROOT/msg_defs"
JOBS="${JOBS:-$(nproc 2>/dev/null || echo 2)}"
FORCE="${SETUP_FORCE:-0}"
T0=$SECONDS

log() { printf '[setup %3ds] %s\n' "$((SECONDS - T0))" "$*"; }
die() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }
hash_files() { sha256sum "$@" | sha256sum | cut -d' ' -f1; }
stamp_ok() { [ "$FORCE" != 1 ] && [ -f "$1" ] && [ "$(cat "$1")" = "$2" ]; }
# Run a command with its output in a log file; show the log's tail on failure.
run_logged() {
    local logfile="$1"; shift
    if ! "$@" >"$logfile" 2>&1; then
        tail -n 60 "$logfile" >&2
        die "command failed: $* (full log: $logfile)"
    fi
}

# The ROS wheels' .pth bootstrapper re-executes Python with .venv/lib on
# LD_LIBRARY_PATH unless this guard is set; a guard inherited from another
# venv's Python would leave that venv's libraries on the path.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

cd "$ROOT"

# ---------------------------------------------------------------- (a) venv
if [ ! -x "$VPY" ]; then
    PY=""
    for cand in ${PYTHON:-} python3 python3.11; do
        if command -v "$cand" >/dev/null 2>&1 &&
            [ "$("$cand" -c 'import sys; print("%d.%d" % sys.version_info[:2])')" = 3.11 ]; then
            PY="$cand"; break
        fi
    done
    [ -n "$PY" ] || die "Python 3.11 not found (the ROS 2 Jazzy wheels are cp311); set PYTHON=/path/to/python3.11"
    log "creating .venv with $(command -v "$PY") ($("$PY" --version 2>&1))"
    "$PY" -m venv "$VENV"
fi
PYVER="$("$VPY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
[ "$PYVER" = 3.11 ] || die ".venv has Python $PYVER, need 3.11: rm -rf .venv and re-run"

# ---------------------------------------------------------------- (b) pip
REQ_HASH="$(hash_files requirements.txt requirements-build.txt requirements-lint.txt)"
REQ_STAMP="$VENV/.stamp-requirements"
if stamp_ok "$REQ_STAMP" "$REQ_HASH"; then
    log "requirements: up to date"
else
    log "requirements: pip install -r requirements.txt -r requirements-build.txt -r requirements-lint.txt"
    run_logged "$VENV/pip-install.log" \
        "$VPY" -m pip install --disable-pip-version-check --no-input \
        -r requirements.txt -r requirements-build.txt -r requirements-lint.txt
    echo "$REQ_HASH" >"$REQ_STAMP"
    rm -f "$VENV/.stamp-erm_planner_msgs"   # new wheels: rebuild the interfaces
    log "requirements: installed"
fi

# ------------------------------------------------ (c) patch CMake exports
# The wheels' exported targets (share/*/cmake/*.cmake) name the include dirs of
# the machine that built them; point them at this venv's Python and numpy.
# Re-checked every run (cheap): a pip reinstall restores the original files.
PY_INC="$("$VPY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
NP_INC="$("$VPY" -c 'import numpy; print(numpy.get_include())')"
[ -f "$PY_INC/Python.h" ] || die "Python headers not found in $PY_INC (Python built without headers?)"
OLD_PREFIX=/opt/python/cp311-cp311
mapfile -d '' CMAKE_FILES < <(grep -rlZ --include='*.cmake' -F "$OLD_PREFIX" "$VENV/share" 2>/dev/null || true)
if [ "${#CMAKE_FILES[@]}" -gt 0 ]; then
    sed -i \
        -e "s#$OLD_PREFIX/lib/python3.11/site-packages/numpy/_core/include#$NP_INC#g" \
        -e "s#$OLD_PREFIX/include/python3.11#$PY_INC#g" \
        "${CMAKE_FILES[@]}"
    log "cmake exports: patched include paths in ${#CMAKE_FILES[@]} files"
    if grep -rlq --include='*.cmake' -F "$OLD_PREFIX" "$VENV/share"; then
        die "unpatched $OLD_PREFIX paths remain in $VENV/share/**/*.cmake"
    fi
fi

# -------------------------------------------- (c) build erm_planner_msgs
# build_interfaces NAME SRC_DIR: build the interface package in SRC_DIR with plain CMake
# into .venv, unless its files, the requirements and the Python are unchanged.
SITE="$VENV/lib/python$PYVER/site-packages"
build_interfaces() {
    local name="$1" src="$2" build="$ROOT/build/$1" files=() hash stamp
    mapfile -t files < <(cd "$ROOT" && find "${src#"$ROOT"/}" -type f ! -name '*~' | LC_ALL=C sort)
    [ "${#files[@]}" -gt 0 ] || die "$src is empty"
    hash="$( (cd "$ROOT" && hash_files "${files[@]}"); echo "$REQ_HASH $VPY")"
    hash="$(printf '%s' "$hash" | sha256sum | cut -d' ' -f1)"
    stamp="$VENV/.stamp-$name"
    if stamp_ok "$stamp" "$hash" && [ -d "$SITE/$name" ]; then
        log "$name: up to date"
        return
    fi
    log "$name: building ${src#"$ROOT"/}/ -> .venv (log: build/$name/*.log)"
    # A cache made for another source dir (moved checkout) cannot be reused.
    if [ -f "$build/CMakeCache.txt" ] &&
        ! grep -qxF "CMAKE_HOME_DIRECTORY:INTERNAL=$src" "$build/CMakeCache.txt"; then
        rm -rf "$build"
    fi
    mkdir -p "$build"
    # Remove what a previous build installed, so deleted interfaces do not linger.
    if [ -f "$build/install_manifest.txt" ]; then
        while IFS= read -r f; do
            case "$f" in "$VENV"/*) rm -f "$f" ;; esac
        done <"$build/install_manifest.txt"
    fi
    export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
    run_logged "$build/configure.log" cmake -S "$src" -B "$build" \
        -DCMAKE_BUILD_TYPE=Release \
        -DCMAKE_INSTALL_PREFIX="$VENV" \
        -DPython3_EXECUTABLE="$VPY" \
        -DBUILD_TESTING=OFF
    log "$name: configured; compiling with $JOBS jobs"
    run_logged "$build/build.log" cmake --build "$build" -j "$JOBS"
    run_logged "$build/install.log" cmake --install "$build"
    echo "$hash" >"$stamp"
    log "$name: installed"
}
build_interfaces erm_planner_msgs "$MSG_SRC"
# tf2_msgs/msg/TFMessage (the simulator's live /tf, /tf_static) where no tf2_msgs is
# installed: the ROS 2 wheels on PyPI have none (scripts/tf2_msgs/)
if [ -d "$SITE/tf2_msgs" ] && [ ! -f "$VENV/.stamp-tf2_msgs" ]; then
    log "tf2_msgs: installed (not built here)"
else
    build_interfaces tf2_msgs "$ROOT/scripts/tf2_msgs"
fi

# --------------------------------------------------- (d) erm_planner itself
PKG_HASH="$(hash_files setup.py setup.cfg)"
PKG_STAMP="$VENV/.stamp-erm_planner"
if stamp_ok "$PKG_STAMP" "$PKG_HASH" && [ -x "$VENV/bin/erm-plan" ]; then
    log "erm_planner: editable install up to date"
else
    log "erm_planner: pip install -e ."
    # setuptools is pinned in requirements.txt: no build isolation, no download.
    run_logged "$VENV/pip-install-erm_planner.log" \
        "$VPY" -m pip install --disable-pip-version-check --no-input \
        --no-build-isolation --no-deps -e .
    echo "$PKG_HASH" >"$PKG_STAMP"
fi
# Editable installs skip setup.py's data_files: link them like
# `colcon build --symlink-install` would (config/ as a whole, so new YAML
# files show up without re-running this script).
mkdir -p "$VENV/share/ament_index/resource_index/packages" "$VENV/share/erm_planner"
ln -sfn "$ROOT/resource/erm_planner" "$VENV/share/ament_index/resource_index/packages/erm_planner"
ln -sfn "$ROOT/package.xml" "$VENV/share/erm_planner/package.xml"
ln -sfn "$ROOT/config" "$VENV/share/erm_planner/config"

# ------------------------------------- (d2) the TypeScript MCAP reader (test/js)
# test/ros/test_recording_readers.py reads the recordings with the stack Foxglove reads files
# with (@mcap/core, @foxglove/rosmsg, @foxglove/rosmsg2-serialization): `npm ci` from
# test/js/package-lock.json. Without node/npm this is skipped (that test then skips).
JS_DIR="$ROOT/test/js"
JS_HASH="$(hash_files "$JS_DIR/package.json" "$JS_DIR/package-lock.json")"
JS_STAMP="$VENV/.stamp-test-js"
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
    log "test/js: node or npm not found: skipped (the Foxglove-stack MCAP check will be skipped)"
elif stamp_ok "$JS_STAMP" "$JS_HASH" && [ -d "$JS_DIR/node_modules/@mcap/core" ]; then
    log "test/js: node_modules up to date"
else
    log "test/js: npm ci ($(node --version))"
    # not fatal (e.g. no registry reachable): the JS check is then skipped, saying why
    if npm ci --prefix "$JS_DIR" --no-audit --no-fund --loglevel=error \
            >"$VENV/npm-ci-test-js.log" 2>&1; then
        echo "$JS_HASH" >"$JS_STAMP"
    else
        tail -n 20 "$VENV/npm-ci-test-js.log" >&2
        log "test/js: WARNING: npm ci failed (log: $VENV/npm-ci-test-js.log); the Foxglove-stack MCAP check will be skipped"
    fi
fi

# ------------------------------------------------------------- (e) verify
"$VPY" - <<'EOF' || die "verification failed (see the traceback above)"
import importlib.util

from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest
from erm_planner_msgs.srv import PlanTrajectory  # noqa: F401
from erm_planner_msgs.action import PlanTrajectory  # noqa: F401,F811
import rclpy
from rclpy.serialization import deserialize_message, serialize_message

assert PlannedTrajectory.DUPLICATE_REQUEST == 17
msg = PlanRequest(model='block', initial_state=[0.0, 1.0])
assert deserialize_message(serialize_message(msg), PlanRequest) == msg

# Creating a publisher needs the C type support (UnsupportedTypeSupport when
# the library path is wrong).
context = rclpy.Context()
rclpy.init(context=context)
try:
    node = rclpy.create_node('erm_planner_setup_check', context=context,
                             enable_rosout=False, start_parameter_services=False)
    node.create_publisher(PlanRequest, 'erm_planner_setup_check', 1)
    node.destroy_node()
finally:
    rclpy.shutdown(context=context)

spec = importlib.util.find_spec('erm_planner')
assert spec is not None, 'erm_planner is not importable'
EOF
for exe in erm-plan planner_node simulator_node; do
    [ -x "$VENV/bin/$exe" ] || die "console script .venv/bin/$exe missing"
done
log "verified: erm_planner_msgs msg/srv/action import, rclpy publisher OK, console scripts on .venv/bin"
log "done in $((SECONDS - T0)) s"
