#!/usr/bin/env bash
# Creates .venv/ at the repository root and installs mocap_ros with everything it needs
# (ROS 2 Jazzy rclpy + common_interfaces from PyPI wheels, OpenCV 4, FCL, rosbags, test tools).
# Idempotent: a venv whose install stamp matches setup.py is left as it is.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3.11}
if ! command -v "$PYTHON" >/dev/null 2>&1; then
  echo "error: $PYTHON not found; install Python 3.11 (e.g. apt-get install python3.11 python3.11-venv)" >&2
  exit 1
fi
stamp=.venv/.mocap_ros-installed
want=$(cat setup.py scripts/setup.sh | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x .venv/bin/python ]; then
  exit 0
fi
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e '.[ros,test,bench]'
echo "$want" > "$stamp"
echo "mocap_ros installed in .venv/"
