#!/usr/bin/env bash
# Runs the whole test suite (after set-up). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# Keep DDS traffic of the tests on this machine and away from other ROS graphs.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 100 ))}
exec .venv/bin/python -m pytest "$@"
