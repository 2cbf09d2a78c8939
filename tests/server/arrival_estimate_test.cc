#include "server/arrival_estimate.h"

#include <chrono>
#include <cstdint>

#include <gtest/gtest.h>

namespace retarget {
namespace {

using std::chrono::microseconds;
using std::chrono::milliseconds;
using Clock = ArrivalEstimate::Clock;

// A client whose clock is ours minus `offset_us`, capturing a frame every
// 8,333 us (120 fps) from `start`; frame i is read `delay(i)` after its capture.
struct Client {
  Clock::time_point start = Clock::now();
  int64_t offset_us = 1'000'000'000;  // clocks need not agree at all
  Clock::time_point CapturedAt(int i) const { return start + microseconds(8333LL * i); }
  int64_t CaptureUs(int i) const {
    return std::chrono::duration_cast<microseconds>(CapturedAt(i).time_since_epoch()).count() -
           offset_us;
  }
};

TEST(ArrivalEstimateTest, AFrameReadLaterThanTheLeastDelayArrivedThatMuchBeforeItsRead) {
  ArrivalEstimate arrival(microseconds(20000));
  const Client client;
  const microseconds transit(300);
  // Frames read as they come: each arrived at its read.
  for (int i = 0; i < 10; ++i) {
    const Clock::time_point read = client.CapturedAt(i) + transit;
    EXPECT_EQ(arrival.Arrived(read, client.CaptureUs(i)), read) << i;
  }
  // One read 5 ms after it came (it waited out a step): it arrived 5 ms earlier.
  const Clock::time_point late_read = client.CapturedAt(10) + transit + milliseconds(5);
  EXPECT_EQ(arrival.Arrived(late_read, client.CaptureUs(10)), late_read - milliseconds(5));
  // Then on time again.
  const Clock::time_point read = client.CapturedAt(11) + transit;
  EXPECT_EQ(arrival.Arrived(read, client.CaptureUs(11)), read);
}

TEST(ArrivalEstimateTest, NeverPutsAnArrivalMoreThanTheBoundBeforeItsReadNorAfterIt) {
  const microseconds bound(20000);
  ArrivalEstimate arrival(bound);
  const Client client;
  arrival.Arrived(client.CapturedAt(0), client.CaptureUs(0));
  // Read 100 ms after it came: only the bound before its read.
  const Clock::time_point read = client.CapturedAt(1) + milliseconds(100);
  EXPECT_EQ(arrival.Arrived(read, client.CaptureUs(1)), read - bound);
  // A frame with a lower delay than any before: the new least, at its read.
  const Clock::time_point early = client.CapturedAt(2) - microseconds(50);
  EXPECT_EQ(arrival.Arrived(early, client.CaptureUs(2)), early);
  // A zero bound: every frame at its read.
  ArrivalEstimate zero_bound(microseconds(0));
  zero_bound.Arrived(client.CapturedAt(0), client.CaptureUs(0));
  EXPECT_EQ(zero_bound.Arrived(read, client.CaptureUs(1)), read);
}

TEST(ArrivalEstimateTest, CaptureTimesThatDoNotIncreaseGiveTheRead) {
  ArrivalEstimate arrival(microseconds(20000));
  const Clock::time_point now = Clock::now();
  // A client that stamps nothing (0) or a negative time.
  EXPECT_EQ(arrival.Arrived(now, 0), now);
  EXPECT_EQ(arrival.Arrived(now + milliseconds(30), 0), now + milliseconds(30));
  EXPECT_EQ(arrival.Arrived(now + milliseconds(40), -5), now + milliseconds(40));
  // The same capture time twice (a client stamping its send loop's start).
  EXPECT_EQ(arrival.Arrived(now + milliseconds(50), 1000), now + milliseconds(50));
  EXPECT_EQ(arrival.Arrived(now + milliseconds(70), 1000), now + milliseconds(70));
}

TEST(ArrivalEstimateTest, AClientClockSetBackStartsAfreshInsteadOfMakingFramesLookOld) {
  ArrivalEstimate arrival(microseconds(20000));
  Client client;
  for (int i = 0; i < 5; ++i) arrival.Arrived(client.CapturedAt(i), client.CaptureUs(i));
  // The client restarts its clock 10 s back: its delays look 10 s longer.
  client.offset_us += 10'000'000;
  for (int i = 5; i < 10; ++i) {
    const Clock::time_point read = client.CapturedAt(i);
    EXPECT_EQ(arrival.Arrived(read, client.CaptureUs(i)), read) << i;
  }
}

TEST(ArrivalEstimateTest, AClockSetBackByLessThanAFrameMakesFramesLookOlderOnlyForAWindow) {
  const milliseconds window(2000);
  ArrivalEstimate arrival(microseconds(20000), window);
  Client client;
  int i = 0;
  for (; i < 120; ++i) arrival.Arrived(client.CapturedAt(i), client.CaptureUs(i));
  // Set back 5 ms: capture times still increase, but every delay looks 5 ms
  // longer than the least remembered...
  client.offset_us += 5000;
  const int jump = i;
  Clock::time_point read = client.CapturedAt(i);
  EXPECT_EQ(arrival.Arrived(read, client.CaptureUs(i)), read - milliseconds(5));
  // ...until that least is over a window old (a window and the two frame
  // periods a half-window may start late by): then at its read again.
  for (++i; client.CapturedAt(i) - client.CapturedAt(jump) <= window + milliseconds(25); ++i) {
    arrival.Arrived(client.CapturedAt(i), client.CaptureUs(i));
  }
  read = client.CapturedAt(i);
  EXPECT_EQ(arrival.Arrived(read, client.CaptureUs(i)), read);
}

TEST(ArrivalEstimateTest, FollowsAClientClockThatDriftsFromOurs) {
  // The client's clock runs 100 ppm slow: each frame's delay is 0.83 us
  // (8,333 us x 1e-4) longer than the one before. Counted against the least delay of up to a window
  // ago, a frame on time looks at most window x drift early (here 2 s x
  // 100 ppm = 200 us), however long the stream runs.
  const milliseconds window(2000);
  ArrivalEstimate arrival(microseconds(20000), window);
  const Client client;
  int64_t worst_us = 0;
  for (int i = 0; i < 120 * 60; ++i) {  // a minute at 120 fps
    const Clock::time_point read = client.CapturedAt(i) + microseconds(i * 5 / 6);
    const int64_t early_us =
        std::chrono::duration_cast<microseconds>(read - arrival.Arrived(read, client.CaptureUs(i)))
            .count();
    worst_us = std::max(worst_us, early_us);
  }
  EXPECT_LE(worst_us, 201);
  EXPECT_GT(worst_us, 0);  // the drift is seen, and bounded
}

}  // namespace
}  // namespace retarget
