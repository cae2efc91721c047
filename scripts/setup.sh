#!/usr/bin/env bash
# Sets up the project in .venv inside the repository: pinned dependencies (torch first,
# alone), the custom ROS interfaces built from the wheels into the venv prefix, then the
# three packages in editable mode. Seconds when nothing changed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
python="${PYTHON:-python3}"
interfaces="ros_ws/src/gravmad_interfaces"

inputs=(requirements/torch.txt requirements/base.txt gravmad_core/pyproject.toml
        sim_bridge/setup.py gravmad_nodes/setup.py scripts/setup.sh)
stamp_value="$(cd "$root" && { cat "${inputs[@]}"; find "$interfaces" -type f | LC_ALL=C sort | xargs cat; } \
               | sha256sum | cut -d' ' -f1)"
stamp_file="$venv/.gravmad-setup-stamp"

if [[ -f "$stamp_file" && "$(cat "$stamp_file")" == "$stamp_value" ]]; then
  exit 0
fi

echo "[setup] creating the environment in $venv (first run: about three minutes)" >&2
[[ -x "$venv/bin/python" ]] || "$python" -m venv "$venv"
pip=("$venv/bin/python" -m pip install --quiet --disable-pip-version-check)
"${pip[@]}" -r "$root/requirements/torch.txt"
"${pip[@]}" -r "$root/requirements/base.txt"

# The wheels' CMake exports name the include dirs of the machine that built them
# (/opt/python/cpXY-cpXY/...): point them at this venv's Python and numpy headers, else
# configuring an interface package fails. Idempotent; redone after every install.
py_include="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_path("include"))')"
np_include="$("$venv/bin/python" -c 'import numpy; print(numpy.get_include())')"
{ grep -rlZ --include='*.cmake' '/opt/python/cp' "$venv/share" || true; } | xargs -0 -r sed -i -E \
  -e "s#/opt/python/cp[0-9]+-cp[0-9]+/include/python3\.[0-9]+#$py_include#g" \
  -e "s#/opt/python/cp[0-9]+-cp[0-9]+/lib/python3\.[0-9]+/site-packages/numpy/_core/include#$np_include#g"

# gravmad_interfaces with plain cmake into the venv prefix: it imports with no sourcing.
echo "[setup] building $interfaces (about a minute)" >&2
build="$venv/.gravmad-build/gravmad_interfaces"
mkdir -p "$build"
ros_env=(env "PATH=$venv/bin:$PATH" "AMENT_PREFIX_PATH=$venv" "CMAKE_PREFIX_PATH=$venv")
"${ros_env[@]}" cmake -S "$root/$interfaces" -B "$build" -DCMAKE_INSTALL_PREFIX="$venv" \
  -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF > "$build.log" 2>&1 \
  && "${ros_env[@]}" cmake --build "$build" -j "$(nproc)" >> "$build.log" 2>&1 \
  && "${ros_env[@]}" cmake --install "$build" >> "$build.log" 2>&1 \
  || { tail -n 30 "$build.log" >&2; echo "[setup] interface build failed; log: $build.log" >&2; exit 1; }

"${pip[@]}" --no-deps --no-build-isolation -e "$root/gravmad_core" -e "$root/sim_bridge" -e "$root/gravmad_nodes"
echo "$stamp_value" > "$stamp_file.tmp" && mv "$stamp_file.tmp" "$stamp_file"
echo "[setup] done" >&2
