#pragma once
/// @file runtime.h
/// Threads, devices and memory queries. Nothing here changes the process unless called; the
/// allocator and signal settings of programs are in process.h.
#include <torch/types.h>

#include <string>

namespace motionspace {

/// The process's resident memory now (bytes, from /proc/self/statm; -1 where that is unavailable).
/// The tests use it to check that repeated steps keep memory flat under the allocator settings
/// of `configure_memory_allocator` (process.h).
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
