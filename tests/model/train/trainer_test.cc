#include "model/train/trainer.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "model/checkpoint/checkpoint_store.h"
#include "model/nn/checkpoint_io.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

std::string MixamoDir() { return testing::UnpackedDataDir() + "/mixamo"; }

// A tiny run over 2 characters and 3 motions (one of them a validation motion).
TrainingConfig TinyConfig() {
  TrainingConfig config;
  config.model_name = "tiny";
  config.network.hidden_size = 16;
  config.network.layers = 1;
  config.batch_size = 2;
  config.window = 30;
  config.steps = 3;
  config.characters = {"Aj", "BigVegas"};
  config.motions = {"Baseball Pitching", "Body Jab Cross", "Idle"};
  config.fps = 30;
  config.device = "cpu";
  config.checkpoint_interval = 100;
  config.log_interval = 1;
  config.validation_windows = 4;
  return config;
}

TEST(TrainTrainerTest, MissingDataFolder) {
  std::ostringstream out, err;
  auto trainer =
      Trainer::Create(TinyConfig(), {"/nonexistent/mixamo", testing::MakeTempDir()}, &out, &err);
  ASSERT_FALSE(trainer.ok());
  EXPECT_EQ(trainer.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(trainer.status().message(), HasSubstr("/nonexistent/mixamo"));
}

// A config names a device by spelling alone (it loads on any machine); the
// trainer is what refuses a GPU this machine does not have, before any data is read.
TEST(TrainTrainerTest, UnavailableGpuIsRefusedBeforeTheData) {
  TrainingConfig config = TinyConfig();
  config.device = "cuda:999";
  ASSERT_TRUE(config.Validate().ok());
  std::ostringstream out, err;
  auto trainer =
      Trainer::Create(config, {"/nonexistent/mixamo", testing::MakeTempDir()}, &out, &err);
  ASSERT_FALSE(trainer.ok());
  EXPECT_EQ(trainer.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(trainer.status().message(), HasSubstr("cuda:999"));
}

TEST(TrainTrainerTest, UnknownCharacter) {
  REQUIRE_UNPACKED_DATA();
  TrainingConfig config = TinyConfig();
  config.characters = {"Aj", "Nobody"};
  std::ostringstream out, err;
  auto trainer = Trainer::Create(config, {MixamoDir(), testing::MakeTempDir()}, &out, &err);
  ASSERT_FALSE(trainer.ok());
  EXPECT_EQ(trainer.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(trainer.status().message(), HasSubstr("unknown character 'Nobody'"));
}

TEST(TrainTrainerTest, EmptyTrainingSet) {
  REQUIRE_UNPACKED_DATA();
  TrainingConfig config = TinyConfig();
  config.motions = {"Idle"};  // a validation motion: nothing left to train on
  std::ostringstream out, err;
  auto trainer = Trainer::Create(config, {MixamoDir(), testing::MakeTempDir()}, &out, &err);
  ASSERT_FALSE(trainer.ok());
  EXPECT_THAT(trainer.status().message(), HasSubstr("empty training set"));

  config = TinyConfig();
  config.held_out_motions = config.motions;
  trainer = Trainer::Create(config, {MixamoDir(), testing::MakeTempDir()}, &out, &err);
  ASSERT_FALSE(trainer.ok());
}

TEST(TrainTrainerTest, FormatProgress) {
  EXPECT_EQ(FormatProgress(1200, 6000, 3.1, {{"cycle", 0.123}, {"adversarial", 0.693}}, 8),
            "step 1200/6000 [#.......] 3.1 steps/s ETA 25:48 cycle 0.123 adv 0.693");
}

void ExpectFiniteLog(const std::string& path, int64_t last_step) {
  std::ifstream in(path);
  ASSERT_TRUE(in) << path;
  std::string line;
  int64_t step = -1;
  int lines = 0;
  while (std::getline(in, line)) {
    nlohmann::json j = nlohmann::json::parse(line);
    step = j.at("step").get<int64_t>();
    if (j.contains("cycle")) {
      ++lines;
      for (const char* key : {"cycle", "adversarial", "identity", "twist", "smoothing", "total",
                              "discriminator", "steps_per_s"}) {
        ASSERT_TRUE(j.contains(key)) << line;
        EXPECT_TRUE(std::isfinite(j.at(key).get<double>())) << line;
      }
    }
  }
  EXPECT_GT(lines, 0);
  EXPECT_EQ(step, last_step);
}

TEST(TrainTrainerTest, TrainsWritesAVersionAndResumes) {
  REQUIRE_UNPACKED_DATA();
  const std::string models = testing::MakeTempDir();
  TrainingConfig config = TinyConfig();
  {
    std::ostringstream out, err;
    auto trainer = Trainer::Create(config, {MixamoDir(), models}, &out, &err);
    ASSERT_TRUE(trainer.ok()) << trainer.status();
    EXPECT_FALSE((*trainer)->resumed());
    EXPECT_GT((*trainer)->training_clip_count(), 0);
    EXPECT_GT((*trainer)->validation_clip_count(), 0);
    absl::StatusOr<std::string> dir = (*trainer)->Run();
    ASSERT_TRUE(dir.ok()) << dir.status();
    EXPECT_EQ(*dir, models + "/tiny/1");
    EXPECT_EQ((*trainer)->step(), 3);
    EXPECT_THAT(err.str(), HasSubstr("step 3/3 ["));
  }
  absl::StatusOr<LoadedCheckpoint> checkpoint = ReadCheckpoint(models + "/tiny/1");
  ASSERT_TRUE(checkpoint.ok()) << checkpoint.status();
  const Manifest& m = checkpoint->manifest;
  EXPECT_EQ(m.variant, "nkn");
  EXPECT_EQ(m.training_step, 3);
  EXPECT_TRUE(m.source.any);
  EXPECT_TRUE(m.target.any);
  EXPECT_EQ(m.network_config.at("hidden_size"), 16);
  EXPECT_EQ(m.data.at("characters"), (nlohmann::json{"Aj", "BigVegas"}));
  EXPECT_EQ(m.data.at("joint_map"), "auto");
  EXPECT_GT(m.validation_scores.at("windows").get<int>(), 0);
  EXPECT_TRUE(std::isfinite(m.validation_scores.at("position_mse").get<double>()));
  EXPECT_TRUE(std::isfinite(m.validation_scores.at("velocity_mse").get<double>()));
  EXPECT_TRUE(fs::exists(models + "/tiny/1/" + kTrainingStateFile));
  EXPECT_TRUE(LoadNetworkCheckpoint(models + "/tiny/1").ok());
  ExpectFiniteLog(models + "/tiny/" + kTrainLogFile, 3);

  // "Killed" after step 3: a second run to 5 steps continues from there.
  config.steps = 5;
  std::ostringstream out, err;
  auto trainer = Trainer::Create(config, {MixamoDir(), models}, &out, &err);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  EXPECT_TRUE((*trainer)->resumed());
  EXPECT_EQ((*trainer)->step(), 3);
  EXPECT_THAT(out.str(), HasSubstr("resumed from " + models + "/tiny/1 at step 3"));
  absl::StatusOr<std::string> dir = (*trainer)->Run();
  ASSERT_TRUE(dir.ok()) << dir.status();
  EXPECT_EQ(*dir, models + "/tiny/2");
  EXPECT_EQ((*trainer)->step(), 5);
  EXPECT_THAT(err.str(), ::testing::Not(HasSubstr("step 1/5")));
  EXPECT_THAT(err.str(), HasSubstr("step 4/5"));
  absl::StatusOr<LoadedCheckpoint> second = ReadCheckpoint(models + "/tiny/2");
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(second->manifest.training_step, 5);
  ExpectFiniteLog(models + "/tiny/" + kTrainLogFile, 5);

  // Resuming a finished model does nothing; another network size is refused.
  auto done = Trainer::Create(config, {MixamoDir(), models}, &out, &err);
  ASSERT_TRUE(done.ok()) << done.status();
  ASSERT_TRUE((*done)->Run().ok());
  EXPECT_EQ(*ListVersions(models, "tiny"), (std::vector<int64_t>{1, 2}));
  config.network.hidden_size = 32;
  auto other = Trainer::Create(config, {MixamoDir(), models}, &out, &err);
  ASSERT_FALSE(other.ok());
  EXPECT_THAT(other.status().message(), HasSubstr("cannot resume"));
}

// The residual variant with the paired term: the paired loss is measured
// (Aj and BigVegas share every motion), the checkpoint says "residual" and
// records the feature settings the server needs, and training lowers the
// validation error of a fresh model.
TEST(TrainTrainerTest, ResidualVariantTrainsOnPairs) {
  REQUIRE_UNPACKED_DATA();
  const std::string models = testing::MakeTempDir();
  TrainingConfig config = TinyConfig();
  config.network.variant = kResidualVariant;
  config.network.corrected_joints = {"Hips", "LeftUpLeg", "LeftLeg", "LeftFoot"};
  config.paired_weight = 1.0;
  config.trajectory_weight = 1.0;
  config.cycle_weight = 0.0;
  config.adversarial_weight = 0.0;
  config.same_skeleton_probability = 0.0;
  config.learning_rate = 1e-3;
  config.batch_size = 4;
  config.steps = 12;
  std::ostringstream out, err;
  auto trainer = Trainer::Create(config, {MixamoDir(), models}, &out, &err);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  const ValidationScores before = (*trainer)->Validate();
  double paired_sum = 0.0, trajectory_sum = 0.0;
  for (int i = 0; i < 12; ++i) {
    auto terms = (*trainer)->TrainStep();
    ASSERT_TRUE(terms.ok()) << terms.status();
    for (const auto& [name, value] : *terms) {
      if (name == "paired") paired_sum += value;
      if (name == "trajectory") trajectory_sum += value;
      if (name == "cycle") {
        EXPECT_EQ(value, 0.0);  // skipped
      }
    }
  }
  EXPECT_GT(paired_sum, 0.0);
  EXPECT_GT(trajectory_sum, 0.0);
  const ValidationScores after = (*trainer)->Validate();
  EXPECT_LT(after.position_mse, before.position_mse);
  absl::StatusOr<std::string> dir = (*trainer)->SaveCheckpoint(after);
  ASSERT_TRUE(dir.ok()) << dir.status();
  absl::StatusOr<LoadedCheckpoint> checkpoint = ReadCheckpoint(*dir);
  ASSERT_TRUE(checkpoint.ok()) << checkpoint.status();
  EXPECT_EQ(checkpoint->manifest.variant, "residual");
  EXPECT_EQ(checkpoint->manifest.network_config.at("variant"), "residual");
  EXPECT_EQ(checkpoint->manifest.network_config.at("corrected_joints").size(), 4u);
  EXPECT_EQ(checkpoint->manifest.data.at("fps"), 30.0);
  EXPECT_EQ(checkpoint->manifest.data.at("facing_time_constant_s"), 0.1);
  EXPECT_TRUE(LoadNetworkCheckpoint(*dir).ok());
  fs::remove_all(models);
}

TEST(TrainTrainerTest, BinaryRejectsBadConfigBeforeTraining) {
  const std::string dir = testing::MakeTempDir();
  std::ofstream(dir + "/bad.json") << R"({"n": 0})";
  const std::string command = testing::BinDir() + "/retarget-train --config " + dir +
                              "/bad.json --data " + dir + " --out " + dir + "/models > " + dir +
                              "/log.txt 2>&1";
  const int rc = std::system(command.c_str());
  EXPECT_NE(rc, 0);
  std::ifstream in(dir + "/log.txt");
  std::stringstream log;
  log << in.rdbuf();
  EXPECT_THAT(log.str(), HasSubstr("key 'n'"));
  EXPECT_THAT(log.str(), HasSubstr("bad.json"));
  EXPECT_FALSE(fs::exists(dir + "/models"));
}

}  // namespace
}  // namespace retarget
