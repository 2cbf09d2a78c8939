#include "model/core/canonical_pose.h"

#include <gtest/gtest.h>
#include <glm/gtc/quaternion.hpp>

#include "model/core/forward_kinematics.h"
#include "model/core/procedural.h"

namespace retarget {
namespace {

// Tolerances (double precision): a pose written and read back through a few
// levels of the hierarchy is a few eps per level of values <= ~100 cm (and of
// unit quaternions): 1e-12; a wrong joint or order is O(1).

TEST(TargetPoseWriterTest, IdentityPoseAtRestHipsWritesTheRestPose) {
  const Skeleton s = MakeHumanoid({});
  const absl::StatusOr<JointMap> map = MapToCanonical(s);
  ASSERT_TRUE(map.ok()) << map.status();
  absl::StatusOr<TargetPoseWriter> writer = TargetPoseWriter::Create(s, *map);
  ASSERT_TRUE(writer.ok()) << writer.status();
  CanonicalPose pose;
  pose.hips_position = RestWorld(s)[0].translation;
  Motion m = RestMotion(s, 1, 30.0);
  m.rotation(0, 3) = glm::angleAxis(1.0, glm::dvec3(1, 0, 0));  // overwritten below
  writer->Write(pose, nullptr, 0, &m);
  const Motion rest = RestMotion(s, 1, 30.0);
  for (int j = 0; j < s.size(); ++j) {
    EXPECT_NEAR(glm::length(m.translation(0, j) - rest.translation(0, j)), 0.0, 1e-12) << j;
    EXPECT_NEAR(std::abs(glm::dot(m.rotation(0, j), rest.rotation(0, j))), 1.0, 1e-12) << j;
  }
}

TEST(TargetPoseWriterTest, WorldDeltaOfAJointIsItsWorldRotationChange) {
  const Skeleton s = MakeHumanoid({});
  const absl::StatusOr<JointMap> map = MapToCanonical(s);
  ASSERT_TRUE(map.ok());
  absl::StatusOr<TargetPoseWriter> writer = TargetPoseWriter::Create(s, *map);
  ASSERT_TRUE(writer.ok());
  CanonicalPose pose;
  pose.hips_position = glm::dvec3(5, 90, -3);
  const glm::dquat turn = glm::angleAxis(0.7, glm::dvec3(0, 1, 0));
  const glm::dquat bend = glm::angleAxis(0.4, glm::dvec3(1, 0, 0));
  pose.world_delta[kHips] = turn;
  pose.world_delta[kSpine] = turn;
  pose.world_delta[kLeftForeArm] = bend;  // its parent chain keeps the rest
  Motion m = RestMotion(s, 1, 30.0);
  writer->Write(pose, nullptr, 0, &m);
  std::vector<Transform> world;
  FrameWorld(s, m, 0, &world);
  const std::vector<Transform> rest = RestWorld(s);
  EXPECT_NEAR(glm::length(world[kHips].translation - pose.hips_position), 0.0, 1e-12);
  for (int c : {kHips, kSpine, kLeftForeArm}) {
    const glm::dquat delta = world[c].rotation * glm::inverse(rest[c].rotation);
    EXPECT_NEAR(std::abs(glm::dot(delta, pose.world_delta[c])), 1.0, 1e-12) << c;
  }
}

TEST(TargetPoseWriterTest, RejectsAMapOfAnotherSkeleton) {
  const Skeleton s = MakeHumanoid({});
  JointMap map;  // every binding -1
  const absl::StatusOr<TargetPoseWriter> writer = TargetPoseWriter::Create(s, map);
  EXPECT_EQ(writer.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(writer.status().message().find("Hips"), std::string::npos);
}

}  // namespace
}  // namespace retarget
