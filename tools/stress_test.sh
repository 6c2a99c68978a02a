#!/usr/bin/env bash
# The suite under load: N x `make test` on a clean clone of HEAD while two busy loops hold
# both cores (issue 6's "done when": 5 passes in a row). Stops at the first failure.
#
#   tools/stress_test.sh [RUNS]        (default 5; the clone is .stress/, git-ignored)
#
# Each run's log is .stress/run<K>.log; the summary line of each is printed.
set -u
runs="${1:-5}"
repo="$(cd "$(dirname "$0")/.." && pwd)"
clone="$repo/.stress"
rm -rf "$clone"
git clone -q "$repo" "$clone" || exit 1
cd "$clone" || exit 1
# the ROS 2 tools live next to the repository (../shared/ros2-tools), not next to the clone
if [ -z "${AMSCR_ROS2_TOOLS:-}" ] && [ -d "$repo/../shared/ros2-tools" ]; then
  export AMSCR_ROS2_TOOLS="$repo/../shared/ros2-tools"
fi
make setup > setup.log 2>&1 || { echo "make setup failed: see $clone/setup.log"; exit 1; }
busy=()
for _ in 1 2; do (while :; do :; done) & busy+=($!); done
trap 'kill "${busy[@]}" 2>/dev/null' EXIT
for k in $(seq 1 "$runs"); do
  start=$(date +%s)
  make test > "run$k.log" 2>&1
  rc=$?
  echo "run $k: exit $rc after $(( $(date +%s) - start )) s: $(grep -E '(passed|failed)' "run$k.log" | tail -1)"
  if [ "$rc" -ne 0 ]; then exit "$rc"; fi
done
echo "all $runs runs passed"
