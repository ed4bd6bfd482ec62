#!/usr/bin/env bash
# Command 1 of the README: install what is missing, build, run `motionspace demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
./build/release/motionspace demo "$@"
