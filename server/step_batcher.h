// The one inference thread of the server. Frames from all open streams of one
// model version are stepped together (StepStreams) as one batch of at most
// max_batch, each stream keeping its own recurrent state. A batch is stepped
// when it is full, when every open stream of the version has a frame waiting,
// or when its oldest frame has waited max_wait_us, so a stream alone never
// waits for company longer than the bound. Frames arrive prepared (features
// computed on the caller's thread, RetargetStream::Prepare), so this thread
// only steps. Submit wakes it only when that can start a batch (it was idle,
// or the batch it waits for is now complete), not once per frame.
// Long work (a whole clip) runs here too, but one short slice at a time, each
// slice queued behind the frames that arrived meanwhile, so open streams keep
// flowing while a clip is stepped.
// Completions run on this thread; they must not block (the reactors just
// StartWrite).
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <thread>

#include "absl/status/status.h"
#include "model/nn/cpu_threads.h"

namespace retarget {

class Metrics;
class RetargetModel;
class RetargetStream;

struct StepBatcherOptions {
  int max_batch = 64;
  // The longest a frame waits for company. 1,000 since the transport runs
  // SCHED_BATCH (thread_policy.h): the frames that arrive during a step are
  // read together once it ends, so under load this wait, counted from their
  // read, set the whole cycle; 2,000 added ~1-1.7 ms to p50 at 48 streams
  // (docs/BENCHMARKS.md, "The transport's threads under SCHED_BATCH").
  int64_t max_wait_us = 1000;
  CpuThreads threads = DefaultServingThreads();
};

class StepBatcher {
 public:
  using Clock = std::chrono::steady_clock;
  using Done = std::function<void(absl::Status)>;
  // Does one bounded piece of long work; true when the work is finished.
  using Slice = std::function<bool()>;

  StepBatcher(StepBatcherOptions options, Metrics* metrics);
  ~StepBatcher();  // Stop()

  // Open streams per model version: a batch is complete when all have a frame.
  void AddStream(const RetargetModel* model);
  void RemoveStream(const RetargetModel* model);

  // Steps `stream` (its input already prepared: stream->has_pending()) with
  // the next batch of its model, then calls done(status); stream->output()
  // holds the result when ok. The stream must stay alive and untouched until
  // done runs. After Stop: done(Cancelled).
  void Submit(RetargetStream* stream, Done done);
  // Runs `slice` on the inference thread between batches, again (at the back
  // of the queue) until it returns true. Slices posted before Stop still run
  // to the end.
  void PostSliced(Slice slice);

  // Finishes the work queued so far, then joins the thread.
  void Stop();

 private:
  struct Job {
    RetargetStream* stream = nullptr;
    const RetargetModel* model = nullptr;
    Done done;
    Slice slice;  // a PostSliced() job when set
    Clock::time_point enqueued;
  };

  void Run();
  // Whether the batch of `model` may be stepped now (guarded by mu_).
  bool BatchComplete(const RetargetModel* model) const;

  const StepBatcherOptions options_;
  Metrics* const metrics_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Job> queue_;                        // guarded by mu_
  std::map<const RetargetModel*, int> streams_;  // guarded by mu_
  std::map<const RetargetModel*, int> waiting_;  // frames queued per model, guarded by mu_
  // What Run waits for, guarded by mu_: idle_ (any job), else the batch of
  // batching_ (nullptr while it steps).
  bool idle_ = false;
  const RetargetModel* batching_ = nullptr;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace retarget
