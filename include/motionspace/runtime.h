#pragma once
/// @file runtime.h
/// Process-wide settings every motionspace program applies at start-up.
#include <torch/types.h>

#include <string>

namespace motionspace {

/// Keeps freed memory in the process instead of returning it to the kernel. On these VMs every
/// fresh page faults slowly (~12 µs per 4 KiB page measured here), so LibTorch on glibc's default
/// malloc re-faults every large temporary. Builds link jemalloc (Debian) configured never to purge
/// (`malloc_conf` in runtime.cpp, applied before main); without jemalloc this falls back to glibc
/// `mallopt` (M_MMAP_THRESHOLD at its 32 MiB maximum, no trimming). Idempotent; called by the CLI,
/// the tests and the benchmarks.
void configure_memory_allocator();

/// Sets the intra-op CPU thread count (≤ 0 keeps LibTorch's default).
void configure_threads(int threads);

/// "cpu", "cuda" or "cuda:N" → a device; throws std::invalid_argument for anything else or when
/// CUDA is asked for on a build or machine without it.
torch::Device parse_device(const std::string& name);

}  // namespace motionspace
