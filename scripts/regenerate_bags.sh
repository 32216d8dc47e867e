#!/usr/bin/env bash
# Regenerate the committed regression bags and their golden references (bags/README.md).
#   scripts/regenerate_bags.sh            # all bags
#   scripts/regenerate_bags.sh slow_wave  # some of them
# Each bag: mocap_synth renders it (compact: no noise, flat textures, small), the real graph
# replays it at 10 fps (mocap_ros.tools.demo: mocap_graph --source bag --record), and the
# recorded outputs and mocap_eval figures are written to bags/golden/<name>.json.
# Needs ROS_DOMAIN_ID set to a domain nobody else uses on this machine.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

# name: mocap_synth options (frames x fps = seconds of motion)
declare -A SYNTH=(
  [slow_wave]='--gesture slow_wave --fps 15 --frames 150'            # Fig. 7: hands far, slow
  [both_arms_up]='--gesture both_arms_up --fps 15 --frames 90'       # Fig. 7: one period
  [fast_large]='--gesture fast_large --fps 30 --frames 120'          # Fig. 8: two periods
  [hands_near_body]='--gesture hands_near_body --fps 30 --frames 90' # Fig. 8: one period
)
names=("$@")
[ ${#names[@]} -eq 0 ] && names=(slow_wave both_arms_up fast_large hands_near_body)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p bags/golden
for name in "${names[@]}"; do
  opts=${SYNTH[$name]:?unknown bag $name}
  rm -rf "bags/$name"
  # shellcheck disable=SC2086
  "$PY" -m mocap_ros.tools.synth $opts --compact --quiet -o "bags/$name"
  "$PY" -m mocap_ros.tools.demo "$tmp/$name" --bag "bags/$name" --no-figures \
    --golden "bags/golden/$name.json"
done
du -sh bags
