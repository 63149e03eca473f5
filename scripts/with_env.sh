#!/usr/bin/env bash
# Run a command inside the project's environment: the venv, the venv as the ROS prefix, the
# colcon install tree, and ROS traffic isolated to this machine (localhost discovery, a
# per-run domain id and log directory). Usage: scripts/with_env.sh CMD [ARGS...]
set -eo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
. "$root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$VIRTUAL_ENV"
if [ -f "$root/install/setup.bash" ]; then
  set +u
  # shellcheck disable=SC1091
  . "$root/install/setup.bash"
  export PATH="$root/install/lstm_planner_core/lib/lstm_planner_core:$root/install/lstm_planner_ros/lib/lstm_planner_ros:$PATH"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  # A domain id of this command's own, in 1..101 (DDS's safe range; 0 is ROS's default, where
  # a user's nodes live): the first, from a pid-derived offset, whose lock file nobody holds.
  # The lock (the same files as test/ros_domains.py) is held on a descriptor the command
  # inherits, so it lasts exactly as long as the command. Without flock(1) or a writable lock
  # directory, the offset itself is used.
  lock_dir=/tmp/lstm_planner_ros_domains
  ROS_DOMAIN_ID=$(( $$ % 101 + 1 ))
  [ -d "$lock_dir" ] || mkdir -m 1777 "$lock_dir" 2>/dev/null || true
  if command -v flock >/dev/null && [ -d "$lock_dir" ]; then
    for k in $(seq 0 100); do
      id=$(( ($$ + k) % 101 + 1 ))
      lock="$lock_dir/$id.lock"
      { [ -e "$lock" ] || : >"$lock"; } 2>/dev/null || continue
      # Read-only is enough for a lock, and opens a file another user created.
      exec {domain_lock_fd}<"$lock" || continue
      if flock -n "$domain_lock_fd"; then ROS_DOMAIN_ID=$id; break; fi
      exec {domain_lock_fd}<&-
    done
  fi
  export ROS_DOMAIN_ID
fi
export ROS_LOG_DIR="${ROS_LOG_DIR:-$(mktemp -d -t lstm-planner-roslog.XXXXXX)}"
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$root/test/fastdds_profile.xml}"
export PYTHONUNBUFFERED=1
exec "$@"
