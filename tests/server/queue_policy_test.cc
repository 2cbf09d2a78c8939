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

TEST(PlanTurnTest, AllButTheNewestSkippedOnceTheOldestCannotBeAnsweredByItsDeadline) {
  const Clock::time_point now = Clock::now();
  const microseconds deadline(10000);
  const microseconds no_time(0), answer_time(4000);
  const auto ago = [&](int us) { return now - microseconds(us); };
  const auto skips = [&](size_t waiting, int oldest_us, microseconds answer) {
    return PlanTurn(waiting, ago(oldest_us), now, now, deadline, answer, /*may_hold=*/false).skip;
  };
  // In time: none; the same frames when answering takes 4 ms more: all but the newest.
  EXPECT_EQ(skips(2, 5000, no_time), 0u);
  EXPECT_EQ(skips(2, 7000, answer_time), 1u);
  // The oldest past it: all but the newest, even those still in time.
  EXPECT_EQ(skips(3, 20000, no_time), 2u);
  // The newest frame is never among the skipped, however old (holding it is
  // the caller's choice: may_hold).
  EXPECT_EQ(skips(1, 50000, answer_time), 0u);
  EXPECT_EQ(skips(0, 0, no_time), 0u);
  // A zero deadline never skips.
  EXPECT_EQ(PlanTurn(2, ago(50000), now, now, microseconds(0), answer_time, false).skip, 0u);
}

TEST(PlanTurnTest, ALateNewestIsHeldOnlyWhenTheStreamMayHold) {
  const Clock::time_point now = Clock::now();
  const microseconds deadline(10000), answer_time(4000);
  const auto ago = [&](int us) { return now - microseconds(us); };
  // The newest waited 7 ms and answering takes 4: late, held when allowed.
  TurnPlan plan = PlanTurn(3, ago(20000), ago(7000), now, deadline, answer_time, true);
  EXPECT_EQ(plan.skip, 2u);
  EXPECT_TRUE(plan.hold);
  EXPECT_FALSE(PlanTurn(3, ago(20000), ago(7000), now, deadline, answer_time, false).hold);
  // Alone and late: held (nothing skipped) when allowed.
  plan = PlanTurn(1, ago(7000), ago(7000), now, deadline, answer_time, true);
  EXPECT_EQ(plan.skip, 0u);
  EXPECT_TRUE(plan.hold);
  // A newest in time is stepped even when the oldest is skipped.
  plan = PlanTurn(2, ago(20000), ago(5000), now, deadline, answer_time, true);
  EXPECT_EQ(plan.skip, 1u);
  EXPECT_FALSE(plan.hold);
  // A zero deadline never holds.
  EXPECT_FALSE(PlanTurn(1, ago(50000), ago(50000), now, microseconds(0), answer_time, true).hold);
}

TEST(AnsweredLateTest, WaitPlusAnswerTimePastTheDeadline) {
  const Clock::time_point now = Clock::now();
  EXPECT_FALSE(
      AnsweredLate(now - microseconds(6000), now, microseconds(10000), microseconds(4000)));
  EXPECT_TRUE(AnsweredLate(now - microseconds(6001), now, microseconds(10000), microseconds(4000)));
  EXPECT_FALSE(AnsweredLate(now - microseconds(60000), now, microseconds(0), microseconds(4000)));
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
