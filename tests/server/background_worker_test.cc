#include "server/background_worker.h"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <future>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace retarget {
namespace {

int ThisThreadsNice() { return getpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid))); }

TEST(BackgroundWorkerTest, RunsJobsInOrderOnOneThreadAtItsNiceValue) {
  const int own = ThisThreadsNice();
  BackgroundWorker worker("test-worker", 7);
  std::vector<int> order;
  std::vector<std::thread::id> threads;
  std::promise<int> nice;
  for (int i = 0; i < 5; ++i) {
    worker.Post([&, i] {
      order.push_back(i);
      threads.push_back(std::this_thread::get_id());
      if (i == 4) nice.set_value(ThisThreadsNice());
    });
  }
  // Only ever lowered: a process already above 7 keeps its own.
  EXPECT_EQ(nice.get_future().get(), std::max(own, 7));
  EXPECT_EQ(order, (std::vector<int>{0, 1, 2, 3, 4}));
  for (const std::thread::id& id : threads) {
    EXPECT_EQ(id, threads[0]);
    EXPECT_NE(id, std::this_thread::get_id());
  }
  EXPECT_EQ(ThisThreadsNice(), own) << "the poster's priority must not change";
}

TEST(BackgroundWorkerTest, DestructionRunsWhatIsQueuedFirst) {
  std::atomic<int> done{0};
  {
    BackgroundWorker worker("test-worker", 0);
    worker.Post([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      ++done;
    });
    for (int i = 0; i < 99; ++i) worker.Post([&] { ++done; });
  }
  EXPECT_EQ(done.load(), 100);
}

}  // namespace
}  // namespace retarget
