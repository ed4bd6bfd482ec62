#!/usr/bin/env bash
# Command 1 of the README: install what is missing, build the CLI and the Python module (what the
# demo and the README's Python quick start need: no tests, no benchmarks), run `motionspace demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh motionspace motionspace_python
./build/release/motionspace demo "$@"
