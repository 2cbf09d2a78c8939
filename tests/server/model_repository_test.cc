// The model repository on its own (the server tests drive it through the
// server): the loader thread's priority.
#include "server/model_repository.h"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <mutex>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "tests/model/nn/stream_test_util.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;

// The nice value of this process's thread named `name` (/proc/self/task/*:
// comm, and field 19 of stat), or -100 when there is none.
int NiceOfThread(const std::string& name) {
  for (const auto& task : fs::directory_iterator("/proc/self/task")) {
    std::ifstream comm(task.path() / "comm");
    std::string thread_name;
    std::getline(comm, thread_name);
    if (thread_name != name) continue;
    std::ifstream stat(task.path() / "stat");
    std::string text((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
    // After "pid (comm) ": fields 3.. ; nice is field 19.
    std::istringstream fields(text.substr(text.rfind(')') + 2));
    std::string field;
    for (int i = 3; i <= 19 && fields >> field; ++i) {
      if (i == 19) return std::stoi(field);
    }
  }
  return -100;
}

TEST(ModelRepositoryTest, TheLoaderRunsAtItsNiceValueBelowTheServersThreads) {
  const std::string dir = testing::MakeTempDir();
  ASSERT_TRUE(testing::SaveTinyModel(dir, "tiny").ok());
  const int own = getpriority(PRIO_PROCESS, 0);
  for (const int nice : {10, 0}) {
    ModelRepositoryOptions options;
    options.models_dir = dir;
    options.device = "cpu";
    options.loader_nice = nice;
    absl::StatusOr<std::unique_ptr<ModelRepository>> repository = ModelRepository::Create(options);
    ASSERT_TRUE(repository.ok()) << repository.status();
    (*repository)->Start();
    int seen = -100;
    for (int i = 0; i < 200 && seen == -100; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      seen = NiceOfThread("model-loader");
    }
    // Only ever lower than the process's own priority: 0 keeps it.
    EXPECT_EQ(seen, std::max(own, nice)) << "loader_nice " << nice;
    (*repository)->Stop();
  }
  fs::remove_all(dir);
}

// A shutdown does not wait for the versions still to be loaded (each a read, a
// SHA-256 and a check): once one load has finished, Stop returns after the one in
// progress. Before the loader looked at stop between loads, all 20 were loaded.
TEST(ModelRepositoryTest, StopDoesNotWaitForTheLoadsStillToCome) {
  const std::string dir = testing::MakeTempDir();
  constexpr int kVersions = 20;
  for (int version = 1; version <= kVersions; ++version) {
    ASSERT_TRUE(testing::SaveTinyModel(dir, "tiny", 7, version).ok());
  }
  ModelRepositoryOptions options;
  options.models_dir = dir;
  options.device = "cpu";
  options.precision = "fp32";
  absl::StatusOr<std::unique_ptr<ModelRepository>> repository = ModelRepository::Create(options);
  ASSERT_TRUE(repository.ok()) << repository.status();
  std::mutex mu;
  std::condition_variable loaded;
  int attempts = 0;
  (*repository)->set_load_listener([&](const std::string&, int64_t, bool) {
    std::lock_guard<std::mutex> lock(mu);
    ++attempts;
    loaded.notify_all();
  });
  (*repository)->Start();
  {
    std::unique_lock<std::mutex> lock(mu);
    ASSERT_TRUE(loaded.wait_for(lock, std::chrono::seconds(30), [&] { return attempts > 0; }));
  }
  (*repository)->Stop();
  std::lock_guard<std::mutex> lock(mu);
  EXPECT_LT(attempts, kVersions / 2) << "loads attempted before Stop returned";
  fs::remove_all(dir);
}

// A version whose folder does not change after a failed load (a transient
// failure) is tried again after a backoff that doubles, and the failure it
// reports (ListModels says it to any client) names no server path.
TEST(ModelRepositoryTest, AFailedVersionIsRetriedAfterABackoffAndNamesNoServerPath) {
  const std::string dir = testing::MakeTempDir();
  ASSERT_TRUE(testing::SaveTinyModel(dir, "tiny", 7, 1).ok());
  std::ofstream(dir + "/tiny/1/weights.pt", std::ios::trunc) << "not the weights";
  ModelRepositoryOptions options;
  options.models_dir = dir;
  options.device = "cpu";
  options.precision = "fp32";
  options.poll_interval = std::chrono::milliseconds(20);
  options.failed_retry = std::chrono::milliseconds(100);
  absl::StatusOr<std::unique_ptr<ModelRepository>> repository = ModelRepository::Create(options);
  ASSERT_TRUE(repository.ok()) << repository.status();
  std::mutex mu;
  std::condition_variable loaded;
  std::vector<std::chrono::steady_clock::time_point> failures;
  (*repository)->set_load_listener([&](const std::string&, int64_t, bool ok) {
    std::lock_guard<std::mutex> lock(mu);
    if (!ok) failures.push_back(std::chrono::steady_clock::now());
    loaded.notify_all();
  });
  (*repository)->Start();
  {
    std::unique_lock<std::mutex> lock(mu);
    ASSERT_TRUE(loaded.wait_for(lock, std::chrono::seconds(30), [&] { return failures.size() >= 3; }));
    // 100 ms, then 200 ms, after the failures before them (and a poll period).
    EXPECT_GE(failures[1] - failures[0], std::chrono::milliseconds(100));
    EXPECT_GE(failures[2] - failures[1], std::chrono::milliseconds(200));
  }
  (*repository)->Stop();
  const std::vector<ModelInfo> models = (*repository)->List();
  ASSERT_EQ(models.size(), 1u);
  ASSERT_EQ(models[0].versions.size(), 1u);
  const std::string reason = models[0].versions[0].failure_reason;
  EXPECT_FALSE(reason.empty());
  EXPECT_EQ(reason.find(dir), std::string::npos) << reason;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace retarget
