#!/usr/bin/env bash
# The whole native core under AddressSanitizer and UBSan, driven by random scenes (issue 22).
#
#   bash tools/sanitize_core.sh            # from the repository root, with the venv active
#
# 1. Configures CMake directly (not through pip) into build/sanitize with
#    CBF_OMPL_SANITIZE=ON: every core source (steering, QP, culling, tree,
#    planner loop, bindings) compiled with -fsanitize=address,undefined
#    -fno-sanitize-recover=undefined -fno-omit-frame-pointer -O1 -g.
#    nanobind's CMake files come from `python -m nanobind --cmake_dir`
#    (nanobind is a build-time dependency only, so the pinned version is
#    installed into the active venv if it is missing).
# 2. Runs tests/native/core_driver.py with that _core loaded in place of the
#    venv's (the driver puts it into sys.modules before cbf_ompl is imported,
#    so the editable install is not touched), libasan preloaded into the
#    Python process, leaks not reported (CPython keeps objects alive at exit
#    by design) and every UBSan report fatal.
#
# Exits non-zero on a build failure, a sanitizer report or a failed check.
# Environment: SANITIZE_SCENES (random scenes per robot, default 4),
# SANITIZE_ITERATIONS (per planner run, default 200), SANITIZE_JOBS (compile jobs, default 2).
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
root=$(pwd)
build="$root/build/sanitize"
python=$(command -v python)

if ! "$python" -m nanobind --cmake_dir >/dev/null 2>&1; then
  "$python" -m pip install --quiet 'nanobind==3.1.0'
fi
nanobind_dir=$("$python" -m nanobind --cmake_dir)
generator=()
if command -v ninja >/dev/null 2>&1; then generator=(-G Ninja); fi

start=$(date +%s)
cmake -S "$root" -B "$build" "${generator[@]}" \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCBF_OMPL_SANITIZE=ON \
  -DSKBUILD_PROJECT_NAME=cbf_ompl -DSKBUILD_PROJECT_VERSION=0.1.0 -DSKBUILD=ON \
  -DPython_EXECUTABLE="$python" \
  -Dnanobind_DIR="$nanobind_dir" >"$build.configure.log" 2>&1 || { cat "$build.configure.log"; exit 1; }
cmake --build "$build" --target _core -j "${SANITIZE_JOBS:-2}"
core=$(find "$build" -maxdepth 1 -name '_core*.so' | head -n 1)
[ -n "$core" ] || { echo "sanitize_core: no _core*.so in $build" >&2; exit 1; }
echo "sanitize_core: built $core in $(( $(date +%s) - start )) s"

libasan=$(gcc -print-file-name=libasan.so)
[ -e "$libasan" ] || { echo "sanitize_core: libasan not found ($libasan)" >&2; exit 1; }
export LD_PRELOAD="$libasan"
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:halt_on_error=1
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
start=$(date +%s)
"$python" "$root/tests/native/core_driver.py" --core "$core" \
  --scenes "${SANITIZE_SCENES:-4}" --iterations "${SANITIZE_ITERATIONS:-200}"
echo "sanitize_core: driver ran in $(( $(date +%s) - start )) s"
