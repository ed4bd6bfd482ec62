#!/usr/bin/env bash
# One thread against two on every benchmark (or those matching FILTER), each benchmark in a process
# of its own, ROUNDS alternating rounds (default 4) of OMP_NUM_THREADS=1 and 2. Needs a built tree
# (./scripts/build.sh). Prints per benchmark the best and the median time of each, and the ratio of
# the bests; the last line counts the benchmarks where two threads were slower, and those where
# they were slower by more than 2 %, which is how much the best of one setting moves between runs.
#   FILTER=regex (default: all), ROUNDS=R, MIN_TIME=seconds per benchmark run (default 0.3).
# Why the best of several processes: a process's serial thread lands on either core, and the VMs
# this runs on have had one core running the same serial code up to 1.6 times slower than the other
# (docs/training.md, "a VM whose cores differ"); the best of R processes is the run that was not slowed down.
set -euo pipefail
cd "$(dirname "$0")/.."
bench=build/release/bench/motionspace_bench
[ -x "$bench" ] || { echo "bench-threads: build first (./scripts/build.sh)" >&2; exit 1; }
rounds=${ROUNDS:-4}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$bench" --benchmark_list_tests --benchmark_filter="${FILTER:-.}" > "$work/names.txt"
for r in $(seq 1 "$rounds"); do
  while read -r name; do
    for threads in 1 2; do
      OMP_NUM_THREADS=$threads "$bench" --benchmark_filter="^${name}\$" --benchmark_min_time="${MIN_TIME:-0.3}" \
        --benchmark_format=json > "$work/r${r}_t${threads}_$(echo "$name" | md5sum | cut -c1-12).json" 2> /dev/null
    done
  done < "$work/names.txt"
done
/usr/bin/python3 - "$work" "$rounds" <<'PY'
import collections, glob, json, os, statistics, sys
work, rounds = sys.argv[1], int(sys.argv[2])
times = collections.defaultdict(list)  # (name, threads) -> [ms]
for path in glob.glob(f"{work}/r*_t*_*.json"):
    threads = int(os.path.basename(path).split("_")[1][1:])
    for b in json.load(open(path))["benchmarks"]:
        times[(b["name"], threads)].append(b["real_time"])
names = [n.strip() for n in open(f"{work}/names.txt") if n.strip()]
print(f"# best and median of {rounds} processes per thread count; times in each benchmark's unit")
slower, clearly_slower = [], []
for n in names:
    one, two = times[(n, 1)], times[(n, 2)]
    ratio = min(two) / min(one)
    if ratio > 1:
        slower.append(n)
    if ratio > 1.02:
        clearly_slower.append(n)
    print(f"{n}: 1 thread best {min(one):.4g} median {statistics.median(one):.4g}; "
          f"2 threads best {min(two):.4g} median {statistics.median(two):.4g}; best 2/1 {ratio:.3f}")
print(f"two threads slower on {len(slower)} of {len(names)}" + (" (" + ", ".join(slower) + ")" if slower else "") +
      f"; by more than 2 % on {len(clearly_slower)}" + (" (" + ", ".join(clearly_slower) + ")" if clearly_slower else ""))
PY
