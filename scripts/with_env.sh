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
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 100) + 100 ))}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$(mktemp -d -t lstm-planner-roslog.XXXXXX)}"
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$root/test/fastdds_profile.xml}"
export PYTHONUNBUFFERED=1
exec "$@"
