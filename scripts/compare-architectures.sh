#!/usr/bin/env bash
# Measures the CVAE architectures on the same synthetic data: best validation per-vertex error (mm)
# after phase 1 (docs/model.md quotes its output). Usage: scripts/compare-architectures.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
B=./build/release/motionspace
OUT=${1:-/tmp/motionspace-arch}
mkdir -p "$OUT"
$B synth --count 600 --seed 21 --out "$OUT/raw.npz" --anchored-out "$OUT/data.npz" --anchors 25 > /dev/null
for arch in residual mlp conv; do
  echo "{\"model\": {\"architecture\": \"$arch\"}, \"epochs_phase1\": 20, \"epochs_phase2\": 0, \"spatial_vertices\": 512, \"seed\": 1}" > "$OUT/$arch.json"
  start=$(date +%s)
  $B train --data "$OUT/data.npz" --out "$OUT/run-$arch" --config "$OUT/$arch.json" 2> /dev/null | grep "phase 1:" | sed "s/^/$arch: /"
  echo "$arch: $(( $(date +%s) - start )) s"
done
