#include "model/nn/fk_layer.h"

#include <array>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "model/core/canonical_skeleton.h"
#include "model/core/copy_prior.h"
#include "model/core/features.h"
#include "model/core/joint_map.h"
#include "model/core/procedural.h"
#include "model/core/transform.h"
#include "tests/float_bounds.h"

namespace retarget {
namespace {

constexpr int kJ = kCanonicalJointCount;
constexpr double kFloat64Roundoff = 0x1p-53;
constexpr double kU32 = testing::kFloat32Roundoff;

// Tolerances: rounding of the FK chain, counted (u = 2^-53 in float64, 2^-24
// in float32). A local rotation matrix from a unit quaternion has entries off
// by at most 9u (the quaternion rounded, products, sums), 27u in Frobenius
// norm; a world rotation W_par L adds that and 9u of its 3-term products, so
// at depth d it is off by at most 36 d u. A position at depth d adds d offsets
// s turned by those rotations, and d sums: off by at most (37 d + 6) u R,
// where R = |height| + the lengths |s| along the chain (ChainBound). That is
// the worst case, whatever the order or FMA contraction of the sums; these
// random inputs stay 8 to 50 times inside it. Two implementations (GLM, the
// tensor ops) each have their own: twice that.

// Depth of each joint below the root (the hands: 7).
int Depth(int c) { return c == 0 ? 0 : 1 + Depth(kCanonicalParents[c]); }

// (37 d + 6) u R of joint c, for offsets (J, 3) and one height.
double ChainBound(int c, const torch::Tensor& offsets, double height, double u) {
  double reach = std::abs(height);
  for (int j = c; j > 0; j = kCanonicalParents[j]) reach += offsets[j].norm().item<double>();
  return (37 * Depth(c) + 6) * u * reach;
}

// max over entries of |got - want| / ChainBound, for (B, T, J, 3) positions.
double WorstOverChainBound(const torch::Tensor& got, const torch::Tensor& want,
                           const torch::Tensor& offsets, const torch::Tensor& height, double u) {
  double worst = 0.0;
  for (int64_t b = 0; b < got.size(0); ++b) {
    for (int64_t t = 0; t < got.size(1); ++t) {
      for (int c = 0; c < kJ; ++c) {
        const double diff = (got[b][t][c] - want[b][t][c]).abs().max().item<double>();
        worst = std::max(worst, diff / ChainBound(c, offsets[b], height[b][t].item<double>(), u));
      }
    }
  }
  return worst;
}

class FkLayerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::set_num_threads(1);
    torch::manual_seed(7);
  }
};

torch::Tensor RandomUnitQuaternions(std::vector<int64_t> shape) {
  shape.push_back(4);
  torch::Tensor q = torch::randn(shape, torch::kFloat64);
  return q / q.norm(2, -1, true);
}

// CPU reference with GLM (model/core/transform.h), one frame.
std::array<glm::dvec3, kJ> GlmReference(const torch::Tensor& q /*(J,4)*/,
                                        const torch::Tensor& offsets /*(J,3)*/, double height) {
  std::array<Transform, kJ> world;
  for (int c = 0; c < kJ; ++c) {
    Transform local;
    local.rotation = glm::dquat(q[c][0].item<double>(), q[c][1].item<double>(),
                                q[c][2].item<double>(), q[c][3].item<double>());
    if (c == 0) {
      local.translation = glm::dvec3(0.0, height, 0.0);
      world[c] = local;
    } else {
      local.translation = glm::dvec3(offsets[c][0].item<double>(), offsets[c][1].item<double>(),
                                     offsets[c][2].item<double>());
      world[c] = Compose(world[kCanonicalParents[c]], local);
    }
  }
  std::array<glm::dvec3, kJ> out;
  for (int c = 0; c < kJ; ++c) out[c] = world[c].translation;
  return out;
}

