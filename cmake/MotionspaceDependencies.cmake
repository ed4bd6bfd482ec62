# All third-party dependencies come from Debian packages (see README / .ci/install-deps).
find_package(Torch REQUIRED)
find_package(OpenMP REQUIRED)        # the same libgomp LibTorch runs on
find_package(nlohmann_json 3 REQUIRED)
find_package(fmt REQUIRED)
# libzip through pkg-config: its CMake package also demands the zipcmp tools.
find_package(CLI11 REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(ZLIB REQUIRED)          # MakeHuman targets are gzip files
find_package(nanoflann REQUIRED)     # k-d trees: exact nearest neighbours for the Chamfer distance
find_package(PkgConfig REQUIRED)
# Data-parallel training on c10d (docs/distributed.md): LibTorch's Gloo process group, whose header
# includes Gloo's own (Debian's libgloo-dev). NCCL's process group exists only in a CUDA LibTorch
# (the official build); Debian's is CPU-only, so that path is compiled only where both are found.
find_path(MOTIONSPACE_GLOO_INCLUDE_DIR gloo/config.h)
if(NOT MOTIONSPACE_GLOO_INCLUDE_DIR)
  message(FATAL_ERROR "Gloo's headers not found: install libgloo-dev (scripts/install-deps.sh)")
endif()
set(MOTIONSPACE_HAVE_NCCL OFF)
if(TORCH_CUDA_LIBRARIES OR TARGET torch_cuda)
  find_library(MOTIONSPACE_NCCL_LIBRARY nccl)
  if(MOTIONSPACE_NCCL_LIBRARY)
    set(MOTIONSPACE_HAVE_NCCL ON)
  endif()
endif()
pkg_check_modules(MOTIONSPACE_LIBZIP REQUIRED IMPORTED_TARGET libzip)

# oneDNN (Debian's libdnnl-dev; LibTorch links the same libdnnl.so.2): the model's fully connected
# products (src/model/linear.cpp). Its CMake package also demands OpenCL, which the CPU build never uses.
find_path(MOTIONSPACE_DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.h)
find_library(MOTIONSPACE_DNNL_LIBRARY NAMES dnnl)
if(NOT MOTIONSPACE_DNNL_INCLUDE_DIR OR NOT MOTIONSPACE_DNNL_LIBRARY)
  message(FATAL_ERROR "oneDNN not found: install libdnnl-dev (scripts/install-deps.sh)")
endif()

# LAPACK (Debian's liblapack-dev, which libtorch-dev depends on; LibTorch links the same
# liblapack.so.3): the banded least-squares solves of foot planting (src/motion/foot_planting.cpp).
find_library(MOTIONSPACE_LAPACK_LIBRARY NAMES lapack)
if(NOT MOTIONSPACE_LAPACK_LIBRARY)
  message(FATAL_ERROR "LAPACK not found: install liblapack-dev (scripts/install-deps.sh)")
endif()

# stb_image_write (PNG output) and OSMesa (headless OpenGL) for rendering.
pkg_check_modules(MOTIONSPACE_STB REQUIRED IMPORTED_TARGET stb)
set(MOTIONSPACE_RENDER_LIBS PkgConfig::MOTIONSPACE_STB)
set(MOTIONSPACE_HAVE_OSMESA OFF)
if(MOTIONSPACE_WITH_RENDER)
  pkg_check_modules(MOTIONSPACE_OSMESA IMPORTED_TARGET osmesa)
  if(MOTIONSPACE_OSMESA_FOUND)
    set(MOTIONSPACE_HAVE_OSMESA ON)
    list(APPEND MOTIONSPACE_RENDER_LIBS PkgConfig::MOTIONSPACE_OSMESA)
  else()
    message(WARNING "OSMesa not found: `motionspace render` will report that rendering is unavailable")
  endif()
endif()

# jemalloc (Debian's libjemalloc-dev) replaces malloc in every motionspace program: freed memory
# stays in the process (configured in src/process/process.cpp, linked by the executables only), because fresh pages fault slowly on VMs.
find_library(JEMALLOC_LIBRARY NAMES jemalloc)
set(MOTIONSPACE_HAVE_JEMALLOC OFF)
if(JEMALLOC_LIBRARY)
  set(MOTIONSPACE_HAVE_JEMALLOC ON)
else()
  message(WARNING "jemalloc not found: falling back to glibc mallopt tuning")
endif()

# OpenBLAS's OpenMP build (Debian's libopenblas0-openmp) runs its GEMMs on LibTorch's own OpenMP
# thread pool; the default pthread build keeps a second pool whose threads compete with it on the
# same cores (a phase-1 step got 2.3x slower with 2 threads; docs/training.md). The executables
# look for the OpenMP build first: an RPATH (not RUNPATH) also resolves LibTorch's own libblas.so.3
# and liblapack.so.3 there. The library itself imposes nothing on the programs that embed it.
set(MOTIONSPACE_OPENMP_BLAS_DIR /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/openblas-openmp)
set(MOTIONSPACE_EXECUTABLE_LINK_OPTIONS)
if(EXISTS ${MOTIONSPACE_OPENMP_BLAS_DIR}/libblas.so.3)
  set(MOTIONSPACE_EXECUTABLE_LINK_OPTIONS "LINKER:--disable-new-dtags" "LINKER:-rpath,${MOTIONSPACE_OPENMP_BLAS_DIR}")
else()
  message(WARNING "OpenBLAS's OpenMP build not found (libopenblas0-openmp): more than one thread may slow training down")
endif()
