// What the service's sweeper (RetargeterService::SweepIdle) asks of every call
// it watches: a Stream's or a stage's reactor (live_reactor.h) and a
// RetargetClip's (clip_call.h).
#pragma once

#include <chrono>

#include <grpcpp/grpcpp.h>

namespace retarget {

class LiveCall {
 public:
  using Clock = std::chrono::steady_clock;
  virtual ~LiveCall() = default;
  // Claims the finish of a call idle in a read (nothing of it waiting or in
  // flight) for `timeout`.
  virtual bool ClaimIdle(Clock::time_point now, std::chrono::milliseconds timeout) = 0;
  virtual void FinishClaimed(const grpc::Status& status) = 0;
  // Claims the finish of a call whose answer has waited in a write for
  // `timeout` (the client does not read).
  virtual bool ClaimStalled(Clock::time_point now, std::chrono::milliseconds timeout) = 0;
  virtual void CancelClaimed(const grpc::Status& status) = 0;
};

}  // namespace retarget
