// The overload policy of a live stream (QueuePolicy in retarget.proto). When
// frames arrive faster than the one inference thread steps them, a stream's
// frames wait; for live capture a frame several periods old is worthless, and
// a server that answers every frame in order never catches up once behind.
// So each frame has an answer deadline (a few of the stream's frame periods
// after it arrived, from its arrival as ArrivalEstimate puts it). At a
// stream's turn (PlanTurn), a frame is late when its wait so far plus the
// stream's recent time from submit to answer written passes its deadline.
// When the oldest waiting frame is late, every waiting frame but the newest
// is skipped (its features are still computed and its root travel
// integrated, as copy's: RetargetStream::SkipPending), so a stream is on time
// again the moment the load drops. When the newest is late too and the
// client sends ahead of its answers (a live source paced by its clock, not by
// the server), the newest is held for the next frame, which comes within a
// period: that one is then stepped in its place, whatever its own wait, and
// the held one skipped. A held frame is stepped when no frame follows within
// a period, the client half-closes or a reset follows it, and a client that
// waits for each answer never has a frame held, so every client still gets
// an answer. Without the hold an answered frame waited up to a period for its
// stream's turn and then a round of every stream's step and write: about
// three periods at twice the load a core carries (docs/BENCHMARKS.md, "Where
// a frame's time goes under overload").
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>

#include "retarget/v1/retarget.pb.h"

namespace retarget {

// The server's default deadline in the stream's frame periods
// (--answer-deadline-periods). Below the three after which a client counts an
// answer late (RetargetClient's late_periods) by half a period, for what the
// server cannot see (the network both ways, the client's own wake-up, the
// answer-time estimate's error); above twice a step-and-answer cycle, since a
// frame that arrived during its predecessor's cycle waits up to one cycle and
// then takes one: where a cycle is near a period (a 2 x 512 float32 network
// at batch 16 on a 2-core Zen 3, 2026-12-17), a deadline of 2 periods skipped
// frames at 4 streams of 120 fps, far from overload.
inline constexpr double kDefaultAnswerDeadlinePeriods = 2.5;

// The deadline a session's frames get: 0 = never skipped (QUEUE_POLICY_ANSWER_ALL,
// or DEFAULT on a server whose periods are 0); otherwise the periods (the
// server's; for an explicit SKIP_LATE on a server that does not skip by
// default, kDefaultAnswerDeadlinePeriods) of the session's `fps` (> 0).
std::chrono::microseconds AnswerDeadline(v1::QueuePolicy policy, double fps,
                                         double server_periods);

// Whether a frame that arrived at `arrived` would be answered after
// `deadline` when its turn is at `now` and answering takes about
// `answer_time`; never for a zero deadline.
bool AnsweredLate(std::chrono::steady_clock::time_point arrived,
                  std::chrono::steady_clock::time_point now, std::chrono::microseconds deadline,
                  std::chrono::microseconds answer_time);

// What a stream's turn does with the frames waiting for it.
struct TurnPlan {
  size_t skip = 0;    // the oldest this many are skipped
  bool hold = false;  // the next (the newest) waits for its successor instead of a step
};

// The turn at `now` of a stream with `waiting` (>= 1) frames up to the first
// reset or error, the oldest arrived at `oldest` and the newest at `newest`:
// all but the newest skipped when the oldest is AnsweredLate; the newest held
// when it is late too and `may_hold` (the client sends ahead of its answers,
// nothing but frames follows, and the stream holds no frame now and has no
// hold's alarm pending: at most one hold a period, never two turns running).
TurnPlan PlanTurn(size_t waiting, std::chrono::steady_clock::time_point oldest,
                  std::chrono::steady_clock::time_point newest,
                  std::chrono::steady_clock::time_point now, std::chrono::microseconds deadline,
                  std::chrono::microseconds answer_time, bool may_hold);

// The stream's answer time estimate after one more measured `sample`: an
// exponential average over the last few frames (weight 1/4), so one slow
// batch moves it little and a lasting change within a few frames; the first
// sample (estimate 0) is taken as it is.
std::chrono::microseconds UpdateAnswerTime(std::chrono::microseconds estimate,
                                           std::chrono::microseconds sample);

}  // namespace retarget
