// libFuzzer target for the BVH parser: any input must either parse or throw ParseError — never
// crash, hang, read out of bounds or throw anything else. Built and run by tests/fuzz/run.sh.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "motionspace/io/bvh.h"
#include "motionspace/io/parse_error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const auto bvh = motionspace::parse_bvh(std::string_view(reinterpret_cast<const char*>(data), size), "fuzz.bvh");
    // Invariants of a successful parse.
    if (bvh.frames.size() != static_cast<size_t>(bvh.num_frames) * static_cast<size_t>(bvh.num_channels)) __builtin_trap();
    for (size_t i = 0; i < bvh.joints.size(); ++i)
      if (bvh.joints[i].parent >= static_cast<int>(i)) __builtin_trap();
  } catch (const motionspace::ParseError&) {
  }
  return 0;
}
