#include "model/nn/losses.h"

#include <cmath>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/canonical_skeleton.h"
#include "model/core/euler.h"
#include "model/core/features.h"
#include "model/nn/joint_weights.h"
#include "tests/float_bounds.h"

namespace retarget {
namespace {

constexpr double kPi = 3.14159265358979323846;
double Rad(double degrees) { return degrees * kPi / 180.0; }

// Unit quaternion (w, x, y, z) of `degrees` about a unit axis.
torch::Tensor AxisAngle(double ax, double ay, double az, double degrees) {
  const double h = Rad(degrees) / 2;
  return torch::tensor({std::cos(h), ax * std::sin(h), ay * std::sin(h), az * std::sin(h)},
                       torch::kFloat);
}

torch::Tensor IdentityQuats(int64_t b, int64_t t) {
  torch::Tensor q = torch::zeros({b, t, 22, 4});
  q.select(3, 0).fill_(1.0);
  return q;
}

class LossTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::set_num_threads(1);
    torch::manual_seed(7);
  }
};

TEST_F(LossTest, PositionErrorWithoutMaskIsMse) {
  torch::Tensor p = torch::randn({2, 5, 22, 3});
  torch::Tensor r = torch::randn({2, 5, 22, 3});
  const double mse = (p - r).square().mean().item<double>();
  // Two float32 means of the same 660 squares, maybe summed in other orders.
  const double bound = testing::SumBound(p.numel(), mse);
  EXPECT_NEAR(MaskedPositionError(p, r, torch::Tensor()).item<double>(), mse, bound);
  EXPECT_NEAR(MaskedPositionError(p, r, torch::ones({22})).item<double>(), mse, bound);
}

TEST_F(LossTest, MaskMultipliesEachJointsThreeCoordinates) {
  const torch::Tensor mask = JointWeightMask(JointWeightConfig{});  // n = 2
  const double m_hand = mask[kLeftHand].item<double>();
  const double m_spine = mask[kSpine].item<double>();
  torch::Tensor r = torch::zeros({1, 2, 22, 3});
  // An error of 1 on every coordinate of one joint, in both frames.
  torch::Tensor p = r.clone();
  p.select(2, kLeftHand).fill_(1.0);
  // Paper: ||M∘p - M∘p_ref||^2 -> each element weighted M_j^2, mean over 2*22*3.
  // Means of 132 float32 terms (here all but 6 exactly 0) against the double formula.
  EXPECT_NEAR(MaskedPositionError(p, r, mask).item<double>(), m_hand * m_hand * 6 / 132,
              testing::SumBound(132, m_hand * m_hand * 6 / 132));
  p = r.clone();
  p.select(2, kSpine).select(2, 1).fill_(2.0);  // y only
  EXPECT_NEAR(MaskedPositionError(p, r, mask).item<double>(), m_spine * m_spine * 4 * 2 / 132,
              testing::SumBound(132, m_spine * m_spine * 4 * 2 / 132));
  // Weighted joints now cost n^2 times more than the others.
  torch::Tensor ph = r.clone();
  ph.select(2, kHead).fill_(1.0);
  torch::Tensor pn = r.clone();
  pn.select(2, kNeck).fill_(1.0);
  EXPECT_NEAR(MaskedPositionError(ph, r, mask).item<double>() /
                  MaskedPositionError(pn, r, mask).item<double>(),
              4.0, 2 * testing::SumBound(132, 4.0));  // a ratio: both errors add
}

TEST_F(LossTest, ScaleMeasuresInNormalisedUnits) {
  torch::Tensor mean = torch::randn({66});
  torch::Tensor std = torch::rand({66}) + 0.5;
  torch::Tensor p = torch::randn({3, 4, 22, 3});
  torch::Tensor r = torch::randn({3, 4, 22, 3});
  auto normalise = [&](const torch::Tensor& x) {
    return (x - mean.reshape({22, 3})) / std.reshape({22, 3});
  };
  const torch::Tensor mask = JointWeightMask(JointWeightConfig{});
  const double normalised = MaskedPositionError(normalise(p), normalise(r), mask).item<double>();
  // The same 264 terms, each through up to 6 rounded operations (subtract, divide, weight).
  EXPECT_NEAR(MaskedPositionError(p, r, mask, std).item<double>(), normalised,
              testing::SumBound(p.numel(), normalised, 6));

  torch::Tensor v = torch::randn({3, 4, 4});
  torch::Tensor w = torch::randn({3, 4, 4});
  torch::Tensor vstd = torch::tensor({2.0f, 0.5f, 1.0f, 0.1f});
  const double velocity = ((v - w) / vstd).square().mean().item<double>();
  EXPECT_NEAR(VelocityError(v, w, vstd).item<double>(), velocity,
              testing::SumBound(v.numel(), velocity, 6));
}

