#include "model/core/two_bone_ik.h"

#include <cmath>
#include <random>

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

namespace retarget {
namespace {

// Which side of the hip -> ankle line the knee is on, along `bend`.
double BendSide(const glm::dvec3& hip, const glm::dvec3& knee, const glm::dvec3& ankle,
                const glm::dvec3& bend) {
  const glm::dvec3 along = glm::normalize(ankle - hip);
  const glm::dvec3 offset = (knee - hip) - along * glm::dot(knee - hip, along);
  return glm::dot(offset, bend);
}

// The knee's offset from the hip -> ankle line.
glm::dvec3 BendDirection(const glm::dvec3& hip, const glm::dvec3& knee, const glm::dvec3& ankle) {
  const glm::dvec3 along = glm::normalize(ankle - hip);
  return (knee - hip) - along * glm::dot(knee - hip, along);
}

struct LegCase {
  glm::dvec3 hip, knee, ankle;
};

// A random bent leg in cm: thigh 35-50, shin 35-50, knee bent forward (+Z) by
// 5-60 degrees, hip anywhere.
LegCase RandomLeg(std::mt19937* rng) {
  std::uniform_real_distribution<double> length(35.0, 50.0), bend(0.1, 1.0), place(-100.0, 100.0);
  LegCase leg;
  leg.hip = glm::dvec3(place(*rng), 90.0 + place(*rng) * 0.1, place(*rng));
  const double thigh = length(*rng), shin = length(*rng), a = bend(*rng);
  leg.knee = leg.hip + thigh * glm::dvec3(0.0, -std::cos(a * 0.5), std::sin(a * 0.5));
  leg.ankle = leg.knee + shin * glm::dvec3(0.0, -std::cos(a * 0.5), -std::sin(a * 0.5));
  return leg;
}

// Tolerances (double precision, eps = 2.2e-16, positions within ~300 cm: one
// ulp 5.7e-14 cm): the solver's law of cosines and sin = sqrt(1 - cos^2) lose
// up to eps / sin of an angle, large only for a leg within ~1e-8 of straight
// or folded (sin ~ 1e-4: ~1e-10 cm for 50 cm bones), where random targets
// almost never fall; so 1e-9 cm for reaching and for the bones' placement
// (they were 1e-3 and 1e-6 cm; measured 8e-15 and 4e-14), 1e-12 relative for a
// straight leg's length (a sum of two lengths; it was 1e-6; measured 0). A
// wrong bend or bone is centimetres off.
TEST(TwoBoneIkTest, ReachesReachableTargetsToRounding) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-15.0, 15.0);
  for (int i = 0; i < 2000; ++i) {
    const LegCase leg = RandomLeg(&rng);
    const double thigh = glm::length(leg.knee - leg.hip), shin = glm::length(leg.ankle - leg.knee);
    const glm::dvec3 target = leg.ankle + glm::dvec3(jitter(rng), jitter(rng), jitter(rng));
    const double distance = glm::length(target - leg.hip);
    if (distance > thigh + shin || distance < std::abs(thigh - shin)) continue;
    const TwoBoneIkResult ik = SolveTwoBoneIk(leg.hip, leg.knee, leg.ankle, target, {0, 0, 1});
    ASSERT_TRUE(ik.reached);
    EXPECT_LT(glm::length(ik.ankle - target), 1e-9) << i;
    // The rotations put the bones where the result says, lengths kept.
    const glm::dvec3 knee = leg.hip + ik.thigh_swing * (leg.knee - leg.hip);
    const glm::dvec3 ankle = knee + ik.shin_swing * (ik.thigh_swing * (leg.ankle - leg.knee));
    EXPECT_LT(glm::length(knee - ik.knee), 1e-9) << i;
    EXPECT_LT(glm::length(ankle - target), 1e-9) << i;
    // The knee still bends forward (+Z), as it did.
    EXPECT_GT(BendSide(leg.hip, ik.knee, ik.ankle, {0, 0, 1}), 0.0) << i;
  }
}

