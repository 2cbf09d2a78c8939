// Tests of client/pacing.cc: the schedule, lateness and the paced loop.
#include "client/pacing.h"

#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace retarget {
namespace {

// Bounds: the schedule is arithmetic on steady_clock durations (nanoseconds),
// each capture time start + i / fps rounded once to the nanosecond (1e-9 s;
// 1e-6 s after 1.2 million frames shows nothing accumulates); the period's
// 1e-3 us is its printing. The sending tests' bounds are time on a shared
// machine (scheduling), not arithmetic, and are generous on purpose.

using std::chrono::microseconds;
using std::chrono::milliseconds;

TEST(ClientPacing, ScheduleFromStart) {
  const SteadyClock::time_point start{};
  const FrameSchedule schedule(start, 120.0, 3.0);
  EXPECT_EQ(schedule.CaptureTime(0), start);
  EXPECT_NEAR(std::chrono::duration<double>(schedule.CaptureTime(120) - start).count(), 1.0, 1e-9);
  EXPECT_NEAR(std::chrono::duration<double>(schedule.CaptureTime(1200000) - start).count(), 10000.0,
              1e-6);  // no accumulated drift
  EXPECT_NEAR(schedule.period_us(), 8333.333, 1e-3);
}

TEST(ClientPacing, LateAfterNPeriods) {
  const SteadyClock::time_point start{};
  const FrameSchedule schedule(start, 100.0, 3.0);  // 10 ms periods, late after 30 ms
  const auto capture = schedule.CaptureTime(5);     // 50 ms
  EXPECT_FALSE(schedule.IsLate(5, capture + milliseconds(1)));
  EXPECT_FALSE(schedule.IsLate(5, capture + milliseconds(30)));
  EXPECT_TRUE(schedule.IsLate(5, capture + milliseconds(30) + microseconds(1)));
  EXPECT_EQ(schedule.Deadline(5), start + milliseconds(80));
}

TEST(ClientPacing, SendsAtTheFrameRate) {
  const double fps = 200.0;
  const int frames = 40;  // 195 ms of schedule
  const FrameSchedule schedule(SteadyClock::now(), fps, 3.0);
  std::vector<SteadyClock::time_point> sent;
  const int count = RunPaced(schedule, frames, [&](int i, SteadyClock::time_point capture) {
    EXPECT_EQ(capture, schedule.CaptureTime(i));
    sent.push_back(SteadyClock::now());
    return true;
  });
  EXPECT_EQ(count, frames);
  ASSERT_EQ(sent.size(), static_cast<size_t>(frames));
  for (int i = 0; i < frames; ++i) EXPECT_GE(sent[i], schedule.CaptureTime(i)) << i;
  const double total = std::chrono::duration<double>(sent.back() - sent.front()).count();
  EXPECT_GE(total, (frames - 1) / fps);
  // Generous: on two shared cores a parallel test can stall this one for a few
  // hundred ms (measured once at +0.2 s under ctest -j2).
  EXPECT_LT(total, (frames - 1) / fps + 0.5);
}

TEST(ClientPacing, FallingBehindDoesNotShiftTheSchedule) {
  const FrameSchedule schedule(SteadyClock::now(), 100.0, 3.0);
  std::vector<SteadyClock::time_point> sent;
  RunPaced(schedule, 6, [&](int i, SteadyClock::time_point) {
    sent.push_back(SteadyClock::now());
    if (i == 0) std::this_thread::sleep_for(milliseconds(35));  // frames 1..3 are now due
    return true;
  });
  ASSERT_EQ(sent.size(), 6u);
  // Frames 1-3 go out back to back (paced they would be 20 ms apart: 8 ms is room for a
  // loaded machine); frame 5 still waits for its own slot (50 ms).
  EXPECT_LT(sent[3] - sent[1], milliseconds(8));
  EXPECT_GE(sent[5], schedule.CaptureTime(5));
}

TEST(ClientPacing, StopsWhenSendFails) {
  const FrameSchedule schedule(SteadyClock::now(), 1000.0, 3.0);
  EXPECT_EQ(RunPaced(schedule, 10, [](int i, SteadyClock::time_point) { return i < 4; }), 4);
}

}  // namespace
}  // namespace retarget
