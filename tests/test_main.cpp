#include <gtest/gtest.h>

#include "motionspace/process.h"

int main(int argc, char** argv) {
  motionspace::configure_memory_allocator();
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
