// Mapping by shape must find, in every real file whose names map, the joints
// the names give; and nothing in a quadruped.
#include "model/core/humanoid_topology.h"

#include <filesystem>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "model/core/gltf.h"
#include "model/core/joint_map.h"
#include "model/core/motion_io.h"
#include "tests/model/core/capture_conventions.h"
#include "tests/model/core/humanoid_fixtures.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

TEST(HumanoidTopologyTest, NameSidesMustCoverEveryJoint) {
  const Skeleton s = testing::BuildSkeleton(testing::MixamoSpecs());
  const absl::StatusOr<TopologyBindings> shape = BindByTopology(s, {'L'});
  EXPECT_EQ(shape.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(HumanoidTopologyTest, AStarOfBonesIsNoHumanoid) {
  Skeleton s = testing::BuildSkeleton(testing::MixamoSpecs());
  for (int j = 1; j < s.size(); ++j) s.joints[j].parent = 0;
  const absl::StatusOr<TopologyBindings> shape =
      BindByTopology(s, std::vector<char>(s.joints.size(), 0));
  EXPECT_EQ(shape.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(shape.status().message(), HasSubstr("no two mirrored leg chains"));
}

TEST(HumanoidTopologyTest, HundredsOfLimbLikeChildrenStayBounded) {
  // 300 three-joint chains on the hips before the legs: only the longest
  // limbs of a joint are paired, and the body is still found.
  const std::vector<testing::JointSpec> humanoid = testing::MixamoSpecs();
  std::vector<testing::JointSpec> specs = {humanoid[0]};
  for (int i = 0; i < 300; ++i) {
    const std::string a = absl::StrCat("Prop", i, "_a");
    specs.push_back({a, "Hips", {0.1 * i, 0, -30}});
    specs.push_back({absl::StrCat("Prop", i, "_b"), a, {0, 0, -1}});
    specs.push_back({absl::StrCat("Prop", i, "_c"), absl::StrCat("Prop", i, "_b"), {0, 0, -1}});
  }
  specs.insert(specs.end(), humanoid.begin() + 1, humanoid.end());
  const Skeleton s = testing::BuildSkeleton(specs);
  const absl::StatusOr<TopologyBindings> shape =
      BindByTopology(s, std::vector<char>(s.joints.size(), 0));
  ASSERT_TRUE(shape.ok()) << shape.status();
  EXPECT_EQ(s.joints[shape->joints[kLeftUpLeg]].name, "LeftUpLeg");
  EXPECT_EQ(s.joints[shape->joints[kRightHand]].name, "RightHand");
}

// The joints the shape decides (the rest come from the same hierarchy rules
// either way).
constexpr int kShapeJoints[] = {kHips,     kSpine2,       kHead,      kLeftUpLeg, kLeftLeg,
                                kLeftFoot, kRightUpLeg,   kRightLeg,  kRightFoot, kLeftArm,
                                kLeftForeArm, kLeftHand,  kRightArm,  kRightForeArm, kRightHand};

// Every file under `dir` whose names map: renamed so that no rule knows a
// name, it maps by shape onto the same joints. Returns how many did.
int ExpectShapeAgreesWithNames(const std::string& dir) {
  int agreed = 0;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    const std::string ext = entry.path().extension().string();
    if (ext != ".bvh" && ext != ".glb") continue;
    const std::string file = entry.path().string();
    const absl::StatusOr<Animation> animation = ReadMotionFile(file, MotionReadOptions{});
    if (!animation.ok()) continue;  // files that are not humanoids or not animated
    const absl::StatusOr<JointMap> by_name = MapToCanonical(animation->skeleton);
    if (!by_name.ok()) continue;
    const Animation renamed = testing::Renamed(*animation);
    const absl::StatusOr<JointMap> by_shape =
        MapToCanonical(renamed.skeleton, {}, &renamed.motion);
    EXPECT_TRUE(by_shape.ok()) << file << ": " << by_shape.status();
    if (!by_shape.ok()) continue;
    // The same joint, or one at its point (CMU's wrist, where the thumb
    // branches, and its lhand below at the same place).
    const auto rest = CanonicalRestTransforms(animation->skeleton, *by_name);
    const auto shape_rest = CanonicalRestTransforms(animation->skeleton, *by_shape);
    const double height = glm::length(rest[kHead].translation - rest[kLeftFoot].translation);
    bool same = true;
    for (int c : kShapeJoints) {
      const bool agrees =
          by_shape->bindings[c].joint == by_name->bindings[c].joint ||
          glm::length(shape_rest[c].translation - rest[c].translation) < 1e-6 * height;
      EXPECT_TRUE(agrees) << file << ": " << kCanonicalNames[c] << " by shape is '"
                          << animation->skeleton.joints[by_shape->bindings[c].joint].name
                          << "', by name '"
                          << animation->skeleton.joints[by_name->bindings[c].joint].name << "'";
      same = same && agrees;
    }
    agreed += same;
  }
  return agreed;
}

TEST(HumanoidTopologyDataTest, ShapeFindsWhatNamesFindInEveryRealFile) {
  REQUIRE_SHARED_DATA();
  REQUIRE_UNPACKED_DATA();
  const int shared = ExpectShapeAgreesWithNames(testing::SharedDataDir() + "/bvh");
  const int rest = ExpectShapeAgreesWithNames(testing::UnpackedDataDir() + "/mixamo/rest");
  const int gltf = ExpectShapeAgreesWithNames(testing::SharedDataDir() + "/gltf");
  std::printf("shape agrees with names: %d shared BVH, %d Mixamo rest, %d glTF\n", shared, rest,
              gltf);
  EXPECT_EQ(shared, 1 + 9 + 15 + 2);  // every shared BVH (JointMapDataTest counts them)
  EXPECT_EQ(rest, 6);
  EXPECT_GE(gltf, 5);  // the humanoids (JointMapDataTest.GltfHumanoidsMapAndFoxIsRefused)
}

TEST(HumanoidTopologyDataTest, ShapeFindsWhatNamesFindInEveryForeignCapture) {
  REQUIRE_UNPACKED_DATA();
  const std::string dir = testing::UnpackedDataDir() + "/foreign-mocap";
  if (!fs::exists(dir)) GTEST_SKIP() << dir << " not unpacked (needs foreign-mocap.tar.gz)";
  const int agreed = ExpectShapeAgreesWithNames(dir);
  std::printf("shape agrees with names in %d foreign captures\n", agreed);
  EXPECT_EQ(agreed, 24 + 6 + 3);  // bandai/, animated-drawings/, cmu/
}

}  // namespace
}  // namespace retarget
