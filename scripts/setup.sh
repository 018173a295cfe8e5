#!/usr/bin/env bash
# Set up SMART on this machine: Python venv with ROS 2 Jazzy from PyPI (or a
# system ROS 2 Jazzy), the project's dependencies, and a colcon build of every
# package under src/ into install/. Writes scripts/env.sh.
#
# Idempotent: a second run with nothing changed only checks stamps.
#
#   scripts/setup.sh              # venv ROS (default), or system ROS when
#                                 # /opt/ros/jazzy exists and there is no .venv
#   SMART_ROS=system scripts/setup.sh
#   SMART_PYTHON=python3.12 scripts/setup.sh
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="$ROOT/.venv"
STEP="start"
LOG_DIR="$ROOT/log/setup"
mkdir -p "$LOG_DIR"

fail() {
  echo "setup.sh: step '$STEP' failed: $*" >&2
  exit 1
}
trap 'rc=$?; [ $rc -ne 0 ] && echo "setup.sh: step \"$STEP\" failed (exit $rc); see $LOG_DIR/$STEP.log if it exists" >&2' EXIT

step() { STEP="$1"; echo "== $1"; }

# Only one setup at a time in this checkout (colcon shares build/).
exec 9>"$ROOT/log/.setup.lock"
flock 9

hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1; }

# ---------------------------------------------------------------- system packages
# cmake and a C/C++ compiler build smart_msgs; Chromium runs the dashboard's
# browser tests. Installed with apt when missing and we may (root); otherwise
# named, so the user knows what to install.
step "system-packages"
need=()
command -v cmake >/dev/null 2>&1 || need+=(cmake)
command -v cc >/dev/null 2>&1 || need+=(gcc)
command -v c++ >/dev/null 2>&1 || need+=(g++)
[ -x /usr/bin/chromium ] || [ "${SMART_NO_BROWSER:-0}" = 1 ] || need+=(chromium)
command -v dot >/dev/null 2>&1 || need+=(graphviz)
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "installing with apt: ${need[*]}"
    { apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${need[@]}"; } \
      > "$LOG_DIR/system-packages.log" 2>&1 ||
      fail "apt-get could not install ${need[*]}; see $LOG_DIR/system-packages.log"
  else
    for p in "${need[@]}"; do
      case "$p" in
        chromium) echo "note: Chromium (/usr/bin/chromium) is missing: the dashboard's browser tests will fail" \
                       "until you install it (apt-get install chromium), or set SMART_NO_BROWSER=1 to silence this" ;;
        graphviz) echo "note: Graphviz (dot) is missing: smart-petri draw can write DOT but not SVG/PNG" ;;
        *) fail "'$p' is missing; install it (Debian/Ubuntu: sudo apt-get install $p)" ;;
      esac
    done
  fi
fi

# ---------------------------------------------------------------- which ROS
step "choose-ros"
ROS_MODE="${SMART_ROS:-}"
if [ -z "$ROS_MODE" ]; then
  if [ -f /opt/ros/jazzy/setup.bash ] && [ ! -d "$VENV" ]; then
    ROS_MODE=system
  else
    ROS_MODE=venv
  fi
fi
case "$ROS_MODE" in
  venv|system) ;;
  *) fail "SMART_ROS must be 'venv' or 'system', not '$ROS_MODE'" ;;
esac
echo "ROS 2 from: $ROS_MODE"

