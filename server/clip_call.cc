#include "server/clip_call.h"

#include <utility>

namespace retarget {

ClipCall::ClipCall(grpc::CallbackServerContext* context, std::function<void(ClipCall*)> on_done)
    : context_(context), on_done_(std::move(on_done)) {}

void ClipCall::FinishWith(const grpc::Status& status) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    finishing_ = true;
    finished_at_ = Clock::now();
  }
  Finish(status);
}

void ClipCall::OnDone() {
  on_done_(this);
  {
    std::unique_lock<std::mutex> lock(mu_);
    done_ = true;
    // A cancel on the sweeper's thread still uses the context: wait for it
    // (a cancel that runs this inline, on its own thread, is not waited for).
    if (cancelling_ && canceller_ != std::this_thread::get_id()) {
      cancelled_.wait(lock, [this] { return !cancelling_; });
    }
  }
  Release();
}

bool ClipCall::ClaimStalled(Clock::time_point now, std::chrono::milliseconds timeout) {
  std::lock_guard<std::mutex> lock(mu_);
  if (!finishing_ || claimed_ || done_ || now - finished_at_ < timeout) return false;
  claimed_ = true;
  references_.fetch_add(1);
  return true;
}

void ClipCall::CancelClaimed(const grpc::Status& /*status*/) {
  bool cancel = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!done_) {
      cancelling_ = true;
      canceller_ = std::this_thread::get_id();
      cancel = true;
    }
  }
  if (cancel) {
    context_->TryCancel();
    {
      std::lock_guard<std::mutex> lock(mu_);
      cancelling_ = false;
    }
    cancelled_.notify_all();
  }
  Release();
}

void ClipCall::Release() {
  if (references_.fetch_sub(1) == 1) delete this;
}

}  // namespace retarget
