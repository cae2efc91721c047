#!/usr/bin/env bash
# Set up (if needed) and run the main job headless: the whole node graph in simulation on the
# shipped default model, one episode from an instruction on /task_instruction to the end.
# The executor plans with the table as its only obstacle, as `gravmad-sim eval` does (the policy's
# keyposes grasp and push objects); -p executor:scene_source:=pointcloud plans around the camera's
# point cloud instead.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
cd "$root"
exec .venv/bin/gravmad-bringup --graph sim --checkpoint models/gravmad_base12 \
    --task meat_off_grill --variation 0 --seed 0 -p executor:scene_source:=none --gif runs/demo/front.gif "$@"