TEST_F(FkLayerTest, QuaternionToMatrixMatchesGlm) {
  const torch::Tensor q = RandomUnitQuaternions({16});
  const torch::Tensor m = QuaternionToMatrix(q);
  ASSERT_EQ(m.sizes(), (std::vector<int64_t>{16, 3, 3}));
  for (int i = 0; i < 16; ++i) {
    const glm::dquat g(q[i][0].item<double>(), q[i][1].item<double>(), q[i][2].item<double>(),
                       q[i][3].item<double>());
    const glm::dvec3 v(0.3, -1.2, 2.5);
    const glm::dvec3 expected = g * v;
    const torch::Tensor got = torch::matmul(m[i], torch::tensor({v.x, v.y, v.z}, torch::kFloat64));
    // Float64: the matrix's 9u per entry and its 3-term product (3u) on one
    // side, GLM's rotation of v (about 20 roundings) on the other, of |v|_1 = 4.
    const double bound = (9 + 3 + 20) * kFloat64Roundoff * 4.0;
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(got[k].item<double>(), expected[k], bound);
  }
}

// The Hamilton product against GLM's, broadcasting a (3, 1, 4) by (1, 5, 4)
// batch, in float64 and float32, with a gradient to every input.
TEST_F(FkLayerTest, QuaternionMultiplyMatchesGlmAndBroadcasts) {
  const torch::Tensor a = RandomUnitQuaternions({3, 1}).requires_grad_();
  const torch::Tensor b = RandomUnitQuaternions({1, 5}).requires_grad_();
  const torch::Tensor product = QuaternionMultiply(a, b);
  ASSERT_EQ(product.sizes(), (std::vector<int64_t>{3, 5, 4}));
  const torch::Tensor single = QuaternionMultiply(a.detach().to(torch::kFloat32),
                                                  b.detach().to(torch::kFloat32));
  ASSERT_EQ(single.scalar_type(), torch::kFloat32);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 5; ++j) {
      const glm::dquat ga(a[i][0][0].item<double>(), a[i][0][1].item<double>(),
                          a[i][0][2].item<double>(), a[i][0][3].item<double>());
      const glm::dquat gb(b[0][j][0].item<double>(), b[0][j][1].item<double>(),
                          b[0][j][2].item<double>(), b[0][j][3].item<double>());
      const glm::dquat expected = ga * gb;
      const double want[4] = {expected.w, expected.x, expected.y, expected.z};
      for (int k = 0; k < 4; ++k) {
        // Four products of unit components summed (4 roundings each side,
        // terms <= 1), and the float32 rounding of the inputs (2 per term).
        EXPECT_NEAR(product[i][j][k].item<double>(), want[k], 8 * kFloat64Roundoff);
        EXPECT_NEAR(single[i][j][k].item<double>(), want[k], 16 * testing::kFloat32Roundoff);
      }
    }
  }
  product.sum().backward();
  ASSERT_TRUE(a.grad().defined() && b.grad().defined());
  EXPECT_GT(a.grad().abs().sum().item<double>(), 0.0);
  EXPECT_GT(b.grad().abs().sum().item<double>(), 0.0);
}

TEST_F(FkLayerTest, RestPoseAccumulatesOffsets) {
  const torch::Tensor q = torch::zeros({1, 2, kJ, 4}, torch::kFloat64);
  q.select(-1, 0).fill_(1.0);
  const torch::Tensor offsets = torch::randn({1, kJ, 3}, torch::kFloat64) * 10;
  const torch::Tensor height = torch::tensor({{90.0, 95.0}}, torch::kFloat64);
  const torch::Tensor p = ForwardKinematicsLayer(q, offsets, height);
  ASSERT_EQ(p.sizes(), (std::vector<int64_t>{1, 2, kJ, 3}));
  for (int t = 0; t < 2; ++t) {
    std::array<torch::Tensor, kJ> expected;
    expected[0] = torch::tensor({0.0, height[0][t].item<double>(), 0.0}, torch::kFloat64);
    for (int c = 1; c < kJ; ++c) expected[c] = expected[kCanonicalParents[c]] + offsets[0][c];
    // Identity rotations: every product is by an exact 1 or 0, so the loop
    // adds the same offsets in the same order: equal to the bit.
    for (int c = 0; c < kJ; ++c) {
      EXPECT_EQ((p[0][t][c] - expected[c]).abs().max().item<double>(), 0.0) << c;
    }
  }
}

