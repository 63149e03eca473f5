#!/usr/bin/env bash
# Prints the figures of the adversarial suite (hostile builder goals, concurrent plan_path
# callers, goal bursts, node memory, huge maps, malformed CLI inputs, SIGKILL of builds,
# fuzzing): runs those tests, slow ones included, and keeps their FIGURE lines.
#   scripts/adversarial_figures.sh            # everything (~10 min on 2 cores)
#   scripts/adversarial_figures.sh -k planner # a subset (pytest -k expression)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
log="$(mktemp -t adversarial-figures.XXXXXX)"
status=0
scripts/with_env.sh python -m pytest -q -s -m "slow or not slow" "$@" \
  test/test_ros_dataset_builder.py::test_hostile_goals_touch_nothing_outside_the_data_root \
  test/test_adversarial_planner.py test/test_adversarial_builds.py test/test_fuzz.py \
  >"$log" 2>&1 || status=$?
grep "^FIGURE\|FIGURE " "$log" | sed 's/^.*FIGURE /FIGURE /'
tail -1 "$log"
echo "(full log: $log)"
exit "$status"
