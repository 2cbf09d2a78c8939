#include "client/pacing.h"

#include <thread>

namespace retarget {

SteadyClock::time_point FrameSchedule::CaptureTime(int64_t frame) const {
  return start_ + std::chrono::duration_cast<SteadyClock::duration>(
                      std::chrono::duration<double>(static_cast<double>(frame) / fps_));
}

SteadyClock::time_point FrameSchedule::Deadline(int64_t frame) const {
  return CaptureTime(frame) + std::chrono::duration_cast<SteadyClock::duration>(
                                  std::chrono::duration<double>(late_periods_ / fps_));
}

int64_t SteadyMicros(SteadyClock::time_point t) {
  return std::chrono::duration_cast<std::chrono::microseconds>(t.time_since_epoch()).count();
}

int RunPaced(const FrameSchedule& schedule, int frames,
             const std::function<bool(int, SteadyClock::time_point)>& send) {
  for (int i = 0; i < frames; ++i) {
    const SteadyClock::time_point capture = schedule.CaptureTime(i);
    std::this_thread::sleep_until(capture);
    if (!send(i, capture)) return i;
  }
  return frames;
}

}  // namespace retarget