TEST_F(LossTest, CycleAndSelfReconstructionArePositionsPlusVelocity) {
  torch::Tensor p = torch::randn({2, 6, 22, 3}), pi = torch::randn({2, 6, 22, 3});
  torch::Tensor v = torch::randn({2, 6, 4}), vi = torch::randn({2, 6, 4});
  const torch::Tensor mask = JointWeightMask(JointWeightConfig{});
  const double expected =
      MaskedPositionError(p, pi, mask).item<double>() + (v - vi).square().mean().item<double>();
  // Two means (792 and 48 terms) added: each side's error within its own sum's bound.
  const double bound =
      testing::SumBound(p.numel(), expected) + testing::SumBound(v.numel(), expected);
  EXPECT_NEAR(CycleLoss(p, v, pi, vi, mask).item<double>(), expected, bound);
  EXPECT_NEAR(SelfReconstructionLoss(p, v, pi, vi, mask).item<double>(), expected, bound);
  EXPECT_NEAR(CycleLoss(pi, vi, pi, vi, mask).item<double>(), 0.0, 1e-12);

  torch::Tensor pg = p.clone().requires_grad_(true);
  CycleLoss(pg, v, pi, vi, mask).backward();
  ASSERT_TRUE(pg.grad().defined());
  EXPECT_GT(pg.grad().abs().sum().item<double>(), 0.0);
}

TEST_F(LossTest, ShapeMismatchThrows) {
  EXPECT_THROW(MaskedPositionError(torch::zeros({1, 2, 22, 3}), torch::zeros({1, 3, 22, 3}),
                                   torch::Tensor()),
               c10::Error);
  EXPECT_THROW(MaskedPositionError(torch::zeros({1, 2, 21, 3}), torch::zeros({1, 2, 21, 3}),
                                   torch::Tensor()),
               c10::Error);
  EXPECT_THROW(VelocityError(torch::zeros({1, 2, 3}), torch::zeros({1, 2, 3})), c10::Error);
}

TEST_F(LossTest, TwistAngleIsYOfYzxEuler) {
  // float32: the quaternion rounded (1 op per component), the atan2 arguments 4 ops each
  // on unit-sized values (an angle error of about their two errors), atan2 itself one
  // ulp of up to pi.
  const double angle = testing::OpsBound(1 + 4 + 4 + 4, kPi);
  EXPECT_NEAR(TwistAngles(AxisAngle(0, 1, 0, 120)).item<double>(), Rad(120), angle);
  EXPECT_NEAR(TwistAngles(AxisAngle(0, 1, 0, -170)).item<double>(), Rad(-170), angle);
  EXPECT_NEAR(TwistAngles(AxisAngle(1, 0, 0, 150)).item<double>(), 0.0, angle);
  EXPECT_NEAR(TwistAngles(AxisAngle(0, 0, 1, 60)).item<double>(), 0.0, angle);
  // Sign and length of the quaternion do not matter (scaling by 3 is one more rounding).
  EXPECT_NEAR(TwistAngles(-3 * AxisAngle(0, 1, 0, 120)).item<double>(), Rad(120),
              testing::OpsBound(1 + 1 + 4 + 4 + 4, kPi));

  // Matches the core's Euler decomposition R = Ry(a) Rz(b) Rx(c), in float64: the two
  // agree to a few double ulps of pi (1e-9 leaves 1e6 of them; near gimbal lock at
  // b = 80 degrees the sensitivity is 1 / cos b = 5.8).
  const EulerOrder yzx = {1, 2, 0};
  for (const glm::dvec3& deg : {glm::dvec3(120, 30, -40), glm::dvec3(-150, -60, 170),
                                glm::dvec3(10, 80, 90), glm::dvec3(179, -5, 0)}) {
    const glm::dquat g = EulerToQuat(deg, yzx);
    torch::Tensor q = torch::tensor({g.w, g.x, g.y, g.z}, torch::kDouble);
    EXPECT_NEAR(TwistAngles(q).item<double>(), Rad(QuatToEuler(g, yzx)[0]), 1e-9);
    EXPECT_NEAR(TwistAngles(q).item<double>(), Rad(deg[0]), 1e-9);
  }
}