# ---------------------------------------------------------------- python env
if [ "$ROS_MODE" = venv ]; then
  step "python"
  PY="${SMART_PYTHON:-}"
  if [ -z "$PY" ]; then
    for cand in python3.11 python3.12 python3.13 python3.10 python3; do
      if command -v "$cand" >/dev/null 2>&1 &&
         "$cand" -c 'import sys; sys.exit(not ((3, 10) <= sys.version_info[:2] <= (3, 13)))' 2>/dev/null; then
        PY="$cand"; break
      fi
    done
  fi
  [ -n "$PY" ] || fail "no Python 3.10-3.13 found (set SMART_PYTHON)"
  if [ ! -x "$VENV/bin/python" ]; then
    step "venv"
    "$PY" -m venv "$VENV" > "$LOG_DIR/venv.log" 2>&1 ||
      fail "could not create $VENV with $PY (on Debian: apt-get install python3-venv); see $LOG_DIR/venv.log"
  fi
  step "pip-install"
  want="$(hash_of requirements.txt)"
  have="$(cat "$VENV/.smart-requirements" 2>/dev/null || true)"
  if [ "$want" != "$have" ]; then
    "$VENV/bin/python" -m pip install -q --upgrade pip > "$LOG_DIR/pip-install.log" 2>&1 || true
    "$VENV/bin/python" -m pip install -r requirements.txt >> "$LOG_DIR/pip-install.log" 2>&1 ||
      fail "pip could not install requirements.txt; the last lines of $LOG_DIR/pip-install.log: $(grep -v 'is ignored' "$LOG_DIR/pip-install.log" | tail -3)"
    echo "$want" > "$VENV/.smart-requirements"
    rm -f "$VENV/.smart-fixed"
  else
    echo "requirements unchanged"
  fi

  # The wheels' exported CMake files name the include dirs of the machine they
  # were built on, and the ament index names its prefix: point them here.
  # Every ros-jazzy-* install brings them back, so this runs after the last one.
  step "fix-ros-wheels"
  if [ ! -f "$VENV/.smart-fixed" ]; then
    pyinc="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
    npinc="$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')"
    [ -f "$pyinc/Python.h" ] || fail "no Python.h in $pyinc (on Debian: apt-get install python3-dev)"
    { grep -rlE '/opt/python/cp[0-9]+-cp[0-9]+' "$VENV/share" --include='*.cmake' 2>/dev/null || true; } |
      xargs -r sed -i -E \
        -e "s#/opt/python/cp[0-9]+-cp[0-9]+/lib/python3\.[0-9]+/site-packages/numpy/_core/include#${npinc}#g" \
        -e "s#/opt/python/cp[0-9]+-cp[0-9]+/include/python3\.[0-9]+#${pyinc}#g"
    if grep -rqE '/opt/python/cp[0-9]+' "$VENV/share" --include='*.cmake'; then
      fail "some CMake files still name /opt/python after the rewrite"
    fi
    for f in "$VENV"/share/ament_index/resource_index/parent_prefix_path/*; do
      [ -f "$f" ] && : > "$f"
    done
    touch "$VENV/.smart-fixed"
  else
    echo "already fixed"
  fi
  ROS_ENV="export VIRTUAL_ENV=\"$VENV\"
export PATH=\"$VENV/bin:\$PATH\"
export AMENT_PREFIX_PATH=\"$VENV\${AMENT_PREFIX_PATH:+:\$AMENT_PREFIX_PATH}\"
export CMAKE_PREFIX_PATH=\"$VENV\${CMAKE_PREFIX_PATH:+:\$CMAKE_PREFIX_PATH}\""
else
  step "system-ros"
  [ -f /opt/ros/jazzy/setup.bash ] || fail "SMART_ROS=system but /opt/ros/jazzy/setup.bash does not exist"
  set +u; source /opt/ros/jazzy/setup.bash; set -u
  step "pip-install"
  # Only the project's own Python dependencies; ROS comes from apt.
  want="$(hash_of requirements.txt)"
  SYSVENV="$ROOT/.venv-system"
  if [ ! -x "$SYSVENV/bin/python" ]; then
    python3 -m venv --system-site-packages "$SYSVENV" > "$LOG_DIR/venv.log" 2>&1 ||
      fail "could not create $SYSVENV; see $LOG_DIR/venv.log"
  fi
  if [ "$want" != "$(cat "$SYSVENV/.smart-requirements" 2>/dev/null || true)" ]; then
    sed -n '/# @nonros/,$p' requirements.txt | grep -vE '^(numpy|PyYAML)' > "$LOG_DIR/requirements-nonros.txt"
    "$SYSVENV/bin/python" -m pip install -r "$LOG_DIR/requirements-nonros.txt" > "$LOG_DIR/pip-install.log" 2>&1 ||
      fail "pip could not install the non-ROS requirements; see $LOG_DIR/pip-install.log"
    echo "$want" > "$SYSVENV/.smart-requirements"
  fi
  VENV="$SYSVENV"
  ROS_ENV="source /opt/ros/jazzy/setup.bash
export VIRTUAL_ENV=\"$SYSVENV\"
export PATH=\"$SYSVENV/bin:\$PATH\""
fi

# ---------------------------------------------------------------- colcon build
step "colcon-build"
eval "$ROS_ENV"
stamp="$ROOT/install/.smart-build-stamp"
# config/ too: smart_common installs its files (share/smart_common/config, for ros2 run).
srcsum="$( (find src config -type f -not -path '*/__pycache__/*' -not -name '*.pyc' -printf '%p %s %T@\n' | sort; echo "$ROS_MODE") | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$stamp" 2>/dev/null || true)" != "$srcsum" ]; then
  colcon --log-base "$ROOT/log/colcon" build --merge-install \
    --base-paths src --build-base "$ROOT/build" --install-base "$ROOT/install" \
    --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python" \
    > "$LOG_DIR/colcon-build.log" 2>&1 ||
    fail "colcon build failed; the failing package's output is in $LOG_DIR/colcon-build.log: $(grep -E 'Failed|error' "$LOG_DIR/colcon-build.log" | head -5)"
  echo "$srcsum" > "$stamp"
else
  echo "sources unchanged since the last build"
fi

# ---------------------------------------------------------------- env.sh
step "env"
cat > "$ROOT/scripts/env.sh" <<EOF
# Generated by scripts/setup.sh ($ROS_MODE ROS); do not edit, do not commit.
# Usage: source scripts/env.sh
export SMART_ROOT="$ROOT"
$ROS_ENV
if [ -f "$ROOT/install/local_setup.bash" ] && [ -n "\${BASH_VERSION:-}" ]; then
  source "$ROOT/install/local_setup.bash"
elif [ -f "$ROOT/install/local_setup.sh" ]; then
  AMENT_CURRENT_PREFIX="$ROOT/install" . "$ROOT/install/local_setup.sh"
fi
# Project executables (ros2 run looks in install/lib/<pkg>; so does PATH here).
for _d in "$ROOT"/install/lib/smart_*; do
  [ -d "\$_d" ] && case ":\$PATH:" in *":\$_d:"*) ;; *) PATH="\$_d:\$PATH" ;; esac
done
unset _d
export PATH
export RMW_IMPLEMENTATION=\${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
# Fast DDS profile: shared-memory transport with a segment large enough for
# 720p images (see docs/transport.md).
if [ -f "$ROOT/config/fastdds.xml" ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE=\${FASTRTPS_DEFAULT_PROFILES_FILE:-"$ROOT/config/fastdds.xml"}
fi
# glibc malloc: serve buffers up to 64 MiB from the heap and keep freed heap
# memory, so the 2.7 MB image buffers each frame are not fresh mmap()ed pages
# that fault in again (capture -> world 5-6 ms shorter; docs/latency.md).
export MALLOC_MMAP_THRESHOLD_=\${MALLOC_MMAP_THRESHOLD_:-67108864}
export MALLOC_TRIM_THRESHOLD_=\${MALLOC_TRIM_THRESHOLD_:-268435456}
export MALLOC_TOP_PAD_=\${MALLOC_TOP_PAD_:-33554432}
export PYTHONUNBUFFERED=1
EOF

step "check"
(set +u; source "$ROOT/scripts/env.sh"; python -c 'import rclpy, smart_msgs.msg, smart_msgs.srv') ||
  fail "after the build, 'import rclpy, smart_msgs.msg' does not work"
trap - EXIT
echo "SMART is set up. Run: source scripts/env.sh"
