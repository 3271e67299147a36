#!/usr/bin/env bash
# Build the ROS 2 interface package randvib_interfaces (msg_defs/) with rosidl and install
# it into a Python venv that already holds requirements/ros.txt and requirements/ros-build.txt.
#
#   scripts/build_interfaces.sh [--force] VENV_DIR
#
# Afterwards `from randvib_interfaces.srv import EvaluateComponent` works in that venv with no
# extra environment variables, and the .msg/.srv/.action texts are under
# VENV_DIR/share/randvib_interfaces (found by ament_index_python with AMENT_PREFIX_PATH=VENV_DIR).
#
# Idempotent: a stamp in VENV_DIR/share/randvib_interfaces holds a hash of msg_defs/ (README
# aside), this script and the installed ros-* wheels; when it matches, nothing is done.
# Build folder: build/randvib_interfaces under the project root (override with
# RANDVIB_INTERFACES_BUILD_DIR). Environment: JOBS (parallel jobs, default nproc).
set -euo pipefail

die() {
    printf 'build_interfaces: error: %s\n' "$*" >&2
    exit 1
}
info() {
    printf 'build_interfaces: %s\n' "$*"
}

usage() {
    sed -n '2,14s/^# \{0,1\}//p' "$0" >&2
    exit 2
}

force=0
venv_arg=''
for arg in "$@"; do
    case "$arg" in
        --force) force=1 ;;
        -h | --help) usage ;;
        -*) die "unknown option '$arg' (usage: $0 [--force] VENV_DIR)" ;;
        *)
            [[ -z "$venv_arg" ]] || die "only one VENV_DIR expected, got '$venv_arg' and '$arg'"
            venv_arg="$arg"
            ;;
    esac
done
[[ -n "$venv_arg" ]] || { printf 'usage: %s [--force] VENV_DIR\n' "$0" >&2; exit 2; }

[[ -d "$venv_arg" ]] || die "VENV_DIR '$venv_arg' is not a directory (create it: python3.11 -m venv $venv_arg)"
venv="$(cd "$venv_arg" && pwd -P)"
py="$venv/bin/python"
[[ -x "$py" ]] || die "no Python at '$py': VENV_DIR must be a venv (python3.11 -m venv $venv_arg)"

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
src="$root/msg_defs"
[[ -f "$src/CMakeLists.txt" && -f "$src/package.xml" ]] || die "no interface package at '$src'"
build="${RANDVIB_INTERFACES_BUILD_DIR:-$root/build/randvib_interfaces}"
pkg=randvib_interfaces
share="$venv/share/$pkg"
stamp="$share/.randvib_build_stamp"

# --- Fast path: stamp check (no Python start, no cmake) --------------------------------------
# The ros-* dist-info folder names stand for the installed wheel versions: a new rosidl or
# rclpy wheel means a rebuild.
site_dirs=("$venv"/lib/python3*/site-packages)
[[ -d "${site_dirs[0]}" ]] || die "no site-packages under '$venv/lib' (is this a venv?)"
site="${site_dirs[0]}"
src_hash="$(
    {
        cd "$src"
        find . -type f ! -name README.md ! -name '*~' -print0 | LC_ALL=C sort -z |
            xargs -0 sha256sum
        sha256sum <"$root/scripts/build_interfaces.sh"
        printf '%s\n' "$venv"
        (cd "$site" && ls -d ros_*.dist-info 2>/dev/null || true)
    } | sha256sum | cut -d' ' -f1
)"

