// One RetargetClip call as its own reactor, so that the service knows when
// the call is done (OnDone: its answer has gone out or the call was
// cancelled), not only when the answer is handed to gRPC: an answer waiting
// to be taken holds one of the service's answer places until then, and the
// service's sweeper cancels an answer the client does not take within
// --write-timeout-s (a client that grants no flow-control window would
// otherwise hold its answer for ever). Deletes itself once done and no claim
// of the sweeper is left.
#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "server/live_call.h"

namespace retarget {

class ClipCall final : public grpc::ServerUnaryReactor, public LiveCall {
 public:
  // `on_done` runs once, in OnDone, before the call is released.
  ClipCall(grpc::CallbackServerContext* context, std::function<void(ClipCall*)> on_done);

  // Finishes the call with `status` (the answer is the response message the
  // handler was given); the write timeout counts from here.
  void FinishWith(const grpc::Status& status);

  void OnDone() override;
  void OnCancel() override {}

  // A clip has no reads: never idle.
  bool ClaimIdle(Clock::time_point, std::chrono::milliseconds) override { return false; }
  void FinishClaimed(const grpc::Status&) override {}
  // Finished more than `timeout` ago and not done: its answer waits on the client.
  bool ClaimStalled(Clock::time_point now, std::chrono::milliseconds timeout) override;
  // Cancels the call (its status is already set); OnDone follows.
  void CancelClaimed(const grpc::Status& status) override;

 private:
  ~ClipCall() override = default;
  void Release();

  grpc::CallbackServerContext* const context_;  // valid until OnDone
  const std::function<void(ClipCall*)> on_done_;
  std::mutex mu_;
  std::condition_variable cancelled_;
  bool finishing_ = false;
  Clock::time_point finished_at_;
  bool claimed_ = false;
  bool done_ = false;
  // A TryCancel in flight on `canceller_`: OnDone on another thread waits for
  // it to return before the context may go.
  bool cancelling_ = false;
  std::thread::id canceller_;
  // The call's own reference and a claim's: the last release deletes it.
  std::atomic<int> references_{1};
};

}  // namespace retarget
