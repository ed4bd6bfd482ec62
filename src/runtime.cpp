#include "motionspace/runtime.h"

#include <dlfcn.h>
#include <sched.h>
#include <malloc.h>
#include <torch/cuda.h>

#include <ATen/Parallel.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <stdexcept>

#include "motionspace/config.h"

#if MOTIONSPACE_HAVE_JEMALLOC
// Read by jemalloc when it initialises (before main): never purge freed pages back to the kernel,
// so a training loop that frees and re-allocates the same large tensors never page-faults again.
// Kept pages must also be reusable: with no purging, freed neighbours coalesce into ever larger
// free extents, and by default (lg_extent_max_active_fit:6) an extent over 64x a request's size
// may not serve it, so such requests mapped fresh pages and a completion at 100 frames x 10 000
// points grew ~20 MB per step (live memory flat: 0.68 GB after 10 steps, 1.28 GB after 40).
// 16 lets any kept extent up to 65 536x a request serve it: 0.51 GB after 10 and after 40 steps.
extern "C" {
const char* malloc_conf = "dirty_decay_ms:-1,muzzy_decay_ms:-1,background_thread:false,lg_extent_max_active_fit:16";
}
#endif

namespace motionspace {

void configure_memory_allocator() {
#if MOTIONSPACE_HAVE_JEMALLOC
  return;  // configured through malloc_conf above
#endif
  static const bool done = [] {
    // glibc caps M_MMAP_THRESHOLD at HEAP_MAX_SIZE/2 (32 MiB on 64-bit); larger blocks still use
    // mmap, smaller ones are recycled from the heap, which is never trimmed.
    mallopt(M_MMAP_THRESHOLD, 32 * 1024 * 1024);
    mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024);
    mallopt(M_TOP_PAD, 256 * 1024 * 1024);
    return true;
  }();
  (void)done;
}

int64_t resident_bytes() {
  std::ifstream statm("/proc/self/statm");
  int64_t size = 0, resident = 0;
  if (!(statm >> size >> resident)) return -1;
  return resident * static_cast<int64_t>(sysconf(_SC_PAGESIZE));
}

int available_cores() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) != 0) return 1;
  return std::max(1, CPU_COUNT(&set));
}

void configure_threads(int threads) {
  if (threads <= 0) {
    const char* env = std::getenv("OMP_NUM_THREADS");
    threads = env && std::atoi(env) > 0 ? std::atoi(env) : available_cores();
  }
  at::set_num_threads(threads);
}

int blas_threads() {
  using Get = int (*)();
  static auto get = reinterpret_cast<Get>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
  return get ? get() : 0;
}

void set_blas_threads(int threads) {
  using Set = void (*)(int);
  static auto set = reinterpret_cast<Set>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (set && threads > 0) set(threads);
}

torch::Device parse_device(const std::string& name) {
  if (name == "cpu") return torch::kCPU;
  if (name.rfind("cuda", 0) == 0) {
    if (!torch::cuda::is_available())
      throw std::invalid_argument("--device " + name + ": CUDA is not available in this build or on this machine");
    return torch::Device(name);
  }
  throw std::invalid_argument("--device: expected cpu, cuda or cuda:N, got '" + name + "'");
}

}  // namespace motionspace