TEST_F(LossTest, TwistLossPenalisesBeyondHundredDegrees) {
  torch::Tensor q = IdentityQuats(1, 1);
  EXPECT_NEAR(TwistLoss(q).item<double>(), 0.0, 1e-12);
  // 120 deg about Y on one joint: (20 deg in rad)^2, averaged over the 21 joints
  // below the root. The excess angle e carries the angle's float32 error (see
  // TwistAngleIsYOfYzxEuler) plus the limit's subtraction; e^2 / 21 moves by 2 e de / 21,
  // plus a few roundings of its own.
  const auto twist_bound = [](double excess_degrees, int frames) {
    const double e = Rad(excess_degrees);
    return 2 * e * testing::OpsBound(14, kPi) / (21 * frames) +
           testing::SumBound(21 * frames, e * e / (21 * frames));
  };
  q[0][0][kLeftForeArm] = AxisAngle(0, 1, 0, 120);
  EXPECT_NEAR(TwistLoss(q).item<double>(), Rad(20) * Rad(20) / 21, twist_bound(20, 1));
  q[0][0][kLeftForeArm] = AxisAngle(0, 1, 0, -120);
  EXPECT_NEAR(TwistLoss(q).item<double>(), Rad(20) * Rad(20) / 21, twist_bound(20, 1));
  // The root's rotation is the body's heading: any angle, no penalty.
  q[0][0][kLeftForeArm] = AxisAngle(0, 1, 0, 0);
  q[0][0][0] = AxisAngle(0, 1, 0, 170);
  EXPECT_NEAR(TwistLoss(q).item<double>(), 0.0, 1e-12);
  q[0][0][0] = AxisAngle(0, 1, 0, 0);
  // Within the limit, or a large bend about another axis: no penalty.
  q[0][0][kLeftForeArm] = AxisAngle(0, 1, 0, 95);
  q[0][0][kRightLeg] = AxisAngle(1, 0, 0, 150);
  EXPECT_NEAR(TwistLoss(q).item<double>(), 0.0, 1e-12);
  // Mean over batch and time too: one joint of one of 2 x 3 frames at 160 deg.
  torch::Tensor q2 = IdentityQuats(2, 3);
  q2[1][2][kHead] = AxisAngle(0, 1, 0, 160);
  EXPECT_NEAR(TwistLoss(q2).item<double>(), Rad(60) * Rad(60) / (21 * 6), twist_bound(60, 6));
  // A different limit.
  EXPECT_NEAR(TwistLoss(q2, 150.0).item<double>(), Rad(10) * Rad(10) / (21 * 6),
              twist_bound(10, 6));
}

TEST_F(LossTest, TwistLossGradientIsFiniteEverywhere) {
  torch::Tensor q = IdentityQuats(1, 2);
  q[0][0][kSpine] = AxisAngle(0, 1, 0, 130);
  q[0][1][kSpine] = AxisAngle(0, 0, 1, 90);  // gimbal lock of yzx
  q.requires_grad_(true);
  torch::Tensor loss = TwistLoss(q);
  loss.backward();
  ASSERT_TRUE(q.grad().defined());
  EXPECT_TRUE(torch::isfinite(q.grad()).all().item<bool>());
  EXPECT_GT(q.grad()[0][0][kSpine].abs().sum().item<double>(), 0.0);
  EXPECT_NEAR(TwistAngles(q.detach()[0][1][kSpine]).item<double>(), 0.0,
              testing::OpsBound(13, kPi));
}

