// Faults of a training job, on the real `retarget-train`: SIGKILL at random
// points (a checkpoint every step, so many kills land inside a write) and a
// full disk. Neither may leave a version the server would load half-written,
// and a killed run resumes. The full disk is the child's file-size limit
// (RLIMIT_FSIZE, SIGXFSZ ignored, so writes fail with EFBIG as they would with
// ENOSPC): mounting a small tmpfs needs privileges a test does not have.
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/checkpoint/checkpoint_store.h"
#include "model/nn/checkpoint_io.h"
#include "tests/model/train/procedural_dataset.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;
using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;

// A tiny model that checkpoints every step, for `steps` steps.
std::string WriteConfig(const std::string& dir, int steps) {
  const std::string path = dir + "/config.json";
  std::ofstream(path) << R"({"model_name": "faults", "hidden_size": 8, "layers": 1,
    "batch_size": 2, "window": 8, "steps": )"
                      << steps << R"(, "checkpoint_interval": 1, "log_interval": 1,
    "characters": ["average", "tall"], "validation_windows": 1, "validation_window": 8})";
  return path;
}

// Starts retarget-train (output into `log`); `file_size_limit` > 0 caps every
// file it writes at that many bytes.
pid_t StartTrainer(const std::string& config, const std::string& data, const std::string& models,
                   const std::string& log, rlim_t file_size_limit = 0) {
  const std::string binary = std::string(RETARGET_BIN_DIR) + "/retarget-train";
  const pid_t pid = fork();
  if (pid == 0) {
    if (file_size_limit > 0) {
      signal(SIGXFSZ, SIG_IGN);  // kept across exec: writes past the limit fail instead
      const rlimit limit{file_size_limit, file_size_limit};
      setrlimit(RLIMIT_FSIZE, &limit);
    }
    if (freopen(log.c_str(), "w", stdout) == nullptr || dup2(fileno(stdout), 2) < 0) _exit(126);
    execl(binary.c_str(), binary.c_str(), "--config", config.c_str(), "--data", data.c_str(),
          "--out", models.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// Every version the store lists reads back whole (manifest, size, SHA-256) and
// loads as a network, as the server would load it. Returns how many there are.
int ExpectEveryListedVersionLoads(const std::string& models) {
  absl::StatusOr<std::vector<int64_t>> versions = ListVersions(models, "faults");
  if (!versions.ok()) return 0;  // no model folder yet
  for (int64_t version : *versions) {
    const std::string dir = models + "/faults/" + std::to_string(version);
    absl::StatusOr<LoadedNetwork> loaded = LoadNetworkCheckpoint(dir, torch::kCPU);
    EXPECT_TRUE(loaded.ok()) << dir << ": " << loaded.status();
  }
  return static_cast<int>(versions->size());
}

// A procedural dataset of two bodies and a fresh folder for the models and the log.
struct FaultRun {
  std::string data =
      testing::WriteProceduralDataset({"average", "tall"}, {"walk", "squat"}, 40, 30.0, {"squat"});
  std::string dir = testing::MakeTempDir();
  std::string models = dir + "/models";
  std::string log = dir + "/train.log";
  FaultRun() { fs::create_directories(models); }
};

TEST(TrainFaultsTest, KilledAtRandomPointsNeverLeavesAHalfWrittenVersionAndResumes) {
  const FaultRun run;
  ASSERT_FALSE(run.data.empty());
  const std::string &data = run.data, &dir = run.dir, &models = run.models, &log = run.log;
  const std::string config = WriteConfig(dir, 1000000);

  // How long the first checkpoint takes to appear: the kills fall from then on,
  // over the next 0.3 s (tens of steps, each writing a version).
  const Clock::time_point start = Clock::now();
  pid_t pid = StartTrainer(config, data, models, log);
  while (!fs::exists(models + "/faults/1") && Clock::now() - start < std::chrono::seconds(60)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const auto first_checkpoint = Clock::now() - start;
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  ASSERT_TRUE(fs::exists(models + "/faults/1")) << ReadAll(log);

  std::mt19937 random(17);
  std::uniform_int_distribution<int> extra_ms(0, 300);
  int versions = 0;
  for (int kill_number = 0; kill_number < 50; ++kill_number) {
    pid = StartTrainer(config, data, models, log);
    std::this_thread::sleep_for(first_checkpoint + std::chrono::milliseconds(extra_ms(random)));
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    // A run that ended by itself failed: a kill left something it could not resume from.
    ASSERT_TRUE(WIFSIGNALED(status)) << "kill " << kill_number << ": " << ReadAll(log);
    versions = ExpectEveryListedVersionLoads(models);
  }
  EXPECT_GT(versions, 1);

  // Resumed from the newest version, a run to two steps past it completes.
  absl::StatusOr<std::string> newest = ResolveModel(models, "faults", std::nullopt);
  ASSERT_TRUE(newest.ok()) << newest.status();
  absl::StatusOr<LoadedCheckpoint> checkpoint = ReadCheckpoint(*newest);
  ASSERT_TRUE(checkpoint.ok()) << checkpoint.status();
  const int64_t step = checkpoint->manifest.training_step;
  pid = StartTrainer(WriteConfig(dir, static_cast<int>(step) + 2), data, models, log);
  int status = 0;
  waitpid(pid, &status, 0);
  const std::string output = ReadAll(log);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << output;
  EXPECT_THAT(output, HasSubstr("from step " + std::to_string(step)));
  EXPECT_THAT(output, HasSubstr("now at step " + std::to_string(step + 2)));
}

TEST(TrainFaultsTest, FullDiskIsAClearErrorAndLeavesNoVersion) {
  const FaultRun run;
  ASSERT_FALSE(run.data.empty());
  const std::string &data = run.data, &dir = run.dir, &models = run.models, &log = run.log;
  // 16 KiB: the manifest fits, the weights do not.
  const pid_t pid = StartTrainer(WriteConfig(dir, 2), data, models, log, 16 << 10);
  int status = 0;
  waitpid(pid, &status, 0);
  const std::string output = ReadAll(log);
  ASSERT_TRUE(WIFEXITED(status)) << "the trainer crashed: " << output;
  EXPECT_NE(WEXITSTATUS(status), 0) << output;
  EXPECT_THAT(output, HasSubstr("weights.pt"));
  EXPECT_THAT(output, HasSubstr("full"));
  EXPECT_EQ(ExpectEveryListedVersionLoads(models), 0);
  // Nothing but the step log is left in the model folder (the temporary version is removed).
  std::error_code ec;
  for (const fs::directory_entry& entry : fs::directory_iterator(models + "/faults", ec)) {
    EXPECT_EQ(entry.path().filename(), "train_log.jsonl");
  }
}

}  // namespace
}  // namespace retarget
