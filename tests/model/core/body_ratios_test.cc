#include "model/core/body_ratios.h"

#include <cmath>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/features.h"
#include "model/core/joint_map.h"
#include "model/core/procedural.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;

std::vector<float> SkeletonVectorOf(const HumanoidProportions& p) {
  const Skeleton skeleton = MakeHumanoid(p);
  const absl::StatusOr<JointMap> map = MapToCanonical(skeleton);
  EXPECT_TRUE(map.ok()) << map.status();
  return SkeletonVector(CanonicalRestTransforms(skeleton, *map));
}

BodyRatios RatiosOf(const HumanoidProportions& p) {
  absl::StatusOr<BodyRatios> r = BodyRatiosFromSkeletonVector(SkeletonVectorOf(p).data());
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? *r : BodyRatios{};
}

// Tolerances: the ratios come from the float32 skeleton vector (u = 6e-8):
// each coordinate (<= ~150 cm) is rounded once, so a bone length of 10-50 cm
// is off by up to ~u * 150 / length (<= ~1e-6 relative for the shortest, a
// few u for leg and arm), and a ratio of two such sums by about the sum of
// their errors: 1e-6 holds that for the ratios here (measured 1.2e-8 against
// the exact proportions, 2.8e-8 between the body and its 1.7x copy). The torso
// ratio's 0.05 and the bounds on leg and thigh are not rounding: the ratios
// measure along the canonical chain, which the generator's parameters only
// approximate. The span and trust functions are double arithmetic of a few
// operations on values <= ~2: 1e-12 (a few hundred eps).

// The procedural T-pose: hips at leg_length + pelvis_height above the floor
// (the toes touch it), the ankle's height is set by the generator's foot.
TEST(BodyRatiosTest, MeasureTheProportionsOfAKnownBody) {
  const HumanoidProportions p;  // "average"
  const BodyRatios r = RatiosOf(p);
  const double hips = p.leg_length + p.pelvis_height;
  EXPECT_NEAR(r[6], p.hip_width / hips, 1e-6);     // hip_width
  EXPECT_NEAR(r[5], p.arm_length / hips, 1e-6);    // arm: shoulder joint to wrist
  EXPECT_GT(r[0], 0.7);                            // leg below the hip joint, over hip height
  EXPECT_LT(r[0], p.leg_length / hips + 1e-6);
  EXPECT_GT(r[1], 0.3);                            // thigh share of the leg
  EXPECT_LT(r[1], 0.7);
  EXPECT_GT(r[2], 0.0);                            // ankle above the floor
  EXPECT_GT(r[3], 0.0);                            // foot length
  EXPECT_NEAR(r[4], p.torso_length / hips, 0.05);  // Hips -> Neck along the chain
}

// Copy is exact between bodies that differ only in size: their ratios are equal.
TEST(BodyRatiosTest, ScaledBodyHasTheSameRatios) {
  HumanoidProportions scaled;
  scaled.scale = 1.7;
  const BodyRatios a = RatiosOf(HumanoidProportions{});
  const BodyRatios b = RatiosOf(scaled);
  for (int i = 0; i < kBodyRatioCount; ++i) EXPECT_NEAR(a[i], b[i], 1e-6) << kBodyRatioNames[i];
  EXPECT_NEAR(BodyRatioDistance(a, b), 0.0, 1e-6);
  HumanoidProportions long_arms;
  long_arms.arm_length = 70.0;
  EXPECT_GT(BodyRatioDistance(a, RatiosOf(long_arms)), 0.1);
}

TEST(BodyRatiosTest, RejectsHipsBelowTheFeetAndNonFiniteValues) {
  std::vector<float> s = SkeletonVectorOf(HumanoidProportions{});
  std::vector<float> upside_down = s;
  // Mirrored upside down: the hips end up below the feet.
  for (size_t i = 1; i < upside_down.size(); i += 3) upside_down[i] = -upside_down[i];
  EXPECT_THAT(std::string(BodyRatiosFromSkeletonVector(upside_down.data()).status().message()),
              HasSubstr("hips"));
  s[3 * 7 + 2] = std::nanf("");
  EXPECT_THAT(std::string(BodyRatiosFromSkeletonVector(s.data()).status().message()),
              HasSubstr("'LeftLeg'"));
}

TEST(BodyRatiosTest, SpanOutsideAndTrust) {
  EXPECT_FALSE(SpanOf({}).ok());
  BodyRatios a{}, b{};
  a.fill(1.0);
  b.fill(2.0);
  const absl::StatusOr<BodySpan> span = SpanOf({a, b});
  ASSERT_TRUE(span.ok());
  BodyRatios inside{};
  inside.fill(1.5);
  EXPECT_EQ(OutsideSpan(*span, inside), 0.0);
  EXPECT_EQ(DescribeOutside(*span, inside), "");
  BodyRatios out = inside;
  out[2] = 2.3;  // 0.3 beyond the max, mid value 1.5: 20 % outside
  EXPECT_NEAR(OutsideSpan(*span, out), 0.2, 1e-12);
  EXPECT_THAT(DescribeOutside(*span, out), HasSubstr("ankle 2.300 [1.000, 2.000]"));
  // The rule: full trust up to `inside`, none from `beyond`, monotone between.
  EXPECT_EQ(TrustFromOutside(0.0, 0.05, 0.3), 1.0);
  EXPECT_EQ(TrustFromOutside(0.05, 0.05, 0.3), 1.0);
  EXPECT_EQ(TrustFromOutside(0.3, 0.05, 0.3), 0.0);
  EXPECT_EQ(TrustFromOutside(1.0, 0.05, 0.3), 0.0);
  EXPECT_NEAR(TrustFromOutside(0.175, 0.05, 0.3), 0.5, 1e-12);
  double previous = 1.0;
  for (double x = 0.0; x <= 0.4; x += 0.01) {
    const double t = TrustFromOutside(x, 0.05, 0.3);
    EXPECT_LE(t, previous + 1e-15);
    previous = t;
  }
  const TrustRegion region{*span, 0.05, 0.3};
  EXPECT_EQ(region.Trust(inside), 1.0);
  EXPECT_NEAR(region.Trust(out), TrustFromOutside(0.2, 0.05, 0.3), 1e-12);
}

}  // namespace
}  // namespace retarget
