#include "motionspace/process.h"

#include <gtest/gtest.h>

#include <csignal>
#include <stdexcept>

namespace motionspace {
namespace {

int g_previous_handler_calls = 0;
extern "C" void count_signal(int) { ++g_previous_handler_calls; }

TEST(StopOnSignals, TurnsSigintIntoAStopRequestAndRestoresTheHandler) {
  auto* const before = std::signal(SIGINT, count_signal);
  {
    StopOnSignals stop;
    EXPECT_FALSE(stop.requested());
    EXPECT_THROW(StopOnSignals second, std::logic_error);  // one at a time
    std::raise(SIGINT);
    EXPECT_TRUE(stop.requested());
    EXPECT_EQ(stop.signal_number(), SIGINT);
    EXPECT_EQ(g_previous_handler_calls, 0);
  }
  std::raise(SIGINT);  // the handler from before the scope is back
  EXPECT_EQ(g_previous_handler_calls, 1);
  {
    StopOnSignals again;  // a fresh scope starts unrequested
    EXPECT_FALSE(again.requested());
    std::raise(SIGTERM);
    EXPECT_TRUE(again.requested());
    EXPECT_EQ(again.signal_number(), SIGTERM);
  }
  std::signal(SIGINT, before);
}

}  // namespace
}  // namespace motionspace
