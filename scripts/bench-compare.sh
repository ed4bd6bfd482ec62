#!/usr/bin/env bash
# Two builds' benchmarks in one run, e.g. before and after a refactoring: each benchmark matching
# FILTER in a process of its own, ROUNDS alternating rounds (default 3) of the two binaries, at
# THREADS threads (default 2). Prints per benchmark the best and the median time of each and the
# ratio of the bests (after / before); the last line counts where the second build was slower by
# more than 2 %, how much the best of one build moves between runs (scripts/bench-threads.sh).
#   scripts/bench-compare.sh BEFORE/motionspace_bench AFTER/motionspace_bench
#   FILTER=regex (default: all), ROUNDS=R, THREADS=N, MIN_TIME=seconds per benchmark run (default 0.3).
set -euo pipefail
if [ $# -ne 2 ]; then
  sed -n '2,8p' "$0" >&2
  exit 2
fi
before=$1 after=$2
rounds=${ROUNDS:-3}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$after" --benchmark_list_tests --benchmark_filter="${FILTER:-.}" > "$work/names.txt"
for r in $(seq 1 "$rounds"); do
  while read -r name; do
    for build in before after; do
      bench=$before
      [ "$build" = after ] && bench=$after
      OMP_NUM_THREADS=${THREADS:-2} "$bench" --benchmark_filter="^${name}\$" --benchmark_min_time="${MIN_TIME:-0.3}" \
        --benchmark_format=json > "$work/r${r}_${build}_$(echo "$name" | md5sum | cut -c1-12).json" 2> /dev/null
    done
  done < "$work/names.txt"
done
/usr/bin/python3 - "$work" "$rounds" <<'PY'
import collections, glob, json, os, statistics, sys
work, rounds = sys.argv[1], int(sys.argv[2])
times = collections.defaultdict(list)  # (name, build) -> [time]
for path in glob.glob(f"{work}/r*_*_*.json"):
    build = os.path.basename(path).split("_")[1]
    for b in json.load(open(path)).get("benchmarks", []):
        times[(b["name"], build)].append(b["real_time"])
names = [n.strip() for n in open(f"{work}/names.txt") if n.strip()]
print(f"# best and median of {rounds} processes per build; times in each benchmark's unit")
slower = []
for n in names:
    old, new = times[(n, "before")], times[(n, "after")]
    if not old or not new:
        print(f"{n}: missing in one build")
        continue
    ratio = min(new) / min(old)
    if ratio > 1.02:
        slower.append(n)
    print(f"{n}: before best {min(old):.4g} median {statistics.median(old):.4g}; "
          f"after best {min(new):.4g} median {statistics.median(new):.4g}; best after/before {ratio:.3f}")
print(f"after slower by more than 2 % on {len(slower)} of {len(names)}" + (" (" + ", ".join(slower) + ")" if slower else ""))
PY
