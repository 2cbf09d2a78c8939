// One thread that runs posted jobs in order at a nice value of its own
// (Linux: per thread), for work the server must do but that should take the
// core only when the streams' steps and the gRPC threads leave it.
// Stream opens run here: an open (the skeletons' checks, joint maps, the
// network's conditioning) costs ~1.5 ms of CPU for two Mixamo characters, and
// when 48 performers opened at once on the gRPC thread every frame the server
// skipped (193 of 43,824) fell in those first 0.5 s (docs/BENCHMARKS.md).
// RetargetClip's opens run here too.
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

namespace retarget {

class BackgroundWorker {
 public:
  // `nice`: 0 to 19, the thread's nice value (only ever lowered below the
  // process's; a failure to set it is reported on stderr, the thread runs on).
  // `name`: the thread's name (15 characters at most are kept).
  BackgroundWorker(const std::string& name, int nice);
  // Runs every job already posted, then joins.
  ~BackgroundWorker();
  BackgroundWorker(const BackgroundWorker&) = delete;
  BackgroundWorker& operator=(const BackgroundWorker&) = delete;

  // Runs `job` on the thread after those posted before it.
  void Post(std::function<void()> job);

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> jobs_;  // guarded by mu_
  bool stop_ = false;                       // guarded by mu_
  std::thread thread_;
};

}  // namespace retarget