TEST(TwoBoneIkTest, NeverFlipsTheKnee) {
  // Targets well away from the ankle, in every direction (past the knee too):
  // the knee keeps bending the way it bent before.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> jitter(-40.0, 40.0);
  for (int i = 0; i < 2000; ++i) {
    const LegCase leg = RandomLeg(&rng);
    const glm::dvec3 old_bend = BendDirection(leg.hip, leg.knee, leg.ankle);
    const glm::dvec3 target = leg.ankle + glm::dvec3(jitter(rng), jitter(rng), jitter(rng));
    const TwoBoneIkResult ik = SolveTwoBoneIk(leg.hip, leg.knee, leg.ankle, target, {0, 0, 1});
    EXPECT_GE(glm::dot(BendDirection(leg.hip, ik.knee, ik.ankle), old_bend), -1e-9) << i;
  }
}

TEST(TwoBoneIkTest, UnreachableTargetsStraightenTheLegWithoutNan) {
  const glm::dvec3 hip(0, 90, 0), knee(0, 50, 5), ankle(0, 10, 0);
  const double reach = glm::length(knee - hip) + glm::length(ankle - knee);
  for (const glm::dvec3& target :
       {glm::dvec3(0, -200, 0), glm::dvec3(300, 90, 0), glm::dvec3(0, 90, 0),  // on the hip
        glm::dvec3(0, 89.9, 0.1), glm::dvec3(1e9, -1e9, 0)}) {
    const TwoBoneIkResult ik = SolveTwoBoneIk(hip, knee, ankle, target, {0, 0, 1});
    for (double v : {ik.knee.x, ik.knee.y, ik.knee.z, ik.ankle.x, ik.ankle.y, ik.ankle.z,
                     ik.thigh_swing.w, ik.shin_swing.w}) {
      ASSERT_TRUE(std::isfinite(v)) << target.x << "," << target.y;
    }
    if (glm::length(target - hip) > reach) {
      EXPECT_FALSE(ik.reached);
      // Straight, pointing at the target.
      EXPECT_NEAR(glm::length(ik.ankle - hip), reach, 1e-12 * reach);
      EXPECT_LT(glm::length(glm::normalize(ik.ankle - hip) - glm::normalize(target - hip)), 1e-9);
    }
  }
}

TEST(TwoBoneIkTest, AStraightLegBendsTowardsTheHint) {
  const glm::dvec3 hip(0, 90, 0), knee(0, 50, 0), ankle(0, 10, 0);
  const TwoBoneIkResult ik = SolveTwoBoneIk(hip, knee, ankle, {0, 20, 0}, {0, 0, 1});
  EXPECT_TRUE(ik.reached);
  EXPECT_GT(ik.knee.z, 1.0);
  EXPECT_LT(glm::length(ik.ankle - glm::dvec3(0, 20, 0)), 1e-9);
}

TEST(TwoBoneIkTest, ZeroLengthBonesChangeNothing) {
  const glm::dvec3 p(1, 2, 3);
  const TwoBoneIkResult ik = SolveTwoBoneIk(p, p, p + glm::dvec3(0, -1, 0), {5, 5, 5}, {0, 0, 1});
  EXPECT_EQ(ik.thigh_swing, glm::dquat(1, 0, 0, 0));
  EXPECT_EQ(ik.shin_swing, glm::dquat(1, 0, 0, 0));
}

TEST(TwoBoneIkTest, RotationBetweenTurnsOneDirectionOntoAnother) {
  std::mt19937 rng(3);
  std::normal_distribution<double> normal;
  for (int i = 0; i < 500; ++i) {
    const glm::dvec3 a(normal(rng), normal(rng), normal(rng)), b(normal(rng), normal(rng), normal(rng));
    EXPECT_LT(glm::length(RotationBetween(a, b) * glm::normalize(a) - glm::normalize(b)), 1e-12);
    EXPECT_LT(glm::length(RotationBetween(a, -a) * glm::normalize(a) + glm::normalize(a)), 1e-12);
  }
  EXPECT_EQ(RotationBetween({0, 0, 0}, {1, 0, 0}), glm::dquat(1, 0, 0, 0));
}

}  // namespace
}  // namespace retarget
