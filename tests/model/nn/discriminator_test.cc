#include "model/nn/discriminator.h"

#include <gtest/gtest.h>

#include "tests/float_bounds.h"

namespace retarget {
namespace {

class DiscriminatorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::set_num_threads(1);
    torch::manual_seed(3);
  }
};

TEST_F(DiscriminatorTest, InputIsFrameDifferencesAndVelocity) {
  torch::Tensor p = torch::randn({2, 5, 22, 3});
  torch::Tensor v = torch::randn({2, 5, 4});
  torch::Tensor x = DiscriminatorInput(p, v);
  ASSERT_EQ(x.sizes(), torch::IntArrayRef({2, 4, 70}));
  EXPECT_TRUE(torch::allclose(x[1][2].slice(0, 0, 66), (p[1][3] - p[1][2]).flatten()));
  EXPECT_TRUE(torch::allclose(x[1][2].slice(0, 66, 70), v[1][3]));
  EXPECT_THROW(DiscriminatorInput(p.slice(1, 0, 1), v.slice(1, 0, 1)), c10::Error);
}

TEST_F(DiscriminatorTest, OutputShapesForTrainingAndTestWindows) {
  Discriminator d;
  for (const auto& [frames, positions] :
       std::vector<std::pair<int64_t, int64_t>>{{60, 4}, {120, 8}, {2, 1}, {7, 1}, {30, 2}}) {
    torch::Tensor p = torch::randn({3, frames, 22, 3});
    torch::Tensor v = torch::randn({3, frames, 4});
    torch::Tensor s = torch::randn({3, 66});
    torch::Tensor logits = d->Score(p, v, s);
    EXPECT_EQ(logits.sizes(), torch::IntArrayRef({3, positions})) << frames;
    EXPECT_EQ(d->OutputLength(frames - 1), positions) << frames;
    EXPECT_TRUE(torch::isfinite(logits).all().item<bool>());
  }
  EXPECT_THROW(d->forward(torch::randn({1, 10, 69}), torch::randn({1, 66})), c10::Error);
  EXPECT_THROW(d->forward(torch::randn({2, 10, 70}), torch::randn({1, 66})), c10::Error);
}

TEST_F(DiscriminatorTest, SkeletonChangesTheScore) {
  Discriminator d;
  torch::Tensor x = torch::randn({1, 59, 70});
  torch::Tensor a = d->forward(x, torch::zeros({1, 66}));
  torch::Tensor b = d->forward(x, torch::ones({1, 66}));
  // Ignoring s would give the same numbers to the bit; it moves them by ~0.1.
  EXPECT_GT((a - b).abs().max().item<double>(), 1e-6);
}

TEST_F(DiscriminatorTest, GradientReachesGeneratorOutputsAndSkeleton) {
  Discriminator d;
  torch::Tensor p = torch::randn({2, 60, 22, 3}).requires_grad_(true);
  torch::Tensor v = torch::randn({2, 60, 4}).requires_grad_(true);
  torch::Tensor s = torch::randn({2, 66}).requires_grad_(true);
  GeneratorAdversarialLoss(d->Score(p, v, s)).backward();
  for (const torch::Tensor& t : {p, v, s}) {
    ASSERT_TRUE(t.grad().defined());
    EXPECT_TRUE(torch::isfinite(t.grad()).all().item<bool>());
    EXPECT_GT(t.grad().abs().sum().item<double>(), 0.0);
  }
  // v_0 is not part of the input.
  EXPECT_EQ(v.grad().select(1, 0).abs().sum().item<double>(), 0.0);
  for (const auto& param : d->parameters()) {
    ASSERT_TRUE(param.grad().defined());
  }
}

TEST_F(DiscriminatorTest, AdversarialLossValues) {
  // Logit 0 is probability 1/2 either way: log 2 per term. Float32 means of
  // 16 terms against the double formula (SumBound: a mean in any order is
  // within (n + 4) u of it; for the two means of 2 log 2, 1.6e-6, above the
  // 1e-6 that was here). Measured 3.8e-9, log 2's own rounding.
  torch::Tensor zeros = torch::zeros({4, 4});
  EXPECT_NEAR(DiscriminatorLoss(zeros, zeros).item<double>(), 2 * std::log(2.0),
              2 * testing::SumBound(16, std::log(2.0)));
  EXPECT_NEAR(GeneratorAdversarialLoss(zeros).item<double>(), std::log(2.0),
              testing::SumBound(16, std::log(2.0)));
  // Confident and right: near 0; large logits stay finite. The exact loss is
  // 2 log(1 + e^-50) = 3.9e-22, which float32 gives as that or as 0.
  torch::Tensor big = torch::full({4, 4}, 50.0);
  EXPECT_NEAR(DiscriminatorLoss(big, -big).item<double>(), 0.0, 1e-21);
  EXPECT_NEAR(GeneratorAdversarialLoss(-big).item<double>(), 50.0, testing::SumBound(16, 50.0));
}

TEST_F(DiscriminatorTest, LearnsToSeparateTwoToyDistributions) {
  Discriminator d;
  torch::optim::Adam optimizer(d->parameters(),
                               torch::optim::AdamOptions(1e-3).betas({0.5, 0.999}));
  torch::Tensor s = torch::randn({1, 66}).expand({8, 66});
  auto sample = [](double speed) {
    // Real: joints drift at +speed per frame; fake: at -speed; both noisy.
    torch::Tensor t = torch::arange(60, torch::kFloat).reshape({1, 60, 1, 1});
    torch::Tensor p = t * speed + 0.1 * torch::randn({8, 60, 22, 3});
    torch::Tensor v = torch::randn({8, 60, 4}) * 0.1 + speed;
    return std::make_pair(p, v);
  };
  double first = 0, last = 0;
  for (int step = 0; step < 30; ++step) {
    auto [pr, vr] = sample(0.05);
    auto [pf, vf] = sample(-0.05);
    torch::Tensor loss = DiscriminatorLoss(d->Score(pr, vr, s), d->Score(pf, vf, s));
    optimizer.zero_grad();
    loss.backward();
    optimizer.step();
    if (step == 0) first = loss.item<double>();
    last = loss.item<double>();
  }
  // Learning thresholds, not rounding: an untrained discriminator is near
  // chance (its logits are small: 0.3 of loss is a logit gap of ~0.6;
  // measured 0.02), and 30 steps separate the two drifts (measured: the loss
  // falls 1,000-fold, the mean probabilities reach 0.9996 and 0.0002).
  EXPECT_NEAR(first, 2 * std::log(2.0), 0.3);
  EXPECT_LT(last, 0.5 * first);
  torch::NoGradGuard no_grad;
  auto [pr, vr] = sample(0.05);
  auto [pf, vf] = sample(-0.05);
  EXPECT_GT(torch::sigmoid(d->Score(pr, vr, s)).mean().item<double>(), 0.7);
  EXPECT_LT(torch::sigmoid(d->Score(pf, vf, s)).mean().item<double>(), 0.3);
}

}  // namespace
}  // namespace retarget
