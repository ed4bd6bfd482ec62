#pragma once
/// @file runtime.h
/// Process-wide settings every motionspace program applies at start-up.
#include <torch/types.h>

#include <string>

namespace motionspace {

/// Keeps freed memory in the process instead of returning it to the kernel (glibc `mallopt`:
/// M_MMAP_THRESHOLD at its maximum, M_TRIM_THRESHOLD and M_TOP_PAD large). On these VMs every
/// fresh large allocation page-faults slowly; with glibc's defaults a CVAE training step ran 10×
/// slower. Idempotent; called by the CLI, the tests and the benchmarks.
void configure_memory_allocator();

/// Sets the intra-op CPU thread count (≤ 0 keeps LibTorch's default).
void configure_threads(int threads);

/// "cpu", "cuda" or "cuda:N" → a device; throws std::invalid_argument for anything else or when
/// CUDA is asked for on a build or machine without it.
torch::Device parse_device(const std::string& name);

}  // namespace motionspace
