#!/usr/bin/env bash
# Build and install every interface package of this folder (one folder each, with its
# package.xml, CMakeLists.txt and pyproject.toml) into the Python environment of $1
# (default: the python3 on PATH), from the registry's ROS 2 wheels and this machine's C/C++
# compiler and CMake. Called by `make venv`; safe to run again (pip replaces the package).
set -euo pipefail
python="${1:-python3}"
here="$(cd "$(dirname "$0")" && pwd)"

missing=()
for tool in cc c++ cmake make; do
  command -v "$tool" >/dev/null 2>&1 || missing+=("$tool")
done
if ((${#missing[@]})); then
  echo "interfaces: cannot build the ROS 2 message packages (tf2_msgs, for /tf): missing ${missing[*]}." >&2
  echo "  They need a C and C++ compiler, make and CMake >= 3.20, e.g. on Debian/Ubuntu:" >&2
  echo "  apt-get install build-essential cmake" >&2
  exit 1
fi
cmake_version="$(cmake --version | head -n1 | awk '{print $3}')"
if ! printf '3.20\n%s\n' "$cmake_version" | sort -V -C; then
  echo "interfaces: CMake $cmake_version is too old to build the ROS 2 message packages (>= 3.20 needed)" >&2
  exit 1
fi

"$python" -m pip install --quiet -r "$here/requirements-build.txt"
for pkg in "$here"/*/package.xml; do
  dir="$(dirname "$pkg")"
  echo "interfaces: building $(basename "$dir")"
  "$python" -m pip install --quiet --no-build-isolation --no-deps "$dir"
done
