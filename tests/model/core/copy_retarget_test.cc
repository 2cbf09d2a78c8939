#include "model/core/copy_retarget.h"

#include <filesystem>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/bvh.h"
#include "model/core/forward_kinematics.h"
#include "model/core/joint_map.h"
#include "model/core/procedural.h"
#include "tests/model/core/humanoid_fixtures.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

// Tolerances (double precision, eps = 2.2e-16): a position is a chain of
// forward kinematics, each level a quaternion rotation and an add, ~10 eps of
// the magnitude per level; chains of <= ~12 levels and positions <= ~600 cm
// (a running clip's travel) give ~2e-11 cm, so 1e-9 cm for a copy that must
// reproduce positions exactly (self copy, a scaled body; the Mixamo self copy
// was held to 1e-6 and measures 3.6e-13 to 7.2e-13). The 100 cm on Aj ->
// BigVegas is no rounding bound but a sanity check of copy against the real
// target's motion (measured 15.0 cm).

using ::retarget::testing::BuildSkeleton;
using ::retarget::testing::MixamoSpecs;
using ::retarget::testing::RandomMotion;

// The canonical joints plus the root are animated; extras stay at rest.
std::vector<int> AnimatedJoints(const JointMap& map) {
  std::vector<int> out;
  for (const CanonicalBinding& b : map.bindings) out.push_back(b.joint);
  return out;
}

double MaxDistance(const std::vector<glm::dvec3>& a, const std::vector<glm::dvec3>& b) {
  EXPECT_EQ(a.size(), b.size());
  double worst = 0.0;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) {
    worst = std::max(worst, glm::length(a[i] - b[i]));
  }
  return worst;
}

std::vector<glm::dvec3> CanonicalPositions(const Skeleton& s, const JointMap& map,
                                           const Motion& m) {
  std::vector<glm::dvec3> out;
  for (const Transform& t : CanonicalWorldTransforms(s, map, m)) out.push_back(t.translation);
  return out;
}

struct Variant {
  const char* label;
  std::string prefix;
  bool pelvis;
  bool rest_rotations;
};

TEST(CopyRetargetTest, CopyOntoItselfReproducesWorldPositions) {
  for (const Variant& v :
       {Variant{"plain", "", false, false}, Variant{"namespace+pelvis", "mixamorig:", true, false},
        Variant{"rest rotations", "", true, true}}) {
    Animation source;
    source.skeleton = BuildSkeleton(MixamoSpecs(v.pelvis), v.prefix, v.rest_rotations, 3);
    const absl::StatusOr<JointMap> map = MapToCanonical(source.skeleton);
    ASSERT_TRUE(map.ok()) << map.status();
    source.motion = RandomMotion(source.skeleton, 5, AnimatedJoints(*map));
    const absl::StatusOr<Motion> out = CopyRetarget(source, *map, source.skeleton, *map);
    ASSERT_TRUE(out.ok()) << out.status();
    ASSERT_TRUE(out->Validate(source.skeleton).ok());
    EXPECT_EQ(out->frame_count(), 5);
    EXPECT_LT(MaxDistance(WorldPositions(source.skeleton, *out),
                          WorldPositions(source.skeleton, source.motion)),
              1e-9)
        << v.label;
  }
}

