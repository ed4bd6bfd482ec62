cmake_minimum_required(VERSION 3.22)
project(motionspace VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MOTIONSPACE_BUILD_TESTS "Build the GoogleTest suite" ON)
option(MOTIONSPACE_BUILD_BENCH "Build the Google Benchmark suite" ON)
option(MOTIONSPACE_WITH_RENDER "Headless mesh rendering through OSMesa" ON)
# CI builds with this on (.ci/run): a new compiler warning in the project's code fails the build.
option(MOTIONSPACE_WERROR "Treat compiler warnings in motionspace's own code as errors" OFF)
set(MOTIONSPACE_WARNING_FLAGS -Wall -Wextra -Wno-unused-parameter -Wno-missing-field-initializers)
if(MOTIONSPACE_WERROR)
  list(APPEND MOTIONSPACE_WARNING_FLAGS -Werror)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(MotionspaceDependencies)
configure_file(cmake/config.h.in ${CMAKE_CURRENT_BINARY_DIR}/generated/motionspace/config.h)


# Every object is position-independent, so the static library also links into the Python module
# (a shared object), and every target shares one precompiled header (its flags must match).
# -fno-semantic-interposition keeps calls inside the library inlinable as without -fPIC.
add_compile_options(-fPIC -fno-semantic-interposition)

# ---- the library: motionspace::motionspace ---------------------------------
file(GLOB_RECURSE MOTIONSPACE_SOURCES CONFIGURE_DEPENDS src/*.cpp)
list(FILTER MOTIONSPACE_SOURCES EXCLUDE REGEX "/src/process/")
add_library(motionspace_core STATIC ${MOTIONSPACE_SOURCES})
add_library(motionspace::core ALIAS motionspace_core)
add_library(motionspace::motionspace ALIAS motionspace_core)
set_target_properties(motionspace_core PROPERTIES OUTPUT_NAME motionspace EXPORT_NAME motionspace)
target_include_directories(motionspace_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/generated>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(motionspace_core
  PUBLIC ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json fmt::fmt
  PRIVATE PkgConfig::MOTIONSPACE_LIBZIP TinyGLTF::TinyGLTF ZLIB::ZLIB nanoflann::nanoflann ${MOTIONSPACE_RENDER_LIBS} ${CMAKE_DL_LIBS})
target_compile_options(motionspace_core PRIVATE ${MOTIONSPACE_WARNING_FLAGS})
target_include_directories(motionspace_core SYSTEM PRIVATE ${MOTIONSPACE_DNNL_INCLUDE_DIR})
target_link_libraries(motionspace_core PRIVATE ${MOTIONSPACE_DNNL_LIBRARY} ${MOTIONSPACE_LAPACK_LIBRARY})
# at::parallel_for is a header template that runs in parallel only where OpenMP is enabled (ATen
# is built on OpenMP): the files that call it compile with it (outside the shared precompiled
# header, whose flags must match every target's), and the fused optimiser loop vectorises
# without errno-setting sqrt.
set_source_files_properties(src/complete/chamfer.cpp src/body/sparse_skin.cpp PROPERTIES COMPILE_OPTIONS "${OpenMP_CXX_FLAGS}" SKIP_PRECOMPILE_HEADERS ON)
set_source_files_properties(src/train/fused_adam.cpp PROPERTIES COMPILE_OPTIONS "${OpenMP_CXX_FLAGS};-fno-math-errno" SKIP_PRECOMPILE_HEADERS ON)
target_link_libraries(motionspace_core PRIVATE ${OpenMP_CXX_LIBRARIES})
# c10d's process groups are compiled in behind these definitions (cmake/MotionspaceDependencies.cmake).
set(MOTIONSPACE_C10D_DEFINITIONS USE_C10D_GLOO)
if(MOTIONSPACE_HAVE_NCCL)
  list(APPEND MOTIONSPACE_C10D_DEFINITIONS USE_C10D_NCCL)
  target_link_libraries(motionspace_core PRIVATE ${MOTIONSPACE_NCCL_LIBRARY})
endif()
set_source_files_properties(src/train/distributed.cpp PROPERTIES COMPILE_DEFINITIONS "${MOTIONSPACE_C10D_DEFINITIONS}" SKIP_PRECOMPILE_HEADERS ON)
# Torch headers are heavy: one precompiled header that this project's targets reuse (PRIVATE: an
# embedder's build is its own business).
target_precompile_headers(motionspace_core PRIVATE cmake/torch_pch.h)

# ---- process settings for programs: motionspace::process (process.h) --------
# The allocator configuration and the stop signals, which a library must not impose on its
# embedders: the executables link this, an embedder may opt in.
add_library(motionspace_process STATIC src/process/process.cpp)
add_library(motionspace::process ALIAS motionspace_process)
set_target_properties(motionspace_process PROPERTIES OUTPUT_NAME motionspace_process EXPORT_NAME process)
target_link_libraries(motionspace_process PUBLIC motionspace_core)
target_compile_options(motionspace_process PRIVATE ${MOTIONSPACE_WARNING_FLAGS})
if(MOTIONSPACE_HAVE_JEMALLOC)
  target_link_libraries(motionspace_process PUBLIC ${JEMALLOC_LIBRARY})
endif()

# ---- command-line tool -----------------------------------------------------
add_executable(motionspace apps/motionspace.cpp apps/cli_common.cpp apps/cli_body.cpp apps/cli_data.cpp apps/cli_model.cpp apps/cli_demo.cpp apps/cli_import.cpp apps/cli_eval.cpp apps/cli_eval_motion.cpp apps/cli_eval_generation.cpp apps/cli_report.cpp apps/cli_complete.cpp apps/cli_bench.cpp apps/cli_view.cpp apps/cli_sequence.cpp apps/cli_export.cpp)
target_link_libraries(motionspace PRIVATE motionspace::core motionspace::process CLI11::CLI11)
target_compile_options(motionspace PRIVATE ${MOTIONSPACE_WARNING_FLAGS})
target_link_options(motionspace PRIVATE ${MOTIONSPACE_EXECUTABLE_LINK_OPTIONS})
target_compile_definitions(motionspace PRIVATE MOTIONSPACE_WEB_SOURCE_DIR="${PROJECT_SOURCE_DIR}/web")
target_precompile_headers(motionspace REUSE_FROM motionspace_core)

if(MOTIONSPACE_BUILD_TESTS)
  enable_testing()
endif()

option(MOTIONSPACE_BUILD_PYTHON "Build the Python module (needs python3-torch and pybind11-dev)" ON)
if(MOTIONSPACE_BUILD_PYTHON)
  add_subdirectory(python)
endif()

include(MotionspaceInstall)

if(MOTIONSPACE_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(MOTIONSPACE_BUILD_BENCH)
  add_subdirectory(bench)
endif()
