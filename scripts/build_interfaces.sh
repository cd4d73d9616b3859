#!/usr/bin/env bash
# Build apc_rl's interfaces (msg/*.msg) with the rosidl generators and ament_cmake that the
# project's venv holds from PyPI (bridge[ros]), and install them into the venv itself, so that
# rclpy there imports apc_rl.msg with no sourcing. Used by `make ros`; idempotent.
#
#   scripts/build_interfaces.sh VENV
#
# Two quirks of the PyPI wheels are handled here (docs/ROS.md):
# - their CMake exports name the wheel builder's Python (/opt/python/cp311-cp311/...): the paths
#   are rewritten to this venv's Python include dir and numpy's;
# - the venv is the ROS prefix (AMENT_PREFIX_PATH, CMAKE_PREFIX_PATH), and the generated
#   libraries go to VENV/lib, where the wheels' bootstrapper puts LD_LIBRARY_PATH.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$(cd "${1:?usage: scripts/build_interfaces.sh VENV}" && pwd)
py=$venv/bin/python
inc=$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
npinc=$("$py" -c 'import numpy; print(numpy.get_include())')
# (none left on a second run: grep then finds nothing, which is not an error)
{ grep -rlF /opt/python/cp311-cp311 "$venv/share" --include='*.cmake' 2>/dev/null || true; } | while read -r f; do
  sed -i -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$npinc#g" \
         -e "s#/opt/python/cp311-cp311/include/python3.11#$inc#g" "$f"
done
build=$venv/ros-build/apc_rl
mkdir -p "$build"
export PATH=$venv/bin:$PATH AMENT_PREFIX_PATH=$venv
cmake -S "$root" -B "$build" -DAPC_RL_BUILD_NODE=OFF -DBUILD_TESTING=OFF \
  -DCMAKE_PREFIX_PATH="$venv" -DPython3_EXECUTABLE="$py" -DCMAKE_INSTALL_PREFIX="$venv" \
  -DCMAKE_INSTALL_RPATH="$venv/lib" >"$build/configure.log" 2>&1 \
  || { cat "$build/configure.log" >&2; exit 1; }
cmake --build "$build" -j2 >"$build/build.log" 2>&1 || { tail -40 "$build/build.log" >&2; exit 1; }
cmake --install "$build" >"$build/install.log" 2>&1 || { cat "$build/install.log" >&2; exit 1; }
echo "apc_rl interfaces installed into $venv"
