#!/usr/bin/env bash
# Ours against plain PyTorch (bench/reference/pytorch_reference.py, Debian's python3-torch) on the
# same workloads, sizes and body model, one after the other on the same machine. Needs a built
# tree (./scripts/build.sh). Prints `NAME: ours X ms, pytorch Y ms, ratio R` per workload.
#   THREADS=N (default: all cores) for both; ITERATIONS=K for the Python medians; ROUNDS=R
#   alternating rounds of both (default 3), the median of each side compared.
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
# This VM's speed drifts by tens of percent over minutes: both sides run ROUNDS times (default 3),
# alternating, and each side's median is compared.
rounds=${ROUNDS:-3}
for r in $(seq 1 "$rounds"); do
  OMP_NUM_THREADS=$threads "$bench" --benchmark_filter='BM_TrainStep/phase:1/spatial_vertices:0|BM_TrainStep/phase:2/spatial_vertices:0|BM_BodyForwardBackward/100' \
    --benchmark_min_time=2 --benchmark_format=json > "$work/ours_$r.json" 2> /dev/null
  OMP_NUM_THREADS=$threads /usr/bin/python3 bench/reference/pytorch_reference.py --body "$work/model.npz" --threads "$threads" \
    --iterations "${ITERATIONS:-5}" > "$work/pytorch_$r.txt"
done
/usr/bin/python3 - "$work" "$rounds" "$threads" <<'PY'
import json, statistics, sys
work, rounds = sys.argv[1], int(sys.argv[2])
names = {"phase1_step": "BM_TrainStep/phase:1/spatial_vertices:0/real_time",
         "phase2_step": "BM_TrainStep/phase:2/spatial_vertices:0/real_time",
         "body_forward_backward": "BM_BodyForwardBackward/100/real_time"}
ours, py = {n: [] for n in names}, {n: [] for n in names}
for r in range(1, rounds + 1):
    times = {b["name"]: b["real_time"] for b in json.load(open(f"{work}/ours_{r}.json"))["benchmarks"]}
    for n, bench in names.items():
        ours[n].append(times[bench])
    for line in open(f"{work}/pytorch_{r}.txt"):
        n, t = line.split()
        py[n].append(float(t))
print(f"# {sys.argv[3]} thread(s); milliseconds per iteration, median of {rounds} alternating rounds")
for n in names:
    o, p = statistics.median(ours[n]), statistics.median(py[n])
    print(f"{n}: ours {o:.1f} ms, pytorch {p:.1f} ms, ratio {p / o:.2f}"
          f"  (rounds: ours {', '.join(f'{x:.1f}' for x in ours[n])}; pytorch {', '.join(f'{x:.1f}' for x in py[n])})")
PY
