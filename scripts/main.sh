#!/usr/bin/env bash
# Set up (if needed) and run the main job headless: the whole node graph in simulation on the
# shipped default model, one episode from an instruction on /task_instruction to the end.
# The executor plans around the simulator's ground truth, as `gravmad-sim eval` does;
# -p executor:scene_source:=pointcloud plans around the camera's point cloud instead.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
cd "$root"
exec .venv/bin/gravmad-bringup --graph sim --checkpoint models/gravmad_base12 \
    --task meat_off_grill --variation 0 --seed 0 -p executor:scene_source:=ground_truth --gif runs/demo/front.gif "$@"
