#!/usr/bin/env bash
# Sets up the project in .venv inside the repository: pinned dependencies (torch first,
# alone), then the three packages in editable mode. Seconds when nothing changed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
python="${PYTHON:-python3}"

inputs=(requirements/torch.txt requirements/base.txt gravmad_core/pyproject.toml
        sim_bridge/setup.py gravmad_nodes/setup.py scripts/setup.sh)
stamp_value="$(cd "$root" && cat "${inputs[@]}" | sha256sum | cut -d' ' -f1)"
stamp_file="$venv/.gravmad-setup-stamp"

if [[ -f "$stamp_file" && "$(cat "$stamp_file")" == "$stamp_value" ]]; then
  exit 0
fi

echo "[setup] creating the environment in $venv (first run: about two minutes)" >&2
[[ -x "$venv/bin/python" ]] || "$python" -m venv "$venv"
pip=("$venv/bin/python" -m pip install --quiet --disable-pip-version-check)
"${pip[@]}" -r "$root/requirements/torch.txt"
"${pip[@]}" -r "$root/requirements/base.txt"
"${pip[@]}" --no-deps --no-build-isolation -e "$root/gravmad_core" -e "$root/sim_bridge" -e "$root/gravmad_nodes"
echo "$stamp_value" > "$stamp_file.tmp" && mv "$stamp_file.tmp" "$stamp_file"
echo "[setup] done" >&2
