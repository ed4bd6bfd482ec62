#!/usr/bin/env bash
# Ours against plain PyTorch (bench/reference/pytorch_reference.py, Debian's python3-torch) on the
# same workloads, sizes and body model, one after the other on the same machine. Needs a built
# tree (./scripts/build.sh). Prints `NAME: ours X ms, pytorch Y ms, ratio R` per workload.
#   THREADS=N (default: all cores) for both; ITERATIONS=K for the Python medians.
set -euo pipefail
cd "$(dirname "$0")/.."
bench=build/release/bench/motionspace_bench
cli=build/release/motionspace
[ -x "$bench" ] && [ -x "$cli" ] || { echo "bench-vs-pytorch: build first (./scripts/build.sh)" >&2; exit 1; }
/usr/bin/python3 -c 'import torch' 2>/dev/null || { echo "bench-vs-pytorch: needs Debian's python3-torch (apt-get install python3-torch)" >&2; exit 1; }
threads=${THREADS:-$(nproc)}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$cli" body save --body procedural --out "$work/model.npz" > /dev/null
# Both sides on OpenBLAS's OpenMP build where installed (the executables load it by RPATH; Python
# gets it through LD_LIBRARY_PATH), so the ratio measures the code, not the BLAS threading.
blas_dir=/usr/lib/$(gcc -print-multiarch)/openblas-openmp
[ -d "$blas_dir" ] && export LD_LIBRARY_PATH="$blas_dir${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
OMP_NUM_THREADS=$threads "$bench" --benchmark_filter='BM_TrainStep/phase:1/spatial_vertices:0|BM_TrainStep/phase:2/spatial_vertices:0|BM_BodyForwardBackward/100' \
  --benchmark_min_time=2 --benchmark_format=json > "$work/ours.json" 2> /dev/null
OMP_NUM_THREADS=$threads /usr/bin/python3 bench/reference/pytorch_reference.py --body "$work/model.npz" --threads "$threads" \
  --iterations "${ITERATIONS:-5}" > "$work/pytorch.txt"
/usr/bin/python3 - "$work/ours.json" "$work/pytorch.txt" "$threads" <<'PY'
import json, sys
ours = {b["name"]: b["real_time"] for b in json.load(open(sys.argv[1]))["benchmarks"]}
names = {"phase1_step": "BM_TrainStep/phase:1/spatial_vertices:0/real_time",
         "phase2_step": "BM_TrainStep/phase:2/spatial_vertices:0/real_time",
         "body_forward_backward": "BM_BodyForwardBackward/100/real_time"}
print(f"# {sys.argv[3]} thread(s); milliseconds per iteration")
for line in open(sys.argv[2]):
    name, py = line.split()
    o = ours[names[name]]
    print(f"{name}: ours {o:.1f} ms, pytorch {float(py):.1f} ms, ratio {float(py) / o:.2f}")
PY
