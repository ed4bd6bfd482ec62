#!/usr/bin/env bash
# Renders one frame of a motion .glb with Blender's own renderer (Cycles, CPU, headless):
#   scripts/render-blender.sh MOTION.glb OUT.png [--time SECONDS] [--size WxH] [--samples S]
# Needs Debian's blender (apt-get install blender; scripts/install-deps.sh --tests installs it).
set -euo pipefail
if [ "$#" -lt 2 ]; then
  echo "usage: $0 MOTION.glb OUT.png [--time SECONDS] [--size WxH] [--samples S]" >&2
  exit 2
fi
command -v blender > /dev/null || { echo "$0: blender not found (apt-get install blender)" >&2; exit 1; }
here=$(cd "$(dirname "$0")" && pwd)
glb=$(realpath "$1") out=$(realpath -m "$2")
shift 2
[ -f "$glb" ] || { echo "$0: $glb: no such file" >&2; exit 1; }
log=$(mktemp)
trap 'rm -f "$log"' EXIT
if ! blender -b --factory-startup --python-exit-code 1 --python "$here/blender/render_frame.py" -- "$glb" "$out" "$@" > "$log" 2>&1; then
  tail -20 "$log" >&2
  echo "$0: blender failed on $glb" >&2
  exit 1
fi
echo "wrote $out"
