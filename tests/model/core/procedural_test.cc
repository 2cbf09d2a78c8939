#include "model/core/procedural.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "model/core/canonical_skeleton.h"
#include "model/core/forward_kinematics.h"

namespace retarget {
namespace {

// Tolerances: the skeletons and motions are built in double from lengths of
// ~10-100 cm and angles; a position is a chain of at most ~7 rotations and
// additions, off by a few ulps of ~200 cm (~1e-13). 1e-9 (cm, or for unit
// quaternions and directions) holds that with margin on any CPU; a wrong
// proportion or pose is off by millimetres or more.

using ::testing::HasSubstr;

constexpr double kFps = 30.0;

Animation MustMake(std::string_view preset, std::string_view kind, int frames) {
  absl::StatusOr<Animation> animation = MakeProceduralAnimation(preset, kind, frames, kFps);
  EXPECT_TRUE(animation.ok()) << animation.status();
  return animation.ok() ? *std::move(animation) : Animation{};
}

double BoneLength(const Skeleton& s, int joint) {
  return glm::length(s.joints[joint].rest.translation);
}

TEST(ProceduralTest, HumanoidHasCanonicalJointsAndParents) {
  for (const std::string& preset : HumanoidPresetNames()) {
    SCOPED_TRACE(preset);
    absl::StatusOr<HumanoidProportions> p = HumanoidPreset(preset);
    ASSERT_TRUE(p.ok()) << p.status();
    const Skeleton s = MakeHumanoid(*p);
    ASSERT_EQ(s.size(), kCanonicalJointCount);
    EXPECT_TRUE(s.Validate().ok());
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      EXPECT_EQ(s.joints[c].name, kCanonicalNames[c]);
      EXPECT_EQ(s.joints[c].parent, kCanonicalParents[c]);
      EXPECT_EQ(s.joints[c].rest.rotation, glm::dquat(1, 0, 0, 0));
      const bool end = c == kHead || c == kLeftHand || c == kRightHand || c == kLeftToeBase ||
                       c == kRightToeBase;
      EXPECT_EQ(s.joints[c].end_site.has_value(), end) << kCanonicalNames[c];
    }
    // T-pose, Y up, facing +Z, standing on Y = 0, left on +X.
    const auto rest = RestWorld(s);
    EXPECT_NEAR(rest[kLeftToeBase].translation.y, 0.0, 1e-9);
    EXPECT_GT(rest[kLeftToeBase].translation.z, rest[kLeftFoot].translation.z);
    EXPECT_GT(rest[kLeftHand].translation.x, 0.0);
    EXPECT_LT(rest[kRightHand].translation.x, 0.0);
    EXPECT_NEAR(rest[kLeftHand].translation.y, rest[kLeftArm].translation.y, 1e-9);
    EXPECT_GT(rest[kHead].translation.y, rest[kNeck].translation.y);
  }
}

TEST(ProceduralTest, AverageIsAboutAdultHeight) {
  const Skeleton s = MakeHumanoid(HumanoidProportions{});
  const auto rest = RestWorld(s);
  const double crown = rest[kHead].translation.y + s.joints[kHead].end_site->y;
  EXPECT_GT(crown, 165.0);
  EXPECT_LT(crown, 185.0);
}

TEST(ProceduralTest, ProportionsChangeBoneLengths) {
  const Skeleton average = MakeHumanoid(*HumanoidPreset("average"));
  const Skeleton tall = MakeHumanoid(*HumanoidPreset("tall"));
  const Skeleton short_legs = MakeHumanoid(*HumanoidPreset("short_legs"));
  const Skeleton child = MakeHumanoid(*HumanoidPreset("child"));
  const Skeleton long_arms = MakeHumanoid(*HumanoidPreset("long_arms"));
  EXPECT_NEAR(BoneLength(tall, kLeftLeg), 1.12 * BoneLength(average, kLeftLeg), 1e-9);
  EXPECT_LT(BoneLength(short_legs, kLeftLeg), BoneLength(average, kLeftLeg));
  EXPECT_LT(BoneLength(short_legs, kRightFoot), BoneLength(average, kRightFoot));
  EXPECT_GT(BoneLength(short_legs, kSpine1), BoneLength(average, kSpine1));
  EXPECT_GT(BoneLength(long_arms, kLeftForeArm), BoneLength(average, kLeftForeArm));
  EXPECT_LT(BoneLength(child, kHead), BoneLength(average, kHead));
  EXPECT_LT(RestWorld(child)[kHead].translation.y, 0.75 * RestWorld(average)[kHead].translation.y);

  HumanoidProportions wide;
  wide.hip_width = 30.0;
  wide.shoulder_width = 50.0;
  const auto rest = RestWorld(MakeHumanoid(wide));
  EXPECT_NEAR(rest[kLeftUpLeg].translation.x - rest[kRightUpLeg].translation.x, 30.0, 1e-9);
  EXPECT_NEAR(rest[kLeftArm].translation.x - rest[kRightArm].translation.x, 50.0, 1e-9);
}

TEST(ProceduralTest, UnknownPresetAndKindListTheNames) {
  const auto preset = HumanoidPreset("giant");
  EXPECT_EQ(preset.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(preset.status().message(), HasSubstr("short_legs"));
  const Skeleton s = MakeHumanoid({});
  const auto motion = MakeProceduralMotion(s, "moonwalk", 10, kFps);
  EXPECT_EQ(motion.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(motion.status().message(), HasSubstr("walk, squat, wave, jump, turn"));
  EXPECT_EQ(MakeProceduralMotion(s, "walk", 0, kFps).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(MakeProceduralMotion(s, "walk", 10, 0.0).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ProceduralTest, RejectsNonCanonicalSkeleton) {
  Skeleton s = MakeHumanoid({});
  s.joints[kLeftLeg].name = "LeftKnee";
  const auto motion = MakeProceduralMotion(s, "walk", 10, kFps);
  EXPECT_EQ(motion.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(motion.status().message(), HasSubstr("LeftLeg"));
}

TEST(ProceduralTest, MotionsAreValidFiniteAndDeterministic) {
  for (const std::string& kind : ProceduralMotionKinds()) {
    SCOPED_TRACE(kind);
    const Animation a = MustMake("average", kind, 90);
    const Animation b = MustMake("average", kind, 90);
    EXPECT_EQ(a.source, "procedural:average:" + kind);
    EXPECT_EQ(a.motion.frame_count(), 90);
    EXPECT_EQ(a.motion.fps, kFps);
    EXPECT_TRUE(a.motion.Validate(a.skeleton).ok()) << a.motion.Validate(a.skeleton);
    EXPECT_EQ(a.motion.translations, b.motion.translations);
    EXPECT_EQ(a.motion.rotations, b.motion.rotations);
    for (const glm::dquat& q : a.motion.rotations) EXPECT_NEAR(glm::length(q), 1.0, 1e-9);
    // Non-root joints keep their rest translation.
    for (int f = 0; f < 90; ++f) {
      for (int j = 1; j < kCanonicalJointCount; ++j) {
        ASSERT_EQ(a.motion.translation(f, j), a.skeleton.joints[j].rest.translation);
      }
    }
  }
}

TEST(ProceduralTest, MotionsAreSmooth) {
  // No pops: no joint moves more than 20 cm between frames at 30 fps (6 m/s;
  // a walking swing foot peaks near 3 m/s, the jump's arm swing near 5 m/s).
  for (const std::string& kind : ProceduralMotionKinds()) {
    SCOPED_TRACE(kind);
    const Animation a = MustMake("average", kind, 200);
    const auto p = WorldPositions(a.skeleton, a.motion);
    double worst = 0.0;
    for (int f = 1; f < 200; ++f) {
      for (int j = 0; j < kCanonicalJointCount; ++j) {
        worst = std::max(worst, glm::length(p[f * kCanonicalJointCount + j] -
                                            p[(f - 1) * kCanonicalJointCount + j]));
      }
    }
    EXPECT_LT(worst, 20.0);
  }
}

TEST(ProceduralTest, FeetStayAboveTheFloor) {
  for (const std::string& preset : HumanoidPresetNames()) {
    for (const std::string& kind : ProceduralMotionKinds()) {
      SCOPED_TRACE(preset + " " + kind);
      const Animation a = MustMake(preset, kind, 240);
      const auto p = WorldPositions(a.skeleton, a.motion);
      double lowest = std::numeric_limits<double>::infinity();
      double highest_foot = -lowest;
      for (int f = 0; f < 240; ++f) {
        for (int j : {kLeftFoot, kLeftToeBase, kRightFoot, kRightToeBase}) {
          lowest = std::min(lowest, p[f * kCanonicalJointCount + j].y);
          highest_foot = std::max(highest_foot, p[f * kCanonicalJointCount + j].y);
        }
      }
      EXPECT_GE(lowest, -1.0);
      EXPECT_LT(lowest, 1.0);  // and they do touch it
    }
  }
}

TEST(ProceduralTest, WalkTravelsForwardWithPlantedFeet) {
  const Animation a = MustMake("average", "walk", 120);
  const auto p = WorldPositions(a.skeleton, a.motion);
  const glm::dvec3 start = p[kHips];
  const glm::dvec3 end = p[119 * kCanonicalJointCount + kHips];
  // 4 s of walking at 0.9 * 88 cm per 1.1 s: about 2.9 m.
  EXPECT_GT(end.z - start.z, 200.0);
  EXPECT_LT(std::abs(end.x - start.x), 5.0);
  // Each foot is planted (barely moving) on some frames and swings on others.
  for (int foot : {kLeftFoot, kRightFoot}) {
    int planted = 0;
    int swinging = 0;
    double max_knee = 0.0;
    for (int f = 1; f < 120; ++f) {
      const double speed = glm::length(p[f * kCanonicalJointCount + foot] -
                                       p[(f - 1) * kCanonicalJointCount + foot]);
      if (speed < 0.05) ++planted;
      if (speed > 3.0) ++swinging;
      max_knee = std::max(max_knee, glm::angle(a.motion.rotation(f, foot - 1)));
    }
    EXPECT_GT(planted, 40) << foot;
    EXPECT_GT(swinging, 20) << foot;
    EXPECT_GT(max_knee, glm::radians(20.0)) << "the knee bends";
  }
  // Arms swing: the left hand moves forward and back relative to the hips.
  double min_rel = 1e9;
  double max_rel = -1e9;
  for (int f = 0; f < 120; ++f) {
    const double rel =
        p[f * kCanonicalJointCount + kLeftHand].z - p[f * kCanonicalJointCount + kHips].z;
    min_rel = std::min(min_rel, rel);
    max_rel = std::max(max_rel, rel);
  }
  EXPECT_GT(max_rel - min_rel, 15.0);
}

TEST(ProceduralTest, JumpLeavesTheGroundAndLands) {
  const Animation a = MustMake("average", "jump", 90);
  const auto p = WorldPositions(a.skeleton, a.motion);
  const double rest_hips = a.skeleton.joints[kHips].rest.translation.y;
  double top = -1e9;
  double highest_lowest_foot = -1e9;
  for (int f = 0; f < 90; ++f) {
    top = std::max(top, p[f * kCanonicalJointCount + kHips].y);
    double lowest = 1e9;
    for (int j : {kLeftFoot, kLeftToeBase, kRightFoot, kRightToeBase}) {
      lowest = std::min(lowest, p[f * kCanonicalJointCount + j].y);
    }
    highest_lowest_foot = std::max(highest_lowest_foot, lowest);
  }
  EXPECT_GT(top, rest_hips + 10.0);
  EXPECT_GT(highest_lowest_foot, 8.0);  // both feet in the air
  // Lands: standing again at the end of the cycle (2.2 s = 66 frames): the
  // toe back on Y = 0 to rounding (measured 1.8e-15 cm).
  EXPECT_NEAR(p[65 * kCanonicalJointCount + kLeftToeBase].y, 0.0, 1e-9);
}

TEST(ProceduralTest, SquatGoesDownAndUp) {
  const Animation a = MustMake("average", "squat", 90);  // one 3 s cycle
  const auto p = WorldPositions(a.skeleton, a.motion);
  const double rest_hips = a.skeleton.joints[kHips].rest.translation.y;
  EXPECT_LT(p[45 * kCanonicalJointCount + kHips].y, rest_hips - 25.0);
  EXPECT_GT(p[0 * kCanonicalJointCount + kHips].y, rest_hips - 2.0);
}

TEST(ProceduralTest, WaveRaisesTheRightHand) {
  const Animation a = MustMake("average", "wave", 60);
  const auto p = WorldPositions(a.skeleton, a.motion);
  double min_x = 1e9;
  double max_x = -1e9;
  for (int f = 0; f < 60; ++f) {
    const glm::dvec3& hand = p[f * kCanonicalJointCount + kRightHand];
    EXPECT_GT(hand.y, p[f * kCanonicalJointCount + kHead].y);
    min_x = std::min(min_x, hand.x);
    max_x = std::max(max_x, hand.x);
  }
  EXPECT_GT(max_x - min_x, 10.0);  // it waves
}

TEST(ProceduralTest, TurnRotatesInPlace) {
  const Animation a = MustMake("average", "turn", 61);  // 2 s at 90 deg/s
  const auto p = WorldPositions(a.skeleton, a.motion);
  const glm::dvec3 start = p[kHips];
  for (int f = 0; f < 61; ++f) {
    glm::dvec3 d = p[f * kCanonicalJointCount + kHips] - start;
    d.y = 0.0;
    EXPECT_LT(glm::length(d), 1e-9);
  }
  const glm::dvec3 forward = a.motion.rotation(60, kHips) * glm::dvec3(0, 0, 1);
  EXPECT_NEAR(forward.x, 0.0, 1e-9);  // turned 180 degrees
  EXPECT_NEAR(forward.z, -1.0, 1e-9);
}

}  // namespace
}  // namespace retarget