TEST_F(FkLayerTest, MatchesGlmReferenceOnRandomInputs) {
  const int64_t batch = 3, frames = 4;
  const torch::Tensor q = RandomUnitQuaternions({batch, frames, kJ});
  const torch::Tensor offsets = torch::randn({batch, kJ, 3}, torch::kFloat64) * 15;
  const torch::Tensor height = torch::rand({batch, frames}, torch::kFloat64) * 100;
  const torch::Tensor p = ForwardKinematicsLayer(q, offsets, height);
  for (int64_t b = 0; b < batch; ++b) {
    for (int64_t t = 0; t < frames; ++t) {
      const auto ref = GlmReference(q[b][t], offsets[b], height[b][t].item<double>());
      for (int c = 0; c < kJ; ++c) {
        // Both sides round (GLM composes quaternions): twice the chain's bound.
        const double bound =
            2 * ChainBound(c, offsets[b], height[b][t].item<double>(), kFloat64Roundoff);
        for (int k = 0; k < 3; ++k) {
          EXPECT_NEAR(p[b][t][c][k].item<double>(), ref[c][k], bound)
              << "b=" << b << " t=" << t << " joint " << kCanonicalNames[c];
        }
      }
    }
  }
  // Float32 gives the same answer to float precision: the chain's bound in
  // float32 (the inputs' rounding is counted in it; float64's own error is a
  // billionth of it).
  const torch::Tensor p32 = ForwardKinematicsLayer(
      q.to(torch::kFloat32), offsets.to(torch::kFloat32), height.to(torch::kFloat32));
  EXPECT_EQ(p32.scalar_type(), torch::kFloat32);
  EXPECT_LT(WorstOverChainBound(p32.to(torch::kFloat64), p, offsets, height, kU32), 1.0);
  // Without autograd float32 on the CPU runs the same plain loops (the
  // autograd node wraps them): equal to the bit.
  torch::Tensor p32_loop;
  {
    torch::NoGradGuard no_grad;
    p32_loop = ForwardKinematicsLayer(q.to(torch::kFloat32), offsets.to(torch::kFloat32),
                                      height.to(torch::kFloat32));
  }
  EXPECT_EQ(p32_loop.sizes(), p32.sizes());
  EXPECT_EQ((p32_loop - p32).abs().max().item<double>(), 0.0);
}

