// When a live stream's frames arrived, estimated from the capture times its
// client stamps them with (Frame.capture_time_us), for the overload policy
// (queue_policy.h). A frame's read is not its arrival: while the inference
// thread steps, the transport's threads (SCHED_BATCH, thread_policy.h) do not
// preempt it, so frames that arrive during a step are read when it ends, and
// under overload the transport itself falls behind. Counted from the read,
// such a frame looks younger than it is and the policy answers it late.
//
// The client's clock is not ours, but the difference (read - capture) is the
// clocks' offset plus the frame's delay; its least value over a recent window
// is the offset plus the least delay (a frame read as soon as it came). A
// frame's delay beyond that least one was spent before its read, so its
// arrival is its read minus that excess. The window is finite so that the
// estimate follows a client clock that drifts from ours (tens of ppm: about
// a millisecond over the window) or jumps. Absent, zero or repeated capture
// times give no estimate: the frame arrived at its read, as before; a capture
// time below the last one (a client that restarted its clock) forgets the
// delays remembered and starts afresh from that frame. The excess is clamped to
// `max_before_read` so a wrong clock makes a frame look at most that much
// older: a stream whose frames all look late still has at least every other
// frame answered (PlanTurn holds a late newest frame at most every other turn
// and never skips it without a successor).
#pragma once

#include <chrono>
#include <cstdint>

namespace retarget {

class ArrivalEstimate {
 public:
  using Clock = std::chrono::steady_clock;

  // How long a least delay is remembered: between window/2 and window.
  static constexpr std::chrono::seconds kDefaultWindow{20};

  explicit ArrivalEstimate(std::chrono::microseconds max_before_read,
                           std::chrono::microseconds window = kDefaultWindow);

  // The frame read at `read`, captured at `capture_us` on the client's clock:
  // when it arrived (never after `read`, never more than max_before_read
  // before it). Frames must be given in the order they were read.
  Clock::time_point Arrived(Clock::time_point read, int64_t capture_us);

 private:
  std::chrono::microseconds max_before_read_;
  std::chrono::microseconds half_window_;
  int64_t last_capture_us_ = 0;  // 0: none yet
  // The least (read - capture) of the current half-window and of the one
  // before it (kNone when it holds no frame).
  static constexpr int64_t kNone = INT64_MAX;
  int64_t current_least_us_ = kNone;
  int64_t previous_least_us_ = kNone;
  Clock::time_point current_start_;
};

}  // namespace retarget
