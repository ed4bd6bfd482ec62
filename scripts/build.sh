#!/usr/bin/env bash
# Configures and builds the release preset: everything (library, CLI, tests, benchmarks), or only
# the targets named, e.g. `scripts/build.sh motionspace` for the CLI alone.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
# MOTIONSPACE_WERROR=ON (CI sets it): a compiler warning in the project's code fails the build.
cmake --preset release -DMOTIONSPACE_WERROR="${MOTIONSPACE_WERROR:-OFF}" > /dev/null
if [ "$#" -gt 0 ]; then
  cmake --build --preset release --target "$@"
else
  cmake --build --preset release
fi
