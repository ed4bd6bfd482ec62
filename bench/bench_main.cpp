#include <benchmark/benchmark.h>

#include "motionspace/process.h"
#include "motionspace/runtime.h"

int main(int argc, char** argv) {
  motionspace::configure_memory_allocator();
  motionspace::configure_threads(0);  // as the CLI: OMP_NUM_THREADS when set, else all cores
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
