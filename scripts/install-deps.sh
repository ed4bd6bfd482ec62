#!/usr/bin/env bash
# Installs the Debian packages motionspace builds with; does nothing when all are present.
set -euo pipefail
packages=(
  build-essential cmake ninja-build pkg-config
  libtorch-dev libopenblas0-pthread          # LibTorch 1.13 (CPU) on OpenBLAS, ~4x faster than reference BLAS
  libopenblas0-openmp                        # OpenBLAS on LibTorch's OpenMP pool: the executables load it (cmake/MotionspaceDependencies.cmake)
  libcli11-dev nlohmann-json3-dev libzip-dev zlib1g-dev libfmt-dev libspdlog-dev
  libtinygltf-dev libgtest-dev libbenchmark-dev
  libosmesa6-dev libstb-dev                  # headless rendering to PNG
  libjemalloc-dev                            # allocator that keeps freed pages (see include/motionspace/runtime.h)
  python3-numpy                              # the tests that open our npz files with numpy
  python3-torch python3-dev pybind11-dev     # the Python module (same LibTorch as libtorch-dev; python/)
  python3-pytest                             # its tests (python/tests)
  clang libclang-rt-14-dev                   # libFuzzer for the BVH parser fuzz test (tests/fuzz)
  gnuplot-nox                                # headless plots (PNG + SVG) of the analysis commands
  libnanoflann-dev                           # exact k-d tree nearest neighbours (Chamfer in completion)
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "installing: ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
$SUDO apt-get update -q
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
