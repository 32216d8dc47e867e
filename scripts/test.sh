#!/usr/bin/env bash
# Runs the whole test suite (after set-up). Extra arguments go to one plain pytest run.
#
# Without arguments the suite runs in two parts, on this project's 2 cores: first every test
# not marked `serial` on two pytest-xdist workers (each on a ROS domain of its own,
# test/conftest.py), then the `serial` ones alone: those measure rates or count every frame of
# a graph, and a neighbour's load would be a failure of theirs, not of the code.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# Keep DDS traffic of the tests on this machine and away from other ROS graphs.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 100 ))}
if [ $# -gt 0 ]; then
  exec .venv/bin/python -m pytest "$@"
fi
workers=${MOCAP_TEST_WORKERS:-2}
status=0
echo "== tests on $workers workers (all but the serial ones)"
.venv/bin/python -m pytest -n "$workers" --dist loadfile -m 'not serial' || status=$?
echo "== serial tests, alone"
.venv/bin/python -m pytest -m serial || status=$(( status ? status : $? ))
exit "$status"
