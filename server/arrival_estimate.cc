#include "server/arrival_estimate.h"

#include <algorithm>

namespace retarget {

ArrivalEstimate::ArrivalEstimate(std::chrono::microseconds max_before_read,
                                 std::chrono::microseconds window)
    : max_before_read_(std::max(max_before_read, std::chrono::microseconds(0))),
      half_window_(std::max(window / 2, std::chrono::microseconds(1))) {}

ArrivalEstimate::Clock::time_point ArrivalEstimate::Arrived(Clock::time_point read,
                                                            int64_t capture_us) {
  if (capture_us <= 0 || capture_us == last_capture_us_) return read;
  if (capture_us < last_capture_us_) {
    // The client's clock went back (restarted, or set): the delays remembered
    // were on the old clock.
    current_least_us_ = previous_least_us_ = kNone;
  }
  last_capture_us_ = capture_us;
  const int64_t read_us =
      std::chrono::duration_cast<std::chrono::microseconds>(read.time_since_epoch()).count();
  // read_us >= 0 (the clock counts from boot) and capture_us > 0: no overflow.
  const int64_t delay_us = read_us - capture_us;
  if (current_least_us_ == kNone || read - current_start_ >= half_window_) {
    // A new half-window; the one ending is kept while its frames are within a window.
    const bool recent = current_least_us_ != kNone && read - current_start_ < 2 * half_window_;
    previous_least_us_ = recent ? current_least_us_ : kNone;
    current_least_us_ = delay_us;
    current_start_ = read;
  } else {
    current_least_us_ = std::min(current_least_us_, delay_us);
  }
  // >= 0, and below the time between this read and the least one's (both
  // clocks advance), so the difference cannot overflow.
  const int64_t excess_us = delay_us - std::min(current_least_us_, previous_least_us_);
  return read - std::min(std::chrono::microseconds(excess_us), max_before_read_);
}

}  // namespace retarget
