#include "server/background_worker.h"

#include <pthread.h>

#include <utility>

#include <torch/torch.h>

#include "server/thread_policy.h"

namespace retarget {

BackgroundWorker::BackgroundWorker(const std::string& name, int nice) {
  thread_ = std::thread([this, name, nice] {
    // One intra-op thread: the jobs run LibTorch ops on a few numbers.
    torch::set_num_threads(1);
    pthread_setname_np(pthread_self(), name.substr(0, 15).c_str());
    LowerThisThreadsPriority(name + " thread", nice);
    std::unique_lock<std::mutex> lock(mu_);
    while (true) {
      cv_.wait(lock, [this] { return stop_ || !jobs_.empty(); });
      if (jobs_.empty()) return;  // stopped and drained
      std::function<void()> job = std::move(jobs_.front());
      jobs_.pop_front();
      lock.unlock();
      job();
      lock.lock();
    }
  });
}

BackgroundWorker::~BackgroundWorker() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void BackgroundWorker::Post(std::function<void()> job) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    jobs_.push_back(std::move(job));
  }
  cv_.notify_one();
}

}  // namespace retarget