TEST_F(LossTest, SmoothingLossIsSquaredFrameDifference) {
  torch::Tensor constant = torch::ones({2, 10, 4}) * 3;
  EXPECT_NEAR(SmoothingLoss(constant).item<double>(), 0.0, 1e-12);
  // v[t] = 0.5 t on every component: every difference is 0.5.
  torch::Tensor ramp =
      (torch::arange(10, torch::kFloat) * 0.5).reshape({1, 10, 1}).expand({2, 10, 4});
  // Exact in float32 (0.5 steps, squares of 0.5): the bound of a 72-term mean covers it.
  EXPECT_NEAR(SmoothingLoss(ramp).item<double>(), 0.25, testing::SumBound(72, 0.25));
  torch::Tensor v = torch::zeros({1, 3, 4});
  v[0][1][3] = 1.0;  // yaw spike: diffs +1 and -1 on one of 4 components
  EXPECT_NEAR(SmoothingLoss(v).item<double>(), 2.0 / 8, testing::SumBound(8, 2.0 / 8));
  EXPECT_NEAR(SmoothingLoss(torch::ones({1, 1, 4})).item<double>(), 0.0, 1e-12);
  // Summed over a frame's 4 components: the 2 squared differences over 2 frame pairs.
  EXPECT_NEAR(SmoothingLoss(v, Reduction::kFrameSum).item<double>(), 2.0 / 2,
              testing::SumBound(8, 2.0 / 2));
}

// NKN's reduction: the squared error summed over one frame's features (66
// position values, 4 velocity values), averaged over frames and samples.
TEST_F(LossTest, FrameSumReductionSumsOneFramesFeatures) {
  torch::Tensor p = torch::zeros({2, 5, 22, 3});
  torch::Tensor p_ref = p.clone();
  p_ref[1][3][kHead][1] = 2.0;  // one coordinate of one frame of 10
  // Sums and means of 660 float32 terms (here one non-zero) against the double formula.
  EXPECT_NEAR(MaskedPositionError(p, p_ref, {}, {}, Reduction::kFrameSum).item<double>(), 4.0 / 10,
              testing::SumBound(660, 4.0 / 10));
  EXPECT_NEAR(MaskedPositionError(p, p_ref, {}, {}, Reduction::kElementMean).item<double>(),
              4.0 / (10 * 66), testing::SumBound(660, 4.0 / (10 * 66)));
  torch::Tensor v = torch::zeros({2, 5, 4});
  torch::Tensor v_ref = v.clone();
  v_ref[0][0][3] = 3.0;
  EXPECT_NEAR(VelocityError(v, v_ref, {}, Reduction::kFrameSum).item<double>(), 9.0 / 10,
              testing::SumBound(40, 9.0 / 10));
  EXPECT_NEAR(
      SelfReconstructionLoss(p, v, p_ref, v_ref, {}, {}, Reduction::kFrameSum).item<double>(),
      (4.0 + 9.0) / 10, testing::SumBound(700, (4.0 + 9.0) / 10));
  // The trajectory sums x, y, z of a frame.
  torch::Tensor step = torch::zeros({1, 2, 4});
  step[0][0][0] = 1.0;  // 1 along x on the first frame: the path is off by 1 on both frames
  EXPECT_NEAR(
      TrajectoryLoss(step, torch::zeros({1, 2, 4}), 1.0, Reduction::kFrameSum).item<double>(), 1.0,
      testing::SumBound(6, 1.0));
}

TEST_F(LossTest, LossWeightsDefaultsAndValidate) {
  LossWeights w;
  EXPECT_EQ(w.lambda, 10.0);
  EXPECT_EQ(w.omega, 0.01);
  EXPECT_EQ(w.adversarial, 0.001);
  EXPECT_EQ(w.identity, 1.0);
  EXPECT_TRUE(w.Validate().ok());
  w.omega = -1;
  EXPECT_EQ(w.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(w.Validate().message()), ::testing::HasSubstr("omega"));
  w = LossWeights{};
  w.lambda = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(std::string(w.Validate().message()), ::testing::HasSubstr("lambda"));
}

