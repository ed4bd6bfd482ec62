#!/usr/bin/env bash
# Installs the Debian packages motionspace builds with and the pinned npm packages of web/; does
# nothing when all are present. `install-deps.sh --tests` adds what only the tests use (Blender).
set -euo pipefail
packages=(
  build-essential cmake ninja-build pkg-config
  libtorch-dev libopenblas0-pthread          # LibTorch 1.13 (CPU) on OpenBLAS, ~4x faster than reference BLAS
  libdnnl-dev                                # oneDNN (the one LibTorch links): the model's matrix products (src/model/linear.cpp)
  liblapack-dev                              # LAPACK (the one LibTorch links): banded least squares of foot planting
  libgloo-dev                                # Gloo's headers for LibTorch's c10d process group (distributed training)
  libopenblas0-openmp                        # OpenBLAS on LibTorch's OpenMP pool: the executables load it (cmake/MotionspaceDependencies.cmake)
  libcli11-dev nlohmann-json3-dev libzip-dev zlib1g-dev libfmt-dev libspdlog-dev
  libtinygltf-dev libgtest-dev libbenchmark-dev
  libosmesa6-dev libstb-dev                  # headless rendering to PNG
  libjemalloc-dev                            # allocator that keeps freed pages (see include/motionspace/runtime.h)
  python3-numpy                              # the tests that open our npz files with numpy
  python3-torch python3-dev pybind11-dev     # the Python module (same LibTorch as libtorch-dev; python/)
  python3-pytest                             # its tests (python/tests)
  python3-pip python3-setuptools python3-wheel python3-venv  # `pip install .` (pyproject.toml; python/tests/test_pip_install.py)
  clang libclang-rt-14-dev                   # libFuzzer for the BVH parser fuzz test (tests/fuzz)
  gnuplot-nox                                # headless plots (PNG + SVG) of the analysis commands
  libnanoflann-dev                           # exact k-d tree nearest neighbours (Chamfer in completion)
  chromium                                   # the viewer's test in a real browser (headless; python/tests/test_viewer.py)
)
# With --tests (scripts/test.sh): what only the tests need; the demo does without.
if [ "${1:-}" = "--tests" ]; then
  packages+=(blender)                        # Blender imports our glb and BVH headless (python/tests/test_blender.py)
fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# Node for the browser side (web/): Debian's nodejs and npm, unless a Node with npm is installed.
command -v npm > /dev/null || missing+=(nodejs npm)
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi
# The pinned npm packages of web/ (three.js, the Khronos glTF validator, puppeteer-core), once per
# change of the lock file.
if [ ! -f web/node_modules/.package-lock.json ] || [ web/package-lock.json -nt web/node_modules/.package-lock.json ]; then
  (cd web && npm ci --no-audit --no-fund --loglevel=error)
fi
