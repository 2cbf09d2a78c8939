#include "model/core/skeleton.h"

#include <cmath>
#include <limits>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace retarget {
namespace {

using ::testing::HasSubstr;

Skeleton Chain(const std::vector<std::string>& names) {
  Skeleton skeleton;
  for (size_t i = 0; i < names.size(); ++i) {
    Joint joint;
    joint.name = names[i];
    joint.parent = static_cast<int>(i) - 1;
    joint.rest.translation = glm::dvec3(0.0, 10.0, 0.0);
    skeleton.joints.push_back(joint);
  }
  return skeleton;
}

TEST(SkeletonTest, ValidateAcceptsAChainAndNamesEachProblem) {
  EXPECT_TRUE(Chain({"mixamorig:Hips", "mixamorig:Spine", "mixamorig:Spine1"}).Validate().ok());
  EXPECT_THAT(std::string(Skeleton().Validate().message()), HasSubstr("no joints"));
  EXPECT_THAT(std::string(Chain({"Hips", ""}).Validate().message()),
              HasSubstr("joint 1 has an empty name"));
  // The first name seen twice, however many repeat (names share long prefixes).
  EXPECT_THAT(std::string(Chain({"mixamorig:Hips", "mixamorig:Spine", "mixamorig:Neck",
                                 "mixamorig:Spine", "mixamorig:Hips"})
                              .Validate()
                              .message()),
              HasSubstr("joint name 'mixamorig:Spine' appears more than once"));
  Skeleton forward = Chain({"Hips", "Spine"});
  forward.joints[0].parent = 1;
  EXPECT_THAT(std::string(forward.Validate().message()),
              HasSubstr("joint 'Hips' has parent index 1; parents must precede children"));
  Skeleton nan = Chain({"Hips", "Spine"});
  nan.joints[1].rest.translation.x = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(std::string(nan.Validate().message()),
              HasSubstr("joint 'Spine' has a non-finite rest value"));
}

}  // namespace
}  // namespace retarget
