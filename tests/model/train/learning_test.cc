// Learning checks of the training set-up (issue: "the seed's network must
// learn"): a network that cannot overfit a handful of windows has a defect in
// its features, normalisation, quaternion output, FK or root integration, or
// in how the losses are put together. Procedural data, CPU, seconds each;
// `ctest -R Overfits` runs them.
#include <cmath>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "model/core/canonical_skeleton.h"
#include "model/train/trainer.h"
#include "tests/model/train/procedural_dataset.h"

namespace retarget {
namespace {

constexpr int kWindow = 60;

TrainingConfig SmallConfig(const std::vector<std::string>& characters) {
  TrainingConfig config;
  config.model_name = "learning";
  config.network.hidden_size = 64;
  config.network.layers = 1;
  config.network.dropout = 0.0;
  // The CPU configs' learning rate (the paper's 1e-4 is for 50,000 steps).
  config.learning_rate = 1e-3;
  config.warmup_steps = 50;
  config.batch_size = 8;
  config.window = kWindow;
  config.characters = characters;
  config.fps = 30;
  config.device = "cpu";
  config.checkpoint_interval = 1000000;
  config.log_interval = 1000000;
  config.validation_windows = 0;
  return config;
}

std::unique_ptr<Trainer> MakeTrainer(const TrainingConfig& config, const std::string& data) {
  std::ostringstream out, err;
  absl::StatusOr<std::unique_ptr<Trainer>> trainer =
      Trainer::Create(config, {data, testing::MakeTempDir()}, &out, &err);
  EXPECT_TRUE(trainer.ok()) << trainer.status();
  return trainer.ok() ? *std::move(trainer) : nullptr;
}

double Term(const std::vector<std::pair<std::string, double>>& terms, const std::string& name) {
  for (const auto& [n, value] : terms) {
    if (n == name) return value;
  }
  ADD_FAILURE() << "no term " << name;
  return NAN;
}

// The A = B branch alone (every sample A = B, no adversary) on one 60-frame
// window: the output must come to reproduce its input.
TEST(OverfitsTest, IdentityBranchOverfitsOneWindow) {
  const std::string data =
      testing::WriteProceduralDataset({"average"}, {"walk", "squat"}, kWindow, 30, {"squat"});
  ASSERT_FALSE(data.empty());
  TrainingConfig config = SmallConfig({"average"});
  config.same_skeleton_probability = 1.0;
  config.adversarial_weight = 0.0;
  config.cycle_weight = 0.0;  // the A = B term alone
  std::unique_ptr<Trainer> trainer = MakeTrainer(config, data);
  ASSERT_NE(trainer, nullptr);
  const std::vector<Trainer::ScoredWindow> windows = trainer->TrainingWindowsOf(0, 0);
  ASSERT_EQ(windows.size(), 1u);
  const ValidationScores before = trainer->ScoreWindows(windows);
  for (int step = 0; step < 300; ++step) {
    absl::StatusOr<std::vector<std::pair<std::string, double>>> terms = trainer->TrainStep();
    ASSERT_TRUE(terms.ok()) << terms.status();
    ASSERT_EQ(Term(*terms, "same_fraction"), 1.0);
  }
  const ValidationScores after = trainer->ScoreWindows(windows);
  std::cerr << "position MSE " << before.position_mse << " -> " << after.position_mse
            << ", velocity MSE " << before.velocity_mse << " -> " << after.velocity_mse << "\n";
  EXPECT_LT(after.position_mse, before.position_mse / 10)
      << "position MSE " << before.position_mse << " -> " << after.position_mse;
  // The untrained root velocity is the normalisation mean, which here is this
  // very clip's: its error starts at v's own variance, so halving it means the
  // within-clip variation was learned.
  EXPECT_LT(after.velocity_mse, before.velocity_mse / 2)
      << "velocity MSE " << before.velocity_mse << " -> " << after.velocity_mse;
}

// The full loss (cycle, adversarial, A = B, twist, smoothing) on 8 windows: two
// bodies, four motions. Training is unpaired, but the procedural motions are
// true pairs, so the A -> B error against B's own clip must fall too.
TEST(OverfitsTest, FullLossOverfitsEightWindows) {
  const std::string data = testing::WriteProceduralDataset(
      {"average", "short_legs"}, {"walk", "squat", "wave", "jump", "turn"}, kWindow, 30, {"turn"});
  ASSERT_FALSE(data.empty());
  std::unique_ptr<Trainer> trainer = MakeTrainer(SmallConfig({"average", "short_legs"}), data);
  ASSERT_NE(trainer, nullptr);
  std::vector<Trainer::ScoredWindow> windows = trainer->TrainingWindowsOf(0, 1);
  for (const Trainer::ScoredWindow& w : trainer->TrainingWindowsOf(1, 0)) windows.push_back(w);
  ASSERT_EQ(windows.size(), 8u);
  const ValidationScores before = trainer->ScoreWindows(windows);
  double first_cycle = 0.0, last_cycle = 0.0;
  constexpr int kSteps = 200;
  for (int step = 0; step < kSteps; ++step) {
    absl::StatusOr<std::vector<std::pair<std::string, double>>> terms = trainer->TrainStep();
    ASSERT_TRUE(terms.ok()) << terms.status();
    if (step < 10) first_cycle += Term(*terms, "cycle") / 10;
    if (step >= kSteps - 10) last_cycle += Term(*terms, "cycle") / 10;
  }
  const ValidationScores after = trainer->ScoreWindows(windows);
  std::cerr << "cycle loss " << first_cycle << " -> " << last_cycle << ", A -> B position MSE "
            << before.position_mse << " -> " << after.position_mse << "\n";
  EXPECT_LT(last_cycle, first_cycle / 10) << "cycle loss " << first_cycle << " -> " << last_cycle;
  EXPECT_LT(after.position_mse, before.position_mse / 10)
      << "A -> B position MSE " << before.position_mse << " -> " << after.position_mse;
}

// Before any training the output is a pose: unit quaternions, finite root, and
// FK's joints at the target skeleton's bone lengths.
TEST(OverfitsTest, UntrainedNetworkGivesValidPoses) {
  const std::string data = testing::WriteProceduralDataset(
      {"average", "child"}, {"walk", "jump"}, kWindow, 30, {"jump"});
  ASSERT_FALSE(data.empty());
  std::unique_ptr<Trainer> trainer = MakeTrainer(SmallConfig({"average", "child"}), data);
  ASSERT_NE(trainer, nullptr);
  const Dataset& dataset = trainer->dataset();
  const int a = dataset.Find("average", "walk"), b = dataset.Find("child", "walk");
  ASSERT_GE(a, 0);
  ASSERT_GE(b, 0);
  torch::NoGradGuard no_grad;
  trainer->network()->eval();
  auto tensor = [](const std::vector<float>& values, std::vector<int64_t> shape) {
    return torch::from_blob(const_cast<float*>(values.data()), shape, torch::kFloat).clone();
  };
  const int frames = dataset.clips[a].frame_count;
  const torch::Tensor x = tensor(dataset.clips[a].features.x, {1, frames, kFrameFeatureSize});
  const torch::Tensor s_a = tensor(dataset.clips[a].features.s, {1, kPoseFeatureSize});
  const torch::Tensor s_b = tensor(dataset.clips[b].features.s, {1, kPoseFeatureSize});
  const NknOutput out = trainer->network()->Forward(x, s_a, s_b, EncoderPass::kWholeSequence);
  // |q| after dividing by the norm: a few float32 roundings of values near 1
  // (2^-24 each), far inside 1e-5.
  const torch::Tensor norms = out.rotations.norm(2, -1);
  EXPECT_LT((norms - 1).abs().max().item<double>(), 1e-5);
  EXPECT_TRUE(torch::isfinite(out.velocity).all().item<bool>());
  EXPECT_TRUE(torch::isfinite(out.height).all().item<bool>());
  EXPECT_TRUE(torch::isfinite(out.positions).all().item<bool>());
  // Bone lengths of the output equal the target rest's (s holds each joint's
  // rest offset from its parent): rotations cannot stretch a bone. Bound: a
  // bone is the difference of two float32 positions of up to ~200 cm (rounding
  // ~2e-5 cm each) plus its rotated offset (a few roundings of 2^-24 of
  // <= 60 cm): ~1e-4 cm at worst, 1e-3 leaves a factor 10.
  const torch::Tensor offsets = s_b.view({kCanonicalJointCount, 3});
  for (int j = 1; j < kCanonicalJointCount; ++j) {
    const int parent = kCanonicalParents[j];
    const double length = offsets[j].norm().item<double>();
    const torch::Tensor bone =
        (out.positions.select(2, j) - out.positions.select(2, parent)).norm(2, -1);
    EXPECT_LT((bone - length).abs().max().item<double>(), 1e-3)
        << kCanonicalNames[j];
  }
}

}  // namespace
}  // namespace retarget