TEST_F(FkLayerTest, GradientsFlowAndMatchFiniteDifferences) {
  const int64_t batch = 2, frames = 2;
  torch::Tensor q = RandomUnitQuaternions({batch, frames, kJ}).requires_grad_(true);
  torch::Tensor offsets = (torch::randn({batch, kJ, 3}, torch::kFloat64) * 10).requires_grad_(true);
  torch::Tensor height = (torch::rand({batch, frames}, torch::kFloat64) * 100).requires_grad_(true);
  const torch::Tensor weights = torch::randn({batch, frames, kJ, 3}, torch::kFloat64);
  auto loss_of = [&](const torch::Tensor& qq, const torch::Tensor& oo, const torch::Tensor& hh) {
    return (ForwardKinematicsLayer(qq, oo, hh) * weights).sum();
  };
  const torch::Tensor loss = loss_of(q, offsets, height);
  const auto grads = torch::autograd::grad({loss}, {q, offsets, height});
  ASSERT_EQ(grads.size(), 3u);
  for (const torch::Tensor& g : grads) {
    ASSERT_TRUE(g.defined());
    EXPECT_GT(g.abs().sum().item<double>(), 0.0);
  }
  // Central differences on a few entries of each input.
  torch::NoGradGuard no_grad;
  const double eps = 1e-6;
  auto check = [&](int which, const torch::Tensor& input, const torch::Tensor& grad) {
    const torch::Tensor flat_grad = grad.reshape(-1);
    for (int64_t index : {int64_t{0}, input.numel() / 3, input.numel() / 2, input.numel() - 1}) {
      torch::Tensor plus = input.detach().clone(), minus = input.detach().clone();
      plus.view(-1)[index] += eps;
      minus.view(-1)[index] -= eps;
      std::array<torch::Tensor, 3> a{q.detach(), offsets.detach(), height.detach()};
      std::array<torch::Tensor, 3> b = a;
      a[which] = plus;
      b[which] = minus;
      const double numeric =
          (loss_of(a[0], a[1], a[2]) - loss_of(b[0], b[1], b[2])).item<double>() / (2 * eps);
      // Each float64 loss is off by at most (37 * 7 + 6 + 264) u of the sum of
      // its terms' sizes |w| R (the chain, ChainBound, then a sum of 264
      // products; R here the whole body's reach), so their difference over
      // 2 eps by twice that over 2 eps. No truncation error: the loss is
      // quadratic in any one entry of q and linear in one of the offsets or
      // heights, where central differences are exact.
      const torch::Tensor reach =
          height.detach().abs() + offsets.detach().norm(2, -1).sum(-1).unsqueeze(1);  // (B, T)
      const double terms = (weights.abs().sum({2, 3}) * reach).sum().item<double>();
      const double bound = (37 * 7 + 6 + 264) * kFloat64Roundoff * terms / eps;
      EXPECT_NEAR(flat_grad[index].item<double>(), numeric, bound)
          << "input " << which << " index " << index;
    }
  };
  check(0, q, grads[0]);
  check(1, offsets, grads[1]);
  check(2, height, grads[2]);
  // The root's offset is not used (the height replaces it).
  EXPECT_EQ(grads[1][0][0].abs().sum().item<double>(), 0.0);
}

// The CPU loops and their hand-written backward against LibTorch's own ops
// and autograd (whose matmuls may sum or fuse otherwise), every entry, in
// float64 and float32: positions within twice the chain's bound; gradients
// relative to the largest entry: each entry sums at most 66 products of
// chains of at most 7 rotations, (37 * 7 + 6 + 66) = 331 roundings per side
// (relative to the largest entry, not to its terms: an assumption that the
// random weights' terms cancel little there; measured 200 times inside).
TEST_F(FkLayerTest, LoopsAndTheirBackwardMatchTheTensorOps) {
  const int64_t batch = 3, frames = 5;
  for (const torch::Dtype dtype : {torch::kFloat64, torch::kFloat32}) {
    const double u = dtype == torch::kFloat64 ? kFloat64Roundoff : kU32;
    torch::Tensor q = RandomUnitQuaternions({batch, frames, kJ}).to(dtype).requires_grad_(true);
    torch::Tensor offsets =
        (torch::randn({batch, kJ, 3}, torch::kFloat64) * 10).to(dtype).requires_grad_(true);
    torch::Tensor height =
        (torch::rand({batch, frames}, torch::kFloat64) * 100).to(dtype).requires_grad_(true);
    const torch::Tensor weights = torch::randn({batch, frames, kJ, 3}, torch::kFloat64).to(dtype);
    const torch::Tensor p_loop = ForwardKinematicsLayer(q, offsets, height);
    const torch::Tensor p_ops = ForwardKinematicsTensorOps(q, offsets, height);
    EXPECT_LT(WorstOverChainBound(p_loop.detach(), p_ops.detach(), offsets.detach(),
                                  height.detach(), 2 * u),
              1.0);
    const auto g_loop = torch::autograd::grad({(p_loop * weights).sum()}, {q, offsets, height});
    const auto g_ops = torch::autograd::grad({(p_ops * weights).sum()}, {q, offsets, height});
    for (int i = 0; i < 3; ++i) {
      const double g_scale = 1.0 + g_ops[i].abs().max().item<double>();
      EXPECT_LT((g_loop[i] - g_ops[i]).abs().max().item<double>(), 2 * 331 * u * g_scale)
          << "input " << i << " dtype " << dtype;
    }
  }
}

