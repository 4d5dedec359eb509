#!/bin/sh
# SPDX-License-Identifier: GPL-3.0-or-later
# Runs the three test layers (C++ through CTest, pytest, pytest inside Blender) one after the
# other, all of them even when one fails, and exits non-zero if any failed.
set -u
build_dir=${1:-build}
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root" || exit 1

failed=""
run_layer() {
  name=$1
  shift
  echo "==== $name: $*"
  if "$@"; then
    echo "==== $name: passed"
  else
    echo "==== $name: FAILED"
    failed="$failed $name"
  fi
}

run_layer native ctest --test-dir "$build_dir" --output-on-failure -j "$(nproc)"
run_layer python /usr/bin/python3 -m pytest tests/python
run_layer blender blender -b --factory-startup --python-exit-code 1 --python tests/blender/run.py

if [ -n "$failed" ]; then
  echo "==== failed layers:$failed"
  exit 1
fi
echo "==== all test layers passed"
