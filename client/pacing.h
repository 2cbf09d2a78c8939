// Sending frames like a live capture: frame i is "captured" at
// start + i / fps on the steady clock and sent no earlier than that.
//
// Lateness: a frame's latency is the time from its capture time (its slot on
// the schedule, not the moment it was actually written, so a sender that falls
// behind shows up as latency) to the arrival of its answer. A frame is LATE
// when its answer arrives more than `late_periods` frame periods after its
// capture time: a live consumer playing at fps with that much buffering would
// have had to skip it. A frame is MISSING when no answer arrives before the
// stream ends. DROPPED = LATE + MISSING.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>

namespace retarget {

using SteadyClock = std::chrono::steady_clock;

class FrameSchedule {
 public:
  FrameSchedule(SteadyClock::time_point start, double fps, double late_periods)
      : start_(start), fps_(fps), late_periods_(late_periods) {}

  double fps() const { return fps_; }
  double period_us() const { return 1e6 / fps_; }
  // Computed from the start each time (no accumulated rounding).
  SteadyClock::time_point CaptureTime(int64_t frame) const;
  // The latest arrival of frame's answer that is not late.
  SteadyClock::time_point Deadline(int64_t frame) const;
  bool IsLate(int64_t frame, SteadyClock::time_point answered) const {
    return answered > Deadline(frame);
  }

 private:
  SteadyClock::time_point start_;
  double fps_;
  double late_periods_;
};

// Microseconds since the steady clock's epoch: the capture_time_us sent.
int64_t SteadyMicros(SteadyClock::time_point t);

// Calls send(i, capture_time) for i in [0, frames), sleeping until each
// frame's capture time first (a frame whose time has passed is sent at once,
// and the schedule does not shift). Stops early when send returns false;
// returns the number of frames sent.
int RunPaced(const FrameSchedule& schedule, int frames,
             const std::function<bool(int frame, SteadyClock::time_point capture)>& send);

}  // namespace retarget
