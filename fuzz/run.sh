#!/bin/sh
# SPDX-License-Identifier: GPL-3.0-or-later
# Runs every fuzz target for SECONDS (default 300), two at a time, on the committed seeds
# (fuzz/corpus) plus the corpus grown by earlier runs on this machine (fuzz/work, not committed:
# it reaches megabytes); inputs that add coverage are merged into fuzz/work, and any crash is
# left in fuzz/artifacts. Usage: fuzz/run.sh BUILD_DIR [SECONDS]
set -eu
build=$1
seconds=${2:-300}
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$here/artifacts" "$here/work"
run() {
  target=$1
  work=$(mktemp -d)
  mkdir -p "$here/work/$target"
  cp "$here/corpus/$target/"* "$work/"
  cp "$here/work/$target/"* "$work/" 2>/dev/null || true
  "$build/fuzz/fuzz_$target" -max_total_time="$seconds" -max_len=65536 -rss_limit_mb=4096 \
    -artifact_prefix="$here/artifacts/$target-" -print_final_stats=1 "$work" \
    > "$here/artifacts/$target.log" 2>&1 || echo "fuzz_$target FOUND A FAILURE (see fuzz/artifacts)"
  # Keep only the inputs that add coverage.
  "$build/fuzz/fuzz_$target" -merge=1 "$here/work/$target" "$work" > /dev/null 2>&1 || true
  rm -rf "$work"
  grep -E "stat::number_of_executed_units|stat::peak_rss_mb" "$here/artifacts/$target.log" |
    sed "s/^/fuzz_$target: /"
}
for pair in "las ply" "pcd text" "intrinsics image"; do
  set -- $pair
  run "$1" &
  run "$2" &
  wait
done
