#!/usr/bin/env bash
# Phase-2 training throughput on this machine: 1 process x 2 threads against 2 processes x 1
# thread (a data-parallel job over loopback Gloo), with the same global batch, model and data, and
# the all-reduce's share of a step. Needs a built tree (scripts/build.sh). docs/distributed.md
# quotes its output.
#
#   scripts/bench-distributed.sh [MOTIONS (96)] [EPOCHS (4)]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
M=${MOTIONSPACE:-$root/build/release/motionspace}
motions=${1:-96}
epochs=${2:-4}
dir=$(mktemp -d /tmp/motionspace-bench-distributed.XXXXXX)
trap 'rm -rf "$dir"' EXIT
"$M" synth --count "$motions" --seed 1 --out "$dir/raw.npz" --anchored-out "$dir/a.npz" --anchors 100 > /dev/null
# The default model and batch (32); phase 2 on all 6 140 vertices, as `train` runs it by default.
echo "{\"epochs_phase1\": 0, \"epochs_phase2\": $epochs}" > "$dir/cfg.json"

# Sequences per second over the epochs after the first (its pages are fresh), from log.jsonl.
throughput() {
  python3 - "$1" <<'EOF'
import json, sys
run = sys.argv[1]
log = [json.loads(l) for l in open(run + "/log.jsonl")]
train = json.load(open(run + "/split.json"))["train_motions"]
seconds = sum(r["seconds"] for r in log[1:]) / max(1, len(log) - 1)
print(f"{train / seconds:.1f} sequences/s ({1000 * seconds * 32 / train:.0f} ms per global batch of 32)")
EOF
}

"$M" train --data "$dir/a.npz" --config "$dir/cfg.json" --out "$dir/one" --threads 2 > "$dir/one.log" 2>&1
echo "1 process x 2 threads:   $(throughput "$dir/one")"
THREADS=1 MASTER_PORT=${MASTER_PORT:-29731} MOTIONSPACE="$M" bash "$root/scripts/launch-local.sh" 2 train --data "$dir/a.npz" \
  --config "$dir/cfg.json" --out "$dir/two/run" > "$dir/two.log" 2>&1
echo "2 processes x 1 thread:  $(throughput "$dir/two/run")"
echo "  all-reduce of the gradients (rank 0's wait): $(grep -o "[0-9.]* ms per phase-2 step" "$dir/two.log")"
