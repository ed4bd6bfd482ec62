#pragma once
/// @file runtime.h
/// Process-wide settings every motionspace program applies at start-up.
#include <torch/types.h>

#include <string>

namespace motionspace {

/// Keeps freed memory in the process instead of returning it to the kernel. On these VMs every
/// fresh page faults slowly (~12 µs per 4 KiB page measured here), so LibTorch on glibc's default
/// malloc re-faults every large temporary. Builds link jemalloc (Debian) configured never to purge
/// and to reuse any kept extent (`malloc_conf` in runtime.cpp, applied before main; without the
/// reuse, a long completion grew ~20 MB per step); without jemalloc this falls back to glibc
/// `mallopt` (M_MMAP_THRESHOLD at its 32 MiB maximum, no trimming). Idempotent; called by the CLI,
/// the tests and the benchmarks.
void configure_memory_allocator();

/// The process's resident memory now (bytes, from /proc/self/statm; -1 where that is unavailable).
/// The tests use it to check that repeated steps keep memory flat under the allocator settings above.
int64_t resident_bytes();

/// Sets the intra-op CPU thread count: `threads` > 0, else OMP_NUM_THREADS when set, else every
/// core this process may run on (LibTorch 1.13 alone starts with one thread here). Two threads
/// help only with OpenBLAS's OpenMP build, which the executables load (docs/training.md).
void configure_threads(int threads);

/// Cores this process may run on (its CPU affinity mask).
int available_cores();

/// Threads of the BLAS library LibTorch calls (OpenBLAS keeps its own pool, whose idle threads
/// spin in sched_yield and steal the cores of code that parallelises itself). Found at run time
/// (`openblas_get/set_num_threads`); a no-op for other BLAS libraries.
int blas_threads();
void set_blas_threads(int threads);

/// Sets the BLAS thread count for a scope, e.g. 1 while worker threads each run their own fits.
class ScopedBlasThreads {
 public:
  explicit ScopedBlasThreads(int threads) : previous_(blas_threads()) { set_blas_threads(threads); }
  ~ScopedBlasThreads() { set_blas_threads(previous_); }
  ScopedBlasThreads(const ScopedBlasThreads&) = delete;
  ScopedBlasThreads& operator=(const ScopedBlasThreads&) = delete;

 private:
  int previous_;
};

/// "cpu", "cuda" or "cuda:N" → a device; throws std::invalid_argument for anything else or when
/// CUDA is asked for on a build or machine without it.
torch::Device parse_device(const std::string& name);

}  // namespace motionspace