TEST_F(FkLayerTest, RejectsBadShapes) {
  const torch::Tensor q = RandomUnitQuaternions({2, 3, kJ});
  const torch::Tensor offsets = torch::zeros({2, kJ, 3}, torch::kFloat64);
  const torch::Tensor height = torch::zeros({2, 3}, torch::kFloat64);
  EXPECT_THROW(ForwardKinematicsLayer(q.narrow(2, 0, 21), offsets, height), c10::Error);
  EXPECT_THROW(ForwardKinematicsLayer(q, offsets.narrow(0, 0, 1), height), c10::Error);
  EXPECT_THROW(ForwardKinematicsLayer(q, offsets, height.narrow(1, 0, 2)), c10::Error);
}

}  // namespace
}  // namespace retarget

namespace retarget {
namespace {

// Copy's rotations (model/core/copy_prior.h) are the FK layer's convention:
// on the source's own skeleton they rebuild the source's p_t.
TEST(CopyPriorTest, FkOfCopyRotationsRebuildsTheSourceFeatures) {
  absl::StatusOr<HumanoidProportions> proportions = HumanoidPreset("long_arms");
  ASSERT_TRUE(proportions.ok());
  const Skeleton skeleton = MakeHumanoid(*proportions);
  for (const char* kind : {"walk", "turn", "wave"}) {
    absl::StatusOr<Motion> motion = MakeProceduralMotion(skeleton, kind, 40, 30.0);
    ASSERT_TRUE(motion.ok());
    absl::StatusOr<JointMap> map = MapToCanonical(skeleton);
    ASSERT_TRUE(map.ok());
    const std::vector<Transform> world = CanonicalWorldTransforms(skeleton, *map, *motion);
    const auto rest = CanonicalRestTransforms(skeleton, *map);
    absl::StatusOr<ClipFeatures> features = ExtractClipFeatures(world, rest, FeatureOptions{30.0});
    ASSERT_TRUE(features.ok());
    absl::StatusOr<std::vector<float>> q = ClipCopyRotations(world, rest, features->facing);
    ASSERT_TRUE(q.ok());
    const int64_t frames = features->frame_count;
    const torch::Tensor x =
        torch::from_blob(features->x.data(), {1, frames, kFrameFeatureSize}, torch::kFloat).clone();
    const torch::Tensor s =
        torch::from_blob(features->s.data(), {1, kCanonicalJointCount, 3}, torch::kFloat).clone();
    const torch::Tensor rotations =
        torch::from_blob(q->data(), {1, frames, kCanonicalJointCount, 4}, torch::kFloat).clone();
    const torch::Tensor p = ForwardKinematicsLayer(rotations, s, x.select(2, 1));
    // The float32 chain's bound (ChainBound; the features' own rounding of p,
    // u R, is in its sixth u): copy's rotations, computed in float64, rebuild
    // p but for their float32 rounding, which the bound counts.
    const torch::Tensor want = x.narrow(2, 0, kPoseFeatureSize).view({1, frames, kJ, 3});
    EXPECT_LT(WorstOverChainBound(p.to(torch::kFloat64), want.to(torch::kFloat64),
                                  s.to(torch::kFloat64), x.select(2, 1).to(torch::kFloat64), kU32),
              1.0)
        << kind;
    EXPECT_GE(rotations.select(-1, 0).min().item<double>(), 0.0);  // w >= 0
  }
  EXPECT_FALSE(ClipCopyRotations(std::vector<Transform>(21), CanonicalRestTransforms(
                                                                  skeleton, *MapToCanonical(skeleton)),
                                 {0.0})
                   .ok());
}

}  // namespace
}  // namespace retarget
