#!/usr/bin/env bash
# Builds msg_schemas/ (the carefulness_msgs interface package) with rosidl through CMake into a venv.
# Usage: build_interfaces.sh VENV_DIR
set -euo pipefail
venv=$(cd "$1" && pwd)
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
src="$repo/msg_schemas"
build="$repo/.build/carefulness_msgs"
py="$venv/bin/python"

cmake_bin=$(command -v cmake || true)
[ -x "$venv/bin/cmake" ] && cmake_bin="$venv/bin/cmake"
if [ -z "$cmake_bin" ]; then
  echo "build_interfaces: cmake not found; install it with '$venv/bin/pip install cmake'." >&2
  exit 1
fi

export CMAKE_PREFIX_PATH="$venv"
export AMENT_PREFIX_PATH="$venv"
mkdir -p "$build"
log="$build/configure.log"
if ! "$cmake_bin" -S "$src" -B "$build" \
    -DCMAKE_INSTALL_PREFIX="$venv" \
    -DCMAKE_BUILD_TYPE=Release \
    -DBUILD_TESTING=OFF \
    -DPython3_EXECUTABLE="$py" \
    -DPython3_FIND_VIRTUALENV=ONLY >"$log" 2>&1; then
  cat "$log" >&2
  echo "build_interfaces: CMake configure of msg_schemas failed (log above, also in $log)." >&2
  exit 1
fi
"$cmake_bin" --build "$build" -j "$(nproc)" >"$build/build.log" 2>&1 || {
  tail -40 "$build/build.log" >&2
  echo "build_interfaces: compiling the carefulness_msgs interfaces failed (log in $build/build.log)." >&2
  exit 1
}
"$cmake_bin" --install "$build" >"$build/install.log" 2>&1 || {
  tail -20 "$build/install.log" >&2
  echo "build_interfaces: installing carefulness_msgs into $venv failed." >&2
  exit 1
}
