#!/usr/bin/env bash
# One-step setup: .venv/ with all dependencies and the carefulness_msgs interfaces, then the demo.
#   launch_scripts/setup.sh             set up, then run the synthetic demo (the README's main job)
#   launch_scripts/setup.sh --no-demo   set up only (used by the test command)
# Idempotent: each step records a fingerprint of its inputs and is skipped when nothing changed.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
venv="$repo/.venv"
stamps="$venv/.carefulness-stamps"
run_demo=1
demo_args=()
for arg in "$@"; do
  case "$arg" in
    --no-demo) run_demo=0 ;;
    *) demo_args+=("$arg") ;;
  esac
done

say() { printf '[setup] %s\n' "$*"; }

fingerprint() { cat "$@" 2>/dev/null | sha256sum | cut -c1-32; }

pick_python() {
  for candidate in "${PYTHON:-}" python3.11 python3.12 python3.10 python3; do
    [ -n "$candidate" ] || continue
    if command -v "$candidate" >/dev/null 2>&1 &&
       "$candidate" -c 'import sys; raise SystemExit(not ((3, 10) <= sys.version_info[:2] <= (3, 12)))'; then
      echo "$candidate"; return 0
    fi
  done
  echo "setup: no Python 3.10-3.12 found (ROS 2 Jazzy wheels exist for those); install one or set PYTHON=." >&2
  return 1
}

if [ ! -x "$venv/bin/python" ]; then
  py=$(pick_python)
  say "creating $venv with $($py --version)"
  "$py" -m venv "$venv"
fi
mkdir -p "$stamps"
pip_log="$stamps/pip.log"
pip() {  # quiet unless it fails; the full log stays in $pip_log
  if ! "$venv/bin/python" -m pip --disable-pip-version-check -q "$@" >>"$pip_log" 2>&1; then
    tail -30 "$pip_log" >&2
    echo "setup: 'pip $*' failed (full log: $pip_log)" >&2
    return 1
  fi
}

deps_fp=$(fingerprint pyproject.toml launch_scripts/setup.sh)
if [ "$(cat "$stamps/deps" 2>/dev/null)" != "$deps_fp" ]; then
  say "installing dependencies (first time about 1-2 minutes)"
  : >"$pip_log"
  pip install --upgrade pip setuptools wheel
  # The CPU build of torch first: a bare 'torch' requirement would pull a multi-GB CUDA build.
  pip install "torch==2.13.0" || pip install "torch==2.13.0" --index-url https://download.pytorch.org/whl/cpu
  command -v cmake >/dev/null 2>&1 || pip install cmake
  pip install -e ".[dev,interfaces]"
  echo "$deps_fp" >"$stamps/deps"
  rm -f "$stamps/interfaces"
fi

msgs_fp=$(fingerprint msg_schemas/package.xml msg_schemas/CMakeLists.txt msg_schemas/msg/*.msg launch_scripts/build_interfaces.sh)
if [ "$(cat "$stamps/interfaces" 2>/dev/null)" != "$msgs_fp" ] ||
   ! "$venv/bin/python" -c 'import carefulness_msgs.msg' >/dev/null 2>&1; then
  say "building carefulness_msgs from msg_schemas/ (about 20 s)"
  bash launch_scripts/build_interfaces.sh "$venv"
  "$venv/bin/python" -c 'from carefulness_msgs.msg import CarefulnessLabel, MotionSegment, MovementAnnotation, TangentialVelocity' ||
    { echo "setup: carefulness_msgs was built but does not import; see .build/carefulness_msgs/*.log" >&2; exit 1; }
  echo "$msgs_fp" >"$stamps/interfaces"
fi
say "ready: $venv (activate with 'source .venv/bin/activate')"

if [ "$run_demo" = 1 ]; then
  # Private, local-only DDS traffic unless the user chose otherwise.
  export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 100 + $$ % 100 ))}"
  export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
  say "running the synthetic demo through the node graph (ROS_DOMAIN_ID=$ROS_DOMAIN_ID)"
  exec "$venv/bin/carefulness" demo "${demo_args[@]:---duration=60}"
fi
