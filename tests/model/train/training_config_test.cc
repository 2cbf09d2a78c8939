#include "model/train/training_config.h"

#include <fstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/test_data.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;

std::string WriteFile(const std::string& text) {
  const std::string path = testing::MakeTempDir() + "/config.json";
  std::ofstream(path) << text;
  return path;
}

absl::Status LoadError(const std::string& text, std::string* path) {
  *path = WriteFile(text);
  return LoadTrainingConfig(*path).status();
}

TEST(TrainConfigTest, DefaultsAreThePapersAndValid) {
  TrainingConfig config;
  EXPECT_TRUE(config.Validate().ok());
  EXPECT_EQ(config.network.hidden_size, 512);
  EXPECT_EQ(config.network.layers, 2);
  EXPECT_EQ(config.steps, 50000);
  EXPECT_DOUBLE_EQ(config.same_skeleton_probability, 0.2);
  EXPECT_DOUBLE_EQ(config.adversarial_weight, 0.001);
  EXPECT_EQ(config.weighted_joints.size(), 6u);
  // NKN's code: summed per-frame errors, discriminator gated at 0.3.
  EXPECT_EQ(config.loss_reduction, "frame");
  EXPECT_DOUBLE_EQ(config.discriminator_margin, 0.3);
}

// The A = B branch needs no second body: one character is enough when every
// sample is A = B, and not otherwise.
TEST(TrainConfigTest, OneCharacterOnlyWhenEverySampleIsAEqualsB) {
  absl::StatusOr<TrainingConfig> one = TrainingConfigFromJson(
      nlohmann::json{{"characters", {"Aj"}}, {"same_skeleton_probability", 1.0}}, "x.json");
  EXPECT_TRUE(one.ok()) << one.status();
  absl::StatusOr<TrainingConfig> mixed = TrainingConfigFromJson(
      nlohmann::json{{"characters", {"Aj"}}, {"same_skeleton_probability", 0.9}}, "x.json");
  EXPECT_FALSE(mixed.ok());
}

TEST(TrainConfigTest, ParsesEveryKeyAndRoundTrips) {
  TrainingConfig config;
  config.model_name = "small-1";
  config.network.hidden_size = 64;
  config.learning_rate = 3e-4;
  config.n = 1.0;
  config.weighted_joints = {"Hips", "Head"};
  config.characters = {"Aj", "BigVegas", "Kaya"};
  config.held_out_characters = {"Kaya"};
  config.held_out_motions = {"Walk"};
  config.seed = 7;
  config.device = "cpu";
  config.same_skeleton_draw = "batch";
  config.loss_reduction = "element";
  config.discriminator_margin = 0.0;
  config.learning_rate_decay_step = 9000;
  config.learning_rate_decay_factor = 0.25;
  const std::string path = WriteFile(TrainingConfigToJson(config).dump(2));
  absl::StatusOr<TrainingConfig> loaded = LoadTrainingConfig(path);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(TrainingConfigToJson(*loaded), TrainingConfigToJson(config));
  EXPECT_EQ(loaded->TrainingCharacters(), (std::vector<std::string>{"Aj", "BigVegas"}));
}

TEST(TrainConfigTest, LearningRateWarmsUpThenDecays) {
  TrainingConfig config;
  config.learning_rate = 1e-3;
  EXPECT_EQ(config.LearningRateAt(0), 1e-3);  // neither: the paper's constant rate
  EXPECT_EQ(config.LearningRateAt(50000), 1e-3);
  config.warmup_steps = 100;
  config.learning_rate_decay_step = 9000;
  EXPECT_DOUBLE_EQ(config.LearningRateAt(0), 1e-5);  // 1 / 100 of the rate on step 0
  EXPECT_DOUBLE_EQ(config.LearningRateAt(49), 5e-4);
  EXPECT_EQ(config.LearningRateAt(99), 1e-3);
  EXPECT_EQ(config.LearningRateAt(8999), 1e-3);
  EXPECT_DOUBLE_EQ(config.LearningRateAt(9000), 1e-4);  // the default factor, 0.1
  EXPECT_DOUBLE_EQ(config.LearningRateAt(20000), 1e-4);
}

TEST(TrainConfigTest, AbsentKeysKeepDefaults) {
  absl::StatusOr<TrainingConfig> config =
      TrainingConfigFromJson(nlohmann::json{{"hidden_size", 16}}, "x.json");
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->network.hidden_size, 16);
  EXPECT_EQ(config->batch_size, 16);
}

TEST(TrainConfigTest, UnknownKeyNamesKeyAndFile) {
  std::string path;
  absl::Status s = LoadError(R"({"hidden_size": 16, "hiden": 3})", &path);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("'hiden'"));
  EXPECT_THAT(s.message(), HasSubstr(path));
}

TEST(TrainConfigTest, BadTypeNamesKeyAndFile) {
  std::string path;
  absl::Status s = LoadError(R"({"hidden_size": "big"})", &path);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("'hidden_size'"));
  EXPECT_THAT(s.message(), HasSubstr(path));
  s = LoadError(R"({"characters": ["Aj", 3]})", &path);
  EXPECT_THAT(s.message(), HasSubstr("'characters'"));
  s = LoadError(R"({"seed": -1})", &path);
  EXPECT_THAT(s.message(), HasSubstr("'seed'"));
  s = LoadError(R"({"steps": 1.5})", &path);
  EXPECT_THAT(s.message(), HasSubstr("'steps'"));
}

