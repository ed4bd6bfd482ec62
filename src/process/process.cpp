#include "motionspace/process.h"

#include <malloc.h>

#include <csignal>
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
namespace {
std::atomic<bool> g_stop_requested{false};
std::atomic<int> g_stop_signal{0};
std::atomic<bool> g_scope_active{false};
extern "C" void on_stop_signal(int sig) {
  g_stop_signal = sig;
  g_stop_requested = true;
}
}  // namespace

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

void report_file_size_limit_as_error() { std::signal(SIGXFSZ, SIG_IGN); }

StopOnSignals::StopOnSignals() {
  if (g_scope_active.exchange(true)) throw std::logic_error("StopOnSignals: only one may be active at a time");
  g_stop_requested = false;
  g_stop_signal = 0;
  previous_interrupt_ = std::signal(SIGINT, on_stop_signal);
  previous_terminate_ = std::signal(SIGTERM, on_stop_signal);
}

StopOnSignals::~StopOnSignals() {
  std::signal(SIGINT, previous_interrupt_);
  std::signal(SIGTERM, previous_terminate_);
  g_scope_active = false;
}

const std::atomic<bool>& StopOnSignals::requested() const { return g_stop_requested; }
int StopOnSignals::signal_number() const { return g_stop_signal; }

}  // namespace motionspace
