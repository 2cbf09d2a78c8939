#include "server/step_batcher.h"

#include <algorithm>
#include <vector>

#include <torch/torch.h>

#include "model/nn/stream_retargeter.h"
#include "server/metrics.h"

namespace retarget {

StepBatcher::StepBatcher(StepBatcherOptions options, Metrics* metrics)
    : options_(options), metrics_(metrics) {
  thread_ = std::thread([this] { Run(); });
}

StepBatcher::~StepBatcher() { Stop(); }

void StepBatcher::AddStream(const RetargetModel* model) {
  std::lock_guard<std::mutex> lock(mu_);
  ++streams_[model];
}

void StepBatcher::RemoveStream(const RetargetModel* model) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = streams_.find(model);
    if (it != streams_.end() && --it->second <= 0) streams_.erase(it);
  }
  cv_.notify_all();  // fewer streams may complete a waiting batch
}

void StepBatcher::Submit(RetargetStream* stream, Motion frame, Done done) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!stop_) {
      Job job;
      job.stream = stream;
      job.model = &stream->model();
      job.frame = std::move(frame);
      job.done = std::move(done);
      job.enqueued = Clock::now();
      queue_.push_back(std::move(job));
      done = nullptr;
    }
  }
  if (done) {
    done(absl::CancelledError("server is shutting down"));
    return;
  }
  cv_.notify_all();
}

void StepBatcher::PostSliced(Slice slice) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    Job job;
    job.slice = std::move(slice);
    job.enqueued = Clock::now();
    queue_.push_back(std::move(job));
  }
  cv_.notify_all();
}

void StepBatcher::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void StepBatcher::Run() {
  // This thread owns the cores for inference; BLAS threads under it.
  torch::set_num_threads(1);
  const auto max_wait = std::chrono::microseconds(options_.max_wait_us);
  std::unique_lock<std::mutex> lock(mu_);
  while (true) {
    cv_.wait(lock, [this] { return stop_ || !queue_.empty(); });
    if (queue_.empty()) break;  // stopped and drained
    if (queue_.front().slice) {
      Job job = std::move(queue_.front());
      queue_.pop_front();
      lock.unlock();
      const bool finished = job.slice();
      lock.lock();
      // Behind the frames that came in during the slice: they go first.
      if (!finished) queue_.push_back(std::move(job));
      continue;
    }
    // Batch the oldest frame's model: wait until full, all its streams have a
    // frame, or the oldest frame's wait reaches the bound.
    const RetargetModel* model = queue_.front().model;
    const Clock::time_point deadline = queue_.front().enqueued + max_wait;
    auto ready = [&] {
      if (stop_) return true;
      int waiting = 0;
      for (const Job& job : queue_) waiting += job.model == model && !job.slice;
      auto open = streams_.find(model);
      const int open_streams = open == streams_.end() ? 0 : open->second;
      return waiting >= options_.max_batch || waiting >= open_streams;
    };
    cv_.wait_until(lock, deadline, ready);
    std::vector<Job> batch;
    for (auto it = queue_.begin();
         it != queue_.end() && static_cast<int>(batch.size()) < options_.max_batch;) {
      if (!it->slice && it->model == model) {
        batch.push_back(std::move(*it));
        it = queue_.erase(it);
      } else {
        ++it;
      }
    }
    lock.unlock();

    const Clock::time_point start = Clock::now();
    std::vector<RetargetStream*> streams;
    std::vector<size_t> stepped;
    for (size_t i = 0; i < batch.size(); ++i) {
      absl::Status prepared = batch[i].stream->Prepare(batch[i].frame, 0);
      if (!prepared.ok()) {
        batch[i].done(prepared);
        batch[i].done = nullptr;
        continue;
      }
      streams.push_back(batch[i].stream);
      stepped.push_back(i);
    }
    absl::Status status = absl::OkStatus();
    if (!streams.empty()) status = StepStreams(streams.front()->model(), streams);
    const Clock::time_point end = Clock::now();
    if (metrics_ != nullptr && !streams.empty()) {
      metrics_->batch_size.Observe(static_cast<double>(streams.size()));
      metrics_->compute_latency_us.Observe(
          std::chrono::duration<double, std::micro>(end - start).count());
      for (const size_t i : stepped) {
        metrics_->queue_latency_us.Observe(
            std::chrono::duration<double, std::micro>(start - batch[i].enqueued).count());
      }
    }
    for (const size_t i : stepped) batch[i].done(status);
    lock.lock();
  }
}

}  // namespace retarget