TEST(CopyRetargetTest, ScaledCharacterFollowsRotationsAndScaledRoot) {
  Animation source;
  source.skeleton = BuildSkeleton(MixamoSpecs(false));
  const absl::StatusOr<JointMap> source_map = MapToCanonical(source.skeleton);
  ASSERT_TRUE(source_map.ok()) << source_map.status();
  source.motion = RandomMotion(source.skeleton, 4, AnimatedJoints(*source_map));
  // Half size, with a Pelvis, a namespace and glTF-like rest rotations.
  const Skeleton target = BuildSkeleton(MixamoSpecs(true, 0.5), "newVegas:", true, 11);
  const absl::StatusOr<JointMap> target_map = MapToCanonical(target);
  ASSERT_TRUE(target_map.ok()) << target_map.status();
  const absl::StatusOr<Motion> out = CopyRetarget(source, *source_map, target, *target_map);
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->joint_count, target.size());
  // Same proportions at half size: every canonical position is half the source's
  // (the ground is at 0 for both).
  const auto src = CanonicalPositions(source.skeleton, *source_map, source.motion);
  auto tgt = CanonicalPositions(target, *target_map, *out);
  for (glm::dvec3& p : tgt) p *= 2.0;
  EXPECT_LT(MaxDistance(src, tgt), 1e-9);
}

TEST(CopyRetargetTest, RootParentAndGroundOffsetAreHonoured) {
  Animation source;
  source.skeleton = BuildSkeleton(MixamoSpecs(false));
  const absl::StatusOr<JointMap> map = MapToCanonical(source.skeleton);
  ASSERT_TRUE(map.ok());
  source.motion = RandomMotion(source.skeleton, 3, AnimatedJoints(*map));
  // The same character in metres under a Z-up armature turned to Y-up.
  Skeleton target = source.skeleton;
  target.root_parent.scale = glm::dvec3(0.01);
  target.root_parent.rotation = glm::angleAxis(glm::radians(-90.0), glm::dvec3(1, 0, 0));
  target.joints[0].rest.translation = glm::dvec3(0, 0, 100);  // Z-up file
  target.joints[0].rest.rotation = glm::angleAxis(glm::radians(90.0), glm::dvec3(1, 0, 0));
  const absl::StatusOr<Motion> out = CopyRetarget(source, *map, target, *map);
  ASSERT_TRUE(out.ok()) << out.status();
  auto tgt = CanonicalPositions(target, *map, *out);
  for (glm::dvec3& p : tgt) p *= 100.0;
  EXPECT_LT(MaxDistance(CanonicalPositions(source.skeleton, *map, source.motion), tgt), 1e-9);
}

// A non-canonical target joint follows the first source joint of its name
// without namespace; canonical joints and names the source lacks follow none.
TEST(SameNameJointsTest, FollowsTheFirstSourceJointOfTheSameNameWithoutNamespace) {
  Skeleton source = MakeHumanoid(HumanoidProportions());
  Skeleton target = source;
  auto add = [](Skeleton* skeleton, const std::string& name) {
    Joint joint;
    joint.name = name;
    joint.parent = 0;
    joint.rest.translation = glm::dvec3(0.0, 5.0, 0.0);
    skeleton->joints.push_back(joint);
    return skeleton->size() - 1;
  };
  const int first = add(&source, "a:Prop");
  const int second = add(&source, "b:Prop");
  const int prop = add(&target, "rig:Prop");
  const int lone = add(&target, "Lonely");
  ASSERT_TRUE(source.Validate().ok());
  const absl::StatusOr<JointMap> map = MapToCanonical(target);
  ASSERT_TRUE(map.ok()) << map.status();
  const SameNameJoints same(source, target, *map);
  ASSERT_TRUE(same.any());
  // The source at rest, but the two props turned differently.
  std::vector<Transform> world = RestWorld(source);
  world[first].rotation = glm::angleAxis(0.5, glm::dvec3(0.0, 1.0, 0.0));
  world[second].rotation = glm::angleAxis(1.0, glm::dvec3(0.0, 1.0, 0.0));
  std::vector<std::optional<glm::dquat>> deltas;
  same.Deltas(world, &deltas);
  ASSERT_EQ(deltas.size(), static_cast<size_t>(target.size()));
  ASSERT_TRUE(deltas[prop].has_value());
  EXPECT_NEAR(glm::angle(*deltas[prop]), 0.5, 1e-12) << "follows a:Prop, the first";
  EXPECT_FALSE(deltas[lone].has_value());
  EXPECT_FALSE(deltas[0].has_value()) << "the hips are canonical";
}

