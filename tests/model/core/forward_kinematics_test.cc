#include "model/core/forward_kinematics.h"

#include <gtest/gtest.h>
#include <glm/gtc/quaternion.hpp>

namespace retarget {
namespace {

// Tolerances (double precision): two or three levels of exact offsets and
// right-angle rotations (whose sines and cosines are rounded once): a few eps of
// values <= 4: 1e-12.

Skeleton Chain() {
  Skeleton s;
  s.joints.push_back({"root", -1, {{0, 1, 0}, {1, 0, 0, 0}, {1, 1, 1}}, {}, {}});
  s.joints.push_back({"a", 0, {{0, 2, 0}, {1, 0, 0, 0}, {1, 1, 1}}, {}, {}});
  s.joints.push_back({"b", 1, {{1, 0, 0}, {1, 0, 0, 0}, {1, 1, 1}}, {}, {}});
  return s;
}

TEST(ForwardKinematicsTest, RestChainAddsOffsets) {
  const auto world = RestWorld(Chain());
  EXPECT_DOUBLE_EQ(world[2].translation.x, 1.0);
  EXPECT_DOUBLE_EQ(world[2].translation.y, 3.0);
}

TEST(ForwardKinematicsTest, RotationOfParentMovesChild) {
  const Skeleton s = Chain();
  Motion m = RestMotion(s, 1, 30);
  // 90 degrees about Z at joint a turns b's +X offset into +Y.
  m.rotation(0, 1) = glm::angleAxis(glm::radians(90.0), glm::dvec3(0, 0, 1));
  const auto p = WorldPositions(s, m);
  EXPECT_NEAR(p[2].x, 0.0, 1e-12);
  EXPECT_NEAR(p[2].y, 4.0, 1e-12);
}

TEST(ForwardKinematicsTest, RootParentTransformApplies) {
  Skeleton s = Chain();
  s.root_parent.scale = glm::dvec3(0.01);
  const auto world = RestWorld(s);
  EXPECT_NEAR(world[2].translation.y, 0.03, 1e-12);
}

TEST(SkeletonTest, ValidateRejectsDuplicateNames) {
  Skeleton s = Chain();
  s.joints[2].name = "a";
  const absl::Status status = s.Validate();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("'a'"), std::string::npos);
}

TEST(SkeletonTest, StripNamespace) {
  EXPECT_EQ(StripNamespace("newVegas:Hips"), "Hips");
  EXPECT_EQ(StripNamespace("Hips"), "Hips");
}

}  // namespace
}  // namespace retarget