TEST_F(LossTest, CombineLossesWeightsAndReportsEachTerm) {
  LossTerms terms;
  terms.cycle = torch::tensor(2.0);
  terms.adversarial = torch::tensor(0.7);
  terms.twist = torch::tensor(0.1);
  terms.smoothing = torch::tensor(5.0);
  LossTerms out = CombineLosses(terms, LossWeights{});
  // Four float32 products added (the weights and 0.7, 0.1 are not exact in float32).
  const double total = 2.0 + 0.001 * 0.7 + 10 * 0.1 + 0.01 * 5.0;
  EXPECT_NEAR(out.total.item<double>(), total, testing::SumBound(4, total, 3));
  auto scalars = out.Scalars();
  ASSERT_EQ(scalars.size(), 8u);
  EXPECT_EQ(scalars[0].first, "cycle");
  EXPECT_EQ(scalars[0].second, 2.0);  // exact in float32
  EXPECT_EQ(scalars[2].first, "identity");
  EXPECT_EQ(scalars[2].second, 0.0);  // undefined on an A != B step
  EXPECT_EQ(scalars[5].first, "paired");
  EXPECT_EQ(scalars[6].first, "trajectory");
  EXPECT_NEAR(scalars[7].second, out.total.item<double>(), 1e-9);

  // An A = B step: identity replaces the adversarial term, weighted 1.
  LossTerms same;
  same.cycle = torch::tensor(1.0);
  same.identity = torch::tensor(0.5);
  EXPECT_EQ(CombineLosses(same, LossWeights{}).total.item<double>(), 1.5);  // exact
  EXPECT_THROW(CombineLosses(LossTerms{}, LossWeights{}), c10::Error);

  // Gradients reach every term through the total.
  torch::Tensor x = torch::tensor(1.0).requires_grad_(true);
  LossTerms g;
  g.cycle = x * 1;
  g.twist = x * 1;
  CombineLosses(g, LossWeights{}).total.backward();
  EXPECT_NEAR(x.grad().item<double>(), 11.0, testing::OpsBound(3, 11.0));  // 1 + 10, float32
}

// The batched path integration is RootIntegrator's (the CPU inverse of v_t) and
// the trajectory loss is 0 for the same path, positive for a scaled one, with
// gradients reaching the velocities.
TEST(TrajectoryLossTest, IntegratesLikeRootIntegratorAndPenalisesDrift) {
  torch::manual_seed(3);
  const torch::Tensor v = torch::randn({2, 9, 4}, torch::kDouble) * 0.3;
  const torch::Tensor path = IntegrateRootPath(v);
  ASSERT_EQ(path.sizes(), (std::vector<int64_t>{2, 9, 3}));
  for (int b = 0; b < 2; ++b) {
    RootIntegrator integrator;
    for (int t = 0; t < 9; ++t) {
      float frame[4];
      for (int k = 0; k < 4; ++k) frame[k] = static_cast<float>(v[b][t][k].item<double>());
      const RootPose pose = integrator.Push(frame);
      // The integrator reads float32 steps: about ten roundings a frame (the input, the
      // yaw's sum, cos and sin, the rotation, the sum) on positions up to ~3, for t + 1 frames.
      const double bound = testing::OpsBound(10 * (t + 1), 3.0);
      EXPECT_NEAR(path[b][t][0].item<double>(), pose.position.x, bound) << b << " " << t;
      EXPECT_NEAR(path[b][t][1].item<double>(), pose.position.y, bound) << b << " " << t;
      EXPECT_NEAR(path[b][t][2].item<double>(), pose.position.z, bound) << b << " " << t;
    }
  }
  EXPECT_EQ(TrajectoryLoss(v, v, 2.0).item<double>(), 0.0);
  torch::Tensor scaled = (v * torch::tensor({1.1, 1.1, 1.1, 1.0}, torch::kDouble)).requires_grad_();
  const torch::Tensor loss = TrajectoryLoss(scaled, v, 2.0);
  EXPECT_GT(loss.item<double>(), 0.0);
  loss.backward();
  EXPECT_GT(scaled.grad().abs().sum().item<double>(), 0.0);
  EXPECT_THROW(TrajectoryLoss(v, v, 0.0), c10::Error);
  EXPECT_THROW(TrajectoryLoss(v, v.narrow(1, 0, 3), 1.0), c10::Error);
}

}  // namespace
}  // namespace retarget
