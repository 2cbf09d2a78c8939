#include "server/queue_policy.h"

#include <chrono>
#include <vector>

#include <gtest/gtest.h>

namespace retarget {
namespace {

using std::chrono::microseconds;
using Clock = std::chrono::steady_clock;

TEST(QueueDelayBoundTest, PeriodsOfTheSessionsRateByPolicy) {
  // The server's 2 periods at 120 fps: 16,667 us (rounded to the microsecond).
  EXPECT_EQ(QueueDelayBound(v1::QUEUE_POLICY_DEFAULT, 120.0, 2.0), microseconds(16667));
  EXPECT_EQ(QueueDelayBound(v1::QUEUE_POLICY_SKIP_LATE, 30.0, 3.0), microseconds(100000));
  EXPECT_EQ(QueueDelayBound(v1::QUEUE_POLICY_ANSWER_ALL, 120.0, 2.0), microseconds(0));
  // A server that does not skip by default: DEFAULT answers all, an explicit
  // SKIP_LATE still gets the default bound.
  EXPECT_EQ(QueueDelayBound(v1::QUEUE_POLICY_DEFAULT, 120.0, 0.0), microseconds(0));
  EXPECT_EQ(QueueDelayBound(v1::QUEUE_POLICY_SKIP_LATE, 60.0, 0.0),
            microseconds(33333));
  // A tiny bound stays a bound.
  EXPECT_EQ(QueueDelayBound(v1::QUEUE_POLICY_DEFAULT, 1000.0, 1e-9), microseconds(1));
}

TEST(FramesToSkipTest, AllButTheNewestOnceTheOldestWaitedPastTheBound) {
  const Clock::time_point now = Clock::now();
  const microseconds bound(10000);
  const auto ago = [&](int us) { return now - microseconds(us); };
  // Within the bound: none.
  EXPECT_EQ(FramesToSkip(std::vector<Clock::time_point>{ago(9000), ago(1000)}, now, bound), 0u);
  // The oldest past it: all but the newest, even those still within it.
  EXPECT_EQ(FramesToSkip(std::vector<Clock::time_point>{ago(20000), ago(9000), ago(1000)}, now,
                         bound),
            2u);
  // The newest frame is never skipped, however old.
  EXPECT_EQ(FramesToSkip(std::vector<Clock::time_point>{ago(50000)}, now, bound), 0u);
  EXPECT_EQ(FramesToSkip(std::vector<Clock::time_point>{}, now, bound), 0u);
  // A zero bound never skips.
  EXPECT_EQ(FramesToSkip(std::vector<Clock::time_point>{ago(50000), ago(1)}, now, microseconds(0)),
            0u);
}

}  // namespace
}  // namespace retarget
