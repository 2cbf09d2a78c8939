#include "server/step_batcher.h"

#include <pthread.h>
#include <time.h>

#include <algorithm>
#include <iostream>
#include <vector>

#include "model/nn/stream_retargeter.h"
#include "server/metrics.h"
#include "server/thread_policy.h"

namespace retarget {
namespace {

// This thread's CPU time: a step's own cost, whatever else shares the core.
int64_t ThreadCpuNanos() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<int64_t>(t.tv_sec) * 1000000000 + t.tv_nsec;
}

}  // namespace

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
  bool wake = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = streams_.find(model);
    if (it != streams_.end() && --it->second <= 0) streams_.erase(it);
    wake = batching_ == model && BatchComplete(model);
  }
  if (wake) cv_.notify_one();  // fewer streams completed the waiting batch
}

bool StepBatcher::BatchComplete(const RetargetModel* model) const {
  auto waiting = waiting_.find(model);
  const int frames = waiting == waiting_.end() ? 0 : waiting->second;
  auto open = streams_.find(model);
  const int open_streams = open == streams_.end() ? 0 : open->second;
  return frames >= options_.max_batch || frames >= open_streams;
}

void StepBatcher::Submit(RetargetStream* stream, Done done) {
  bool wake = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!stop_) {
      Job job;
      job.stream = stream;
      job.model = &stream->model();
      job.done = std::move(done);
      job.enqueued = Clock::now();
      ++waiting_[job.model];
      wake = idle_ || (batching_ == job.model && BatchComplete(job.model));
      queue_.push_back(std::move(job));
      done = nullptr;
    }
  }
  if (done) {
    done(absl::CancelledError("server is shutting down"));
    return;
  }
  if (wake) cv_.notify_one();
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
  // This thread owns the cores for inference (cpu_threads.h: torch's OpenMP
  // setting is per thread, OpenBLAS's per process).
  ApplyCpuThreads(options_.threads);
  pthread_setname_np(pthread_self(), "inference");
  // The step preempts the transport's wake-ups (thread_policy.h), whatever
  // policy the thread that started the server runs under.
  if (absl::Status status = SetThisThreadsPolicy(ThreadPolicy::kOther); !status.ok()) {
    std::cerr << "retarget-server: the inference thread: " << status.message() << "\n";
  }
  const auto max_wait = std::chrono::microseconds(options_.max_wait_us);
  std::vector<RetargetStream*> streams;  // reused
  std::unique_lock<std::mutex> lock(mu_);
  while (true) {
    idle_ = true;
    cv_.wait(lock, [this] { return stop_ || !queue_.empty(); });
    idle_ = false;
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
    batching_ = model;
    cv_.wait_until(lock, deadline, [&] { return stop_ || BatchComplete(model); });
    batching_ = nullptr;
    std::vector<Job> batch;
    for (auto it = queue_.begin();
         it != queue_.end() && static_cast<int>(batch.size()) < options_.max_batch;) {
      if (!it->slice && it->model == model) {
        batch.push_back(std::move(*it));
        it = queue_.erase(it);
        if (--waiting_[model] <= 0) waiting_.erase(model);
      } else {
        ++it;
      }
    }
    lock.unlock();

    const Clock::time_point start = Clock::now();
    const int64_t start_cpu_ns = ThreadCpuNanos();
    streams.clear();
    for (const Job& job : batch) streams.push_back(job.stream);
    const absl::Status status = StepStreams(*model, streams);
    const Clock::time_point end = Clock::now();
    if (metrics_ != nullptr) {
      metrics_->step_cpu_ns.fetch_add(ThreadCpuNanos() - start_cpu_ns);
      metrics_->batch_size.Observe(static_cast<double>(streams.size()));
      metrics_->compute_latency_us.Observe(
          std::chrono::duration<double, std::micro>(end - start).count());
      for (const Job& job : batch) {
        metrics_->queue_latency_us.Observe(
            std::chrono::duration<double, std::micro>(start - job.enqueued).count());
      }
    }
    for (Job& job : batch) job.done(status);
    lock.lock();
  }
}

}  // namespace retarget