installed_ok() {
    [[ -f "$stamp" && -f "$site/$pkg/__init__.py" && -f "$venv/share/ament_index/resource_index/packages/$pkg" ]] || return 1
    local f
    for f in "$src"/msg/*.msg "$src"/srv/*.srv "$src"/action/*.action; do
        [[ -e "$f" ]] || continue
        cmp -s "$f" "$share/${f#"$src"/}" || return 1
    done
    [[ "$(cat "$stamp")" == "$src_hash" ]]
}

if [[ "$force" == 0 ]] && installed_ok; then
    info "$pkg is up to date in $venv (stamp matches msg_defs/); nothing to do"
    exit 0
fi

# --- Checks, each with the fix ---------------------------------------------------------------
command -v cmake >/dev/null || die "cmake not found (apt-get install cmake, or pip install cmake)"
command -v c++ >/dev/null || command -v g++ >/dev/null ||
    die "no C++ compiler found (apt-get install g++)"
py_ver="$("$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])')" ||
    die "'$py' does not run"
[[ "$py_ver" == 3.11 ]] || die "the ros-* wheels are for CPython 3.11; '$py' is Python $py_ver"
for dep in ament_cmake rosidl_default_generators rosidl_core_generators ament_cmake_ros_core \
    ament_cmake_include_directories rosidl_generator_py rosidl_typesupport_c builtin_interfaces; do
    [[ -d "$venv/share/$dep" ]] ||
        die "ROS package '$dep' is missing from $venv: run $venv/bin/pip install -r $root/requirements/ros.txt -r $root/requirements/ros-build.txt"
done
"$py" -c 'import catkin_pkg, ament_package, em, lark, numpy' 2>/dev/null ||
    die "Python build modules (catkin_pkg, ament_package, empy, lark, numpy) are missing from $venv: run $venv/bin/pip install -r $root/requirements/ros-build.txt"

# --- Configure, build, install ---------------------------------------------------------------
# The ROS wheels never set AMENT_PREFIX_PATH; rosidl needs it (else "No
# 'rosidl_typesupport_c' found"). Use this venv only, whatever the caller had sourced.
export AMENT_PREFIX_PATH="$venv"
export CMAKE_PREFIX_PATH="$venv"
export PATH="$venv/bin:$PATH"
export VIRTUAL_ENV="$venv"
unset PYTHONPATH

# A build folder configured for another venv or source tree cannot be reused.
if [[ -f "$build/CMakeCache.txt" ]]; then
    cached_prefix="$(sed -n 's/^CMAKE_INSTALL_PREFIX:PATH=//p' "$build/CMakeCache.txt")"
    cached_home="$(sed -n 's/^CMAKE_HOME_DIRECTORY:INTERNAL=//p' "$build/CMakeCache.txt")"
    if [[ "$cached_prefix" != "$venv" || "$cached_home" != "$src" || "$force" == 1 ]]; then
        info "removing stale build folder $build"
        rm -rf "$build"
    fi
fi
mkdir -p "$build"

generator=()
if [[ ! -f "$build/CMakeCache.txt" ]] && command -v ninja >/dev/null; then
    generator=(-G Ninja)
fi
jobs="${JOBS:-$(nproc 2>/dev/null || echo 2)}"
log="$build/build.log"
: >"$log"

run() {
    # Run a step quietly; on failure show the end of its output.
    local what="$1"
    shift
    if ! "$@" >>"$log" 2>&1; then
        printf 'build_interfaces: error: %s failed; last lines of %s:\n' "$what" "$log" >&2
        tail -n 40 "$log" >&2
        exit 1
    fi
}

start=$SECONDS
info "configuring $pkg ($src -> $build)"
run "cmake configure" cmake "${generator[@]}" -S "$src" -B "$build" \
    -DCMAKE_BUILD_TYPE=Release \
    -DBUILD_TESTING=OFF \
    -DCMAKE_PREFIX_PATH="$venv" \
    -DCMAKE_INSTALL_PREFIX="$venv" \
    -DCMAKE_INSTALL_RPATH="$venv/lib" \
    -DPython3_EXECUTABLE="$py" \
    -DPython3_FIND_VIRTUALENV=ONLY
info "building with $jobs jobs (log: $log)"
run "build" cmake --build "$build" --parallel "$jobs"

# Remove what an earlier install left (an interface deleted from msg_defs/ must go too).
rm -f "$stamp"
rm -rf "${site:?}/$pkg" "$site/$pkg"-*.egg-info "${share:?}" "$venv/include/$pkg"
rm -f "$venv/lib/lib${pkg}__"*.so
info "installing into $venv"
run "install" cmake --install "$build"

# --- Check the result as a user would: no extra environment ----------------------------------
check='from randvib_interfaces.srv import EvaluateComponent
from randvib_interfaces.action import Sweep
from randvib_interfaces.msg import SweepResult, ModelInfo'
if ! env -u AMENT_PREFIX_PATH -u CMAKE_PREFIX_PATH -u VIRTUAL_ENV "$py" -c "$check" >>"$log" 2>&1; then
    tail -n 20 "$log" >&2
    die "installed, but 'import randvib_interfaces' fails in $venv (see above)"
fi
if ! AMENT_PREFIX_PATH="$venv" "$py" -c \
    "from ament_index_python import get_package_share_directory as g; import os, sys; sys.exit(not os.path.isfile(os.path.join(g('$pkg'), 'srv', 'EvaluateComponent.srv')))" \
    >>"$log" 2>&1; then
    die "installed, but ament_index_python cannot find share/$pkg in $venv"
fi
printf '%s\n' "$src_hash" >"$stamp"
info "$pkg built and installed into $venv in $((SECONDS - start)) s"
