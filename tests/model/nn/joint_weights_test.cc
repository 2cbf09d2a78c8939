#include "model/nn/joint_weights.h"

#include <cmath>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/canonical_skeleton.h"
#include "tests/float_bounds.h"

namespace retarget {
namespace {

bool IsDefaultWeighted(int j) {
  return j == kHips || j == kHead || j == kLeftHand || j == kRightHand || j == kLeftToeBase ||
         j == kRightToeBase;
}

class JointWeightMaskTest : public ::testing::Test {
 protected:
  void SetUp() override { torch::set_num_threads(1); }
};

TEST_F(JointWeightMaskTest, DefaultIsNTwoOnLimbEndsHeadAndRoot) {
  JointWeightConfig config;
  ASSERT_TRUE(config.Validate().ok());
  EXPECT_EQ(config.n, 2.0);
  torch::Tensor mask = JointWeightMask(config);
  ASSERT_EQ(mask.sizes(), torch::IntArrayRef({22}));
  EXPECT_EQ(mask.scalar_type(), torch::kFloat);
  // |J_E| = 6, |J_N| = 16: 2 * 22 / 28 and 22 / 28 (a float32 quotient: a few roundings).
  for (int j = 0; j < kCanonicalJointCount; ++j) {
    EXPECT_NEAR(mask[j].item<double>(), IsDefaultWeighted(j) ? 44.0 / 28 : 22.0 / 28,
                testing::OpsBound(4, 2.0))
        << kCanonicalNames[j];
  }
}

TEST_F(JointWeightMaskTest, ValuesForPaperRatios) {
  struct Case {
    double n, weighted, rest;
  };
  // Denominator n * 6 + 16.
  for (const Case& c :
       {Case{2, 44.0 / 28, 22.0 / 28}, Case{4, 2.2, 0.55}, Case{8, 2.75, 0.34375}}) {
    JointWeightConfig config;
    config.n = c.n;
    torch::Tensor mask = JointWeightMask(config);
    for (int j = 0; j < kCanonicalJointCount; ++j) {
      EXPECT_NEAR(mask[j].item<double>(), IsDefaultWeighted(j) ? c.weighted : c.rest,
                  testing::OpsBound(4, c.weighted))
          << "n=" << c.n << " " << kCanonicalNames[j];
    }
    // A float32 sum of 22 weights; a ratio of two weights, each a few roundings off.
    EXPECT_NEAR(mask.sum().item<double>(), 22.0, testing::SumBound(22, 22.0)) << "n=" << c.n;
    EXPECT_NEAR(mask[kHips].item<double>() / mask[kSpine].item<double>(), c.n,
                testing::OpsBound(9, c.n));
  }
}

TEST_F(JointWeightMaskTest, SumsToJointCount) {
  JointWeightConfig config;
  config.weighted_joints = {"LeftFoot", "RightFoot", "Neck"};
  for (double n : {1.0, 1.5, 3.0, 100.0}) {
    config.n = n;
    EXPECT_NEAR(JointWeightMask(config).sum().item<double>(), 22.0, testing::SumBound(22, 22.0))
        << n;
  }
}

TEST_F(JointWeightMaskTest, NOneOrEmptySetIsAllOnes) {
  JointWeightConfig config;
  config.n = 1.0;
  EXPECT_TRUE(torch::allclose(JointWeightMask(config), torch::ones({22})));
  config.n = 4.0;
  config.weighted_joints.clear();
  EXPECT_TRUE(torch::allclose(JointWeightMask(config), torch::ones({22})));
}

TEST_F(JointWeightMaskTest, DuplicatesCountOnce) {
  JointWeightConfig config;
  config.weighted_joints = {"Head", "Head"};
  torch::Tensor mask = JointWeightMask(config);
  EXPECT_NEAR(mask[kHead].item<double>(), 44.0 / 23, testing::OpsBound(4, 2.0));
  EXPECT_NEAR(mask.sum().item<double>(), 22.0, testing::SumBound(22, 22.0));
}

TEST_F(JointWeightMaskTest, ValidateRejectsBadConfigs) {
  JointWeightConfig config;
  config.weighted_joints = {"Hips", "LeftHandIndex1"};
  absl::Status status = config.Validate();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(status.message()), ::testing::HasSubstr("LeftHandIndex1"));
  EXPECT_THROW(JointWeightMask(config), std::invalid_argument);

  for (double n : {0.5, 0.0, -2.0, std::numeric_limits<double>::quiet_NaN(),
                   std::numeric_limits<double>::infinity()}) {
    JointWeightConfig bad;
    bad.n = n;
    EXPECT_EQ(bad.Validate().code(), absl::StatusCode::kInvalidArgument) << n;
  }
}

}  // namespace
}  // namespace retarget
