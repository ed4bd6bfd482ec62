#include <benchmark/benchmark.h>

#include "motionspace/runtime.h"

int main(int argc, char** argv) {
  motionspace::configure_memory_allocator();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