// The keys the residual variant's configs add: each bad value names its key.
TEST(TrainConfigTest, VariantAndLossWeightErrorsNameTheKey) {
  std::string path;
  absl::Status s = LoadError(R"({"variant": "transformer"})", &path);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("'variant'"));
  s = LoadError(R"({"paired_weight": -1})", &path);
  EXPECT_THAT(s.message(), HasSubstr("'paired_weight'"));
  s = LoadError(R"({"cycle_weight": -1})", &path);
  EXPECT_THAT(s.message(), HasSubstr("'cycle_weight'"));
  // Neither the cycle nor the pairs: nothing ties the output to the input.
  s = LoadError(R"({"cycle_weight": 0, "paired_weight": 0})", &path);
  EXPECT_THAT(s.message(), HasSubstr("nothing ties the output"));
  s = LoadError(R"({"trajectory_weight": 1})", &path);  // paired_weight defaults to 0
  EXPECT_THAT(s.message(), HasSubstr("'trajectory_weight'"));
  s = LoadError(R"({"corrected_joints": ["LeftLeg"]})", &path);  // variant defaults to nkn
  EXPECT_THAT(s.message(), HasSubstr("'corrected_joints'"));
  s = LoadError(R"({"variant": "residual", "corrected_joints": ["Knee"]})", &path);
  EXPECT_THAT(s.message(), HasSubstr("'Knee'"));
  absl::StatusOr<TrainingConfig> ok = TrainingConfigFromJson(
      nlohmann::json{{"variant", "residual"}, {"cycle_weight", 0}, {"paired_weight", 1}}, "x");
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_TRUE(ok->network.residual());
}

TEST(TrainConfigTest, NBelowOneIsAnError) {
  std::string path;
  absl::Status s = LoadError(R"({"n": 0.5})", &path);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("'n'"));
  EXPECT_THAT(s.message(), HasSubstr(path));
  EXPECT_TRUE(TrainingConfigFromJson(nlohmann::json{{"n", 1}}, "x").ok());
}

TEST(TrainConfigTest, UnknownJointInWeightedJoints) {
  std::string path;
  absl::Status s = LoadError(R"({"weighted_joints": ["Hips", "Tail"]})", &path);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("'weighted_joints'"));
  EXPECT_THAT(s.message(), HasSubstr("'Tail'"));
}

TEST(TrainConfigTest, BadValuesNameTheirKey) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"({"model_name": "../x"})", "model_name"},
      {R"({"hidden_size": 0})", "hidden_size"},
      {R"({"dropout": 1.5})", "dropout"},
      {R"({"learning_rate": 0})", "learning_rate"},
      {R"({"adam_beta1": 1})", "adam_beta1"},
      {R"({"grad_clip": -1})", "grad_clip"},
      {R"({"batch_size": 0})", "batch_size"},
      {R"({"window": 1})", "window"},
      {R"({"steps": 0})", "steps"},
      {R"({"lambda": -1})", "lambda"},
      {R"({"same_skeleton_probability": 1.2})", "same_skeleton_probability"},
      {R"({"held_out_characters": ["Nobody"]})", "held_out_characters"},
      {R"({"characters": ["Aj"]})", "characters"},
      {R"({"loss_reduction": "sum"})", "loss_reduction"},
      {R"({"warmup_steps": -1})", "warmup_steps"},
      {R"({"learning_rate_decay_step": -5})", "learning_rate_decay_step"},
      {R"({"learning_rate_decay_factor": 0})", "learning_rate_decay_factor"},
      {R"({"learning_rate_decay_factor": 2})", "learning_rate_decay_factor"},
      {R"({"same_skeleton_draw": "step"})", "same_skeleton_draw"},
      {R"({"discriminator_margin": 1})", "discriminator_margin"},
      {R"({"discriminator_margin": -0.1})", "discriminator_margin"},
      {R"({"characters": ["Aj", "Aj"]})", "characters"},
      {R"({"fps": -30})", "fps"},
      {R"({"device": "tpu"})", "device"},
      {R"({"device": "cuda:x"})", "device"},
      {R"({"checkpoint_interval": 0})", "checkpoint_interval"},
      {R"({"log_interval": 0})", "log_interval"},
      {R"({"threads": 0})", "threads"},
  };
  for (const auto& [text, key] : cases) {
    std::string path;
    absl::Status s = LoadError(text, &path);
    EXPECT_FALSE(s.ok()) << text;
    EXPECT_THAT(s.message(), HasSubstr("'" + key + "'")) << text;
    EXPECT_THAT(s.message(), HasSubstr(path)) << text;
  }
}

TEST(TrainConfigTest, MissingFileAndMalformedJson) {
  EXPECT_EQ(LoadTrainingConfig("/nonexistent/config.json").status().code(),
            absl::StatusCode::kNotFound);
  std::string path;
  absl::Status s = LoadError("{\"hidden_size\": ", &path);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr(path));
  s = LoadError("[1, 2]", &path);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
}

TEST(TrainConfigTest, ShippedConfigsAreValid) {
  for (const char* name : {"paper.json", "cpu.json"}) {
    const std::string path = std::string(RETARGET_SOURCE_DIR) + "/configs/" + name;
    absl::StatusOr<TrainingConfig> config = LoadTrainingConfig(path);
    EXPECT_TRUE(config.ok()) << path << ": " << config.status();
  }
}

}  // namespace
}  // namespace retarget
