#!/usr/bin/env bash
# Prints the folder of the ROS 2 command-line and launch tools bundle (ros2-tools, with
# install.sh), or nothing when there is none. Used by the Makefile and tools/setup_env.sh.
#
#   1. $AMSCR_ROS2_TOOLS, if set: that folder ("none" turns the tools off); it must hold
#      install.sh, else this script fails with a message;
#   2. ../shared/ros2-tools next to the repository;
#   3. in a git worktree, ../shared/ros2-tools next to the main checkout.
set -euo pipefail
REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)

if [ -n "${AMSCR_ROS2_TOOLS:-}" ]; then
    if [ "$AMSCR_ROS2_TOOLS" = none ]; then exit 0; fi
    if [ ! -f "$AMSCR_ROS2_TOOLS/install.sh" ]; then
        echo "ERROR: AMSCR_ROS2_TOOLS=$AMSCR_ROS2_TOOLS has no install.sh (set it to the \
ros2-tools folder, or to 'none')" >&2
        exit 1
    fi
    (cd "$AMSCR_ROS2_TOOLS" && pwd)
    exit 0
fi
candidates=("$REPO/../shared/ros2-tools")
if common=$(git -C "$REPO" rev-parse --path-format=absolute --git-common-dir 2>/dev/null); then
    candidates+=("$(dirname "$common")/../shared/ros2-tools")
fi
for dir in "${candidates[@]}"; do
    if [ -f "$dir/install.sh" ]; then
        (cd "$dir" && pwd)
        exit 0
    fi
done
