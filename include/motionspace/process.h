#pragma once
/// @file process.h
/// Process-wide settings for *programs*: the allocator and the stop signals. They live in their own
/// library, `motionspace::process`, apart from `motionspace::motionspace`, because a library must
/// not impose them on the program that embeds it. motionspace's executables (CLI, tests,
/// benchmarks) link it; an embedder opts in by linking it too and calling these from `main`.
#include <atomic>

namespace motionspace {

/// Keeps freed memory in the process instead of returning it to the kernel. On virtual machines
/// a fresh page can fault slowly (docs/api.md gives the figure measured here), so LibTorch on
/// glibc's default malloc re-faults every large temporary. `motionspace::process` links jemalloc (Debian)
/// configured never to purge and to reuse any kept extent (`malloc_conf` in process.cpp, read by
/// jemalloc before main; linking this library is what applies it); without jemalloc this falls
/// back to glibc `mallopt` (M_MMAP_THRESHOLD at its 32 MiB maximum, no trimming). Idempotent.
void configure_memory_allocator();

/// Makes a write past the file-size limit (`ulimit -f`) fail with EFBIG, so that the writer
/// reports it and keeps the previous file, instead of SIGXFSZ killing the process mid-write.
void report_file_size_limit_as_error();

/// Turns SIGINT and SIGTERM into a stop request for the lifetime of the object (the previous
/// handlers come back on destruction): long operations take `requested()` as their stop flag
/// (`TrainRunOptions::stop`), finish the step they are in, save and return. One at a time.
class StopOnSignals {
 public:
  StopOnSignals();
  ~StopOnSignals();
  StopOnSignals(const StopOnSignals&) = delete;
  StopOnSignals& operator=(const StopOnSignals&) = delete;

  /// Set (never cleared while the object lives) once SIGINT or SIGTERM arrived.
  const std::atomic<bool>& requested() const;
  /// The signal that arrived, 0 if none.
  int signal_number() const;

 private:
  using Handler = void (*)(int);
  Handler previous_interrupt_;
  Handler previous_terminate_;
};

}  // namespace motionspace
