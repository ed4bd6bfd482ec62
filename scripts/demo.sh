#!/usr/bin/env bash
# Command 1 of the README: install what is missing, build the CLI (only what the demo needs: no
# tests, no benchmarks), run `motionspace demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh motionspace
./build/release/motionspace demo "$@"
