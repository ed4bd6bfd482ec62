#!/usr/bin/env bash
# A fuzzing campaign (not run in CI, which runs each target for seconds): every parser's target for
# RUNS executions (default 10^6), printing executions and crashes per target. Needs a built tree
# (scripts/build.sh) and clang (scripts/install-deps.sh installs it).
#   scripts/fuzz.sh [TARGET…]        RUNS=N to change the count
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
clangxx=$(command -v clang++ || command -v clang++-14)
RUNS=${RUNS:-1000000} FUZZ_WORK=${FUZZ_WORK:-$root/build/release/fuzz-campaign} exec bash "$root/tests/fuzz/run.sh" "$clangxx" "$root/build/release" 0 "$root/build/release/motionspace" "$@"