TEST(CopyRetargetTest, RejectsMapsOfAnotherSkeleton) {
  Animation source;
  source.skeleton = BuildSkeleton(MixamoSpecs(false));
  source.motion = RestMotion(source.skeleton, 2, 30);
  JointMap bad;
  const absl::StatusOr<Motion> out = CopyRetarget(source, bad, source.skeleton, bad);
  EXPECT_EQ(out.status().code(), absl::StatusCode::kInvalidArgument);
}

// --- Real files -------------------------------------------------------------

absl::StatusOr<Animation> Read(const std::string& path) { return ReadBvh(path); }

TEST(CopyRetargetDataTest, MixamoSelfCopyReproducesPositions) {
  REQUIRE_UNPACKED_DATA();
  const std::string dir = ::retarget::testing::UnpackedDataDir() + "/mixamo";
  for (const char* character : {"Aj", "BigVegas", "Goblin_m", "Kaya", "Mremireh_m", "Vampire_m"}) {
    const std::string path = dir + "/" + character + "/Running.bvh";
    if (!std::filesystem::exists(path)) continue;
    absl::StatusOr<Animation> a = Read(path);
    ASSERT_TRUE(a.ok()) << a.status();
    const absl::StatusOr<JointMap> map = MapToCanonical(a->skeleton);
    ASSERT_TRUE(map.ok()) << character << ": " << map.status();
    const absl::StatusOr<Motion> out = CopyRetarget(*a, *map, a->skeleton, *map);
    ASSERT_TRUE(out.ok()) << out.status();
    // Folded joints (Pelvis, *_split) copy their own rotation by name, so the
    // self copy reproduces every joint of the file as read, not just the 22.
    const double err =
        MaxDistance(WorldPositions(a->skeleton, *out), WorldPositions(a->skeleton, a->motion));
    EXPECT_LT(err, 1e-9) << character;
    std::printf("self copy %s: max position error %.3g cm over %d frames, all joints\n", character,
                err, a->motion.frame_count());
  }
}

TEST(CopyRetargetDataTest, AjToBigVegasRuns) {
  REQUIRE_UNPACKED_DATA();
  const std::string dir = ::retarget::testing::UnpackedDataDir() + "/mixamo";
  const absl::StatusOr<Animation> aj = Read(dir + "/Aj/Running.bvh");
  const absl::StatusOr<Animation> vegas = Read(dir + "/BigVegas/Running.bvh");
  ASSERT_TRUE(aj.ok()) << aj.status();
  ASSERT_TRUE(vegas.ok()) << vegas.status();
  const absl::StatusOr<JointMap> aj_map = MapToCanonical(aj->skeleton);
  const absl::StatusOr<JointMap> vegas_map = MapToCanonical(vegas->skeleton);
  ASSERT_TRUE(aj_map.ok() && vegas_map.ok());
  const absl::StatusOr<Motion> out = CopyRetarget(*aj, *aj_map, vegas->skeleton, *vegas_map);
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_TRUE(out->Validate(vegas->skeleton).ok());
  EXPECT_EQ(out->frame_count(), aj->motion.frame_count());
  EXPECT_EQ(out->fps, aj->motion.fps);
  // Against Mixamo's own retarget (ground truth), report the mean error.
  const auto got = CanonicalPositions(vegas->skeleton, *vegas_map, *out);
  const auto want = CanonicalPositions(vegas->skeleton, *vegas_map, vegas->motion);
  ASSERT_EQ(got.size(), want.size());
  double sum = 0.0;
  for (size_t i = 0; i < got.size(); ++i) sum += glm::length(got[i] - want[i]);
  std::printf("Aj->BigVegas Running copy: mean canonical position error %.2f cm\n",
              sum / got.size());
  EXPECT_LT(sum / got.size(), 100.0);
}

}  // namespace
}  // namespace retarget
