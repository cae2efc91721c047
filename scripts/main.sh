#!/usr/bin/env bash
# Set up (if needed) and run the main job headless. Until the node graph lands, the main
# job records one expert demo in simulation and saves a GIF of its front camera.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
cd "$root"
exec .venv/bin/gravmad-sim demo --task push_buttons --variation 20 --seed 0 --gif runs/demo/front.gif "$@"
