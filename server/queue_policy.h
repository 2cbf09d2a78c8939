// The overload policy of a live stream (QueuePolicy in retarget.proto). When
// frames arrive faster than the one inference thread steps them, a stream's
// frames wait; for live capture a frame several periods old is worthless, and
// a server that answers every frame in order never catches up once behind.
// So at a stream's turn, when its oldest waiting frame has waited longer than
// the bound, every waiting frame but the newest is skipped (its features are
// still computed and its root travel still integrated, as copy's: see
// RetargetStream::SkipPending), and the newest is stepped. Answered frames
// then lag by at most the bound plus one step, and a stream is on time again
// the moment the load drops.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>

#include "absl/types/span.h"
#include "retarget/v1/retarget.pb.h"

namespace retarget {

// The server's default bound, in the stream's frame periods
// (--max-queue-delay-periods): two, so ordinary jitter (a batch that took a
// little longer) skips nothing.
inline constexpr double kDefaultMaxQueueDelayPeriods = 2.0;

// The bound a session's frames get: 0 = never skipped (QUEUE_POLICY_ANSWER_ALL,
// or DEFAULT on a server whose periods are 0); otherwise the periods (the
// server's; for an explicit SKIP_LATE on a server that does not skip by
// default, kDefaultMaxQueueDelayPeriods) of the session's `fps` (> 0).
std::chrono::microseconds QueueDelayBound(v1::QueuePolicy policy, double fps,
                                          double server_periods);

// How many of a stream's waiting frames (their receipt times, oldest first) to
// skip at its turn at `now`: all but the newest when the oldest has waited
// longer than `bound`, else none; none for a zero bound.
size_t FramesToSkip(absl::Span<const std::chrono::steady_clock::time_point> received,
                    std::chrono::steady_clock::time_point now, std::chrono::microseconds bound);

}  // namespace retarget
