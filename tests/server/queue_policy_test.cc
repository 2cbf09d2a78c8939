#include "server/queue_policy.h"

#include <chrono>
#include <cmath>

#include <gtest/gtest.h>

namespace retarget {
namespace {

using std::chrono::microseconds;
using Clock = std::chrono::steady_clock;

TEST(AnswerDeadlineTest, PeriodsOfTheSessionsRateByPolicy) {
  // The server's 2 periods at 120 fps: 16,667 us (rounded to the microsecond).
  EXPECT_EQ(AnswerDeadline(v1::QUEUE_POLICY_DEFAULT, 120.0, 2.0), microseconds(16667));
  EXPECT_EQ(AnswerDeadline(v1::QUEUE_POLICY_SKIP_LATE, 30.0, 3.0), microseconds(100000));
  EXPECT_EQ(AnswerDeadline(v1::QUEUE_POLICY_ANSWER_ALL, 120.0, 2.0), microseconds(0));
  // A server that does not skip by default: DEFAULT answers all, an explicit
  // SKIP_LATE still gets the default bound.
  EXPECT_EQ(AnswerDeadline(v1::QUEUE_POLICY_DEFAULT, 120.0, 0.0), microseconds(0));
  EXPECT_EQ(AnswerDeadline(v1::QUEUE_POLICY_SKIP_LATE, 60.0, 0.0),
            microseconds(std::llround(kDefaultAnswerDeadlinePeriods * 1e6 / 60.0)));
  // A tiny bound stays a bound.
  EXPECT_EQ(AnswerDeadline(v1::QUEUE_POLICY_DEFAULT, 1000.0, 1e-9), microseconds(1));
}

TEST(FramesToSkipTest, AllButTheNewestOnceTheOldestCannotBeAnsweredByItsDeadline) {
  const Clock::time_point now = Clock::now();
  const microseconds deadline(10000);
  const microseconds no_time(0), answer_time(4000);
  const auto ago = [&](int us) { return now - microseconds(us); };
  // In time: none; the same frames when answering takes 4 ms more: all but the newest.
  EXPECT_EQ(FramesToSkip(2, ago(5000), now, deadline, no_time), 0u);
  EXPECT_EQ(FramesToSkip(2, ago(7000), now, deadline, answer_time), 1u);
  // The oldest past it: all but the newest, even those still in time.
  EXPECT_EQ(FramesToSkip(3, ago(20000), now, deadline, no_time), 2u);
  // The newest frame is never skipped, however old.
  EXPECT_EQ(FramesToSkip(1, ago(50000), now, deadline, answer_time), 0u);
  EXPECT_EQ(FramesToSkip(0, now, now, deadline, no_time), 0u);
  // A zero deadline never skips.
  EXPECT_EQ(FramesToSkip(2, ago(50000), now, microseconds(0), answer_time), 0u);
}

TEST(UpdateAnswerTimeTest, FirstSampleThenAQuarterOfEachNewOne) {
  EXPECT_EQ(UpdateAnswerTime(microseconds(0), microseconds(8000)), microseconds(8000));
  EXPECT_EQ(UpdateAnswerTime(microseconds(8000), microseconds(4000)), microseconds(7000));
  // A lasting change is mostly taken within a few frames: 8 ms -> 4 ms.
  microseconds estimate(8000);
  for (int i = 0; i < 8; ++i) estimate = UpdateAnswerTime(estimate, microseconds(4000));
  // Exactly 4000 + 4000 (3/4)^8 = 4400 us, less what the whole-microsecond steps drop.
  EXPECT_LT(estimate, microseconds(4500));
  EXPECT_GE(estimate, microseconds(4000));
}

}  // namespace
}  // namespace retarget
