#include "model/core/joint_map.h"

#include <filesystem>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/bvh.h"
#include "model/core/forward_kinematics.h"
#include "model/core/gltf.h"
#include "tests/model/core/humanoid_fixtures.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

// Tolerances (double precision): rest positions are sums of a few exactly
// representable offsets (integers in cm), off by at most an ulp or two of
// ~100 cm (1.4e-14): 1e-12; world transforms through a posed chain are ~10 eps
// of their magnitude per level: 1e-9 cm for positions, 1e-12 for |q1.q2|.

using ::retarget::testing::BuildSkeleton;
using ::retarget::testing::JointSpec;
using ::retarget::testing::MixamoSpecs;
using ::testing::HasSubstr;
using ::testing::Not;

std::string BoundName(const Skeleton& s, const JointMap& map, int c) {
  return s.joints[map.bindings[c].joint].name;
}

std::string Notes(const JointMap& map) {
  std::string out;
  for (const std::string& note : map.notes) out += note + "\n";
  return out;
}

TEST(JointMapTest, MixamoNamesMapToThemselves) {
  const Skeleton s = BuildSkeleton(MixamoSpecs());
  const absl::StatusOr<JointMap> map = MapToCanonical(s);
  ASSERT_TRUE(map.ok()) << map.status();
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    EXPECT_EQ(BoundName(s, *map, c), kCanonicalNames[c]);
    EXPECT_FALSE(map->bindings[c].synthesized);
  }
  EXPECT_THAT(Notes(*map), HasSubstr("folded 'Spine1_split' into the Spine1-Spine2 bone"));
}

TEST(JointMapTest, NamespacesAndGltfPrefixesAreStripped) {
  for (const std::string prefix : {"newVegas:", "mixamorig:", "mixamorig"}) {
    const Skeleton s = BuildSkeleton(MixamoSpecs(/*pelvis=*/true), prefix);
    const absl::StatusOr<JointMap> map = MapToCanonical(s);
    ASSERT_TRUE(map.ok()) << prefix << ": " << map.status();
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      EXPECT_EQ(BoundName(s, *map, c), prefix + std::string(kCanonicalNames[c]));
    }
    EXPECT_THAT(Notes(*map), HasSubstr("folded '" + prefix + "Pelvis' into the Hips-LeftUpLeg"));
  }
}

TEST(JointMapTest, CollarBesideShoulderIsNotTakenForIt) {
  std::vector<JointSpec> specs = MixamoSpecs();
  specs.push_back({"Left_Collar", "Spine2", {3, 8, 0}});  // BigVegas cloth bone
  const Skeleton s = BuildSkeleton(specs, "newVegas:");
  const absl::StatusOr<JointMap> map = MapToCanonical(s);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(BoundName(s, *map, kLeftShoulder), "newVegas:LeftShoulder");
}

// Hips LHipJoint LeftUpLeg ... LowerBack Spine Spine1 Neck Neck1 Head ...
std::vector<JointSpec> CmuSpecs() {
  return {
      {"Hips", "", {0, 90, 0}},
      {"LHipJoint", "Hips", {5, -3, 0}},
      {"LeftUpLeg", "LHipJoint", {5, -3, 0}},
      {"LeftLeg", "LeftUpLeg", {0, -40, 0}},
      {"LeftFoot", "LeftLeg", {0, -40, 0}},
      {"LeftToeBase", "LeftFoot", {0, -3, 10}},
      {"RHipJoint", "Hips", {-5, -3, 0}},
      {"RightUpLeg", "RHipJoint", {-5, -3, 0}},
      {"RightLeg", "RightUpLeg", {0, -40, 0}},
      {"RightFoot", "RightLeg", {0, -40, 0}},
      {"RightToeBase", "RightFoot", {0, -3, 10}},
      {"LowerBack", "Hips", {0, 5, 0}},
      {"Spine", "LowerBack", {0, 10, 0}},
      {"Spine1", "Spine", {0, 10, 0}},
      {"Neck", "Spine1", {0, 5, 0}},
      {"Neck1", "Neck", {0, 5, 0}},
      {"Head", "Neck1", {0, 5, 0}},
      {"LeftShoulder", "Spine1", {2, 5, 0}},
      {"LeftArm", "LeftShoulder", {10, 0, 0}},
      {"LeftForeArm", "LeftArm", {25, 0, 0}},
      {"LeftHand", "LeftForeArm", {25, 0, 0}},
      {"LeftFingerBase", "LeftHand", {3, 0, 0}},
      {"LThumb", "LeftHand", {2, 0, 2}},
      {"RightShoulder", "Spine1", {-2, 5, 0}},
      {"RightArm", "RightShoulder", {-10, 0, 0}},
      {"RightForeArm", "RightArm", {-25, 0, 0}},
      {"RightHand", "RightForeArm", {-25, 0, 0}},
      {"RThumb", "RightHand", {-2, 0, 2}},
  };
}

TEST(JointMapTest, CmuSpineIsLowerBackSpineSpine1) {
  const Skeleton s = BuildSkeleton(CmuSpecs());
  const absl::StatusOr<JointMap> map = MapToCanonical(s);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(BoundName(s, *map, kSpine), "LowerBack");
  EXPECT_EQ(BoundName(s, *map, kSpine1), "Spine");
  EXPECT_EQ(BoundName(s, *map, kSpine2), "Spine1");
  EXPECT_EQ(BoundName(s, *map, kNeck), "Neck");
  EXPECT_EQ(BoundName(s, *map, kLeftUpLeg), "LeftUpLeg");
  EXPECT_EQ(BoundName(s, *map, kRightHand), "RightHand");
  EXPECT_THAT(Notes(*map), HasSubstr("folded 'LHipJoint' into the Hips-LeftUpLeg bone"));
  EXPECT_THAT(Notes(*map), HasSubstr("folded 'Neck1' into the Neck-Head bone"));
}

TEST(JointMapTest, BandaiTwoSpineJointsSynthesizeTheMiddleOne) {
  const Skeleton s = BuildSkeleton({
      {"joint_Root", "", {0, 0, 0}},
      {"Hips", "joint_Root", {0, 95, 0}},
      {"Spine", "Hips", {0, 10, 0}},
      {"Chest", "Spine", {0, 20, 2}},
      {"Neck", "Chest", {0, 20, 0}},
      {"Head", "Neck", {0, 10, 0}},
      {"Shoulder_L", "Chest", {3, 15, 0}},
      {"UpperArm_L", "Shoulder_L", {10, 0, 0}},
      {"LowerArm_L", "UpperArm_L", {25, 0, 0}},
      {"Hand_L", "LowerArm_L", {25, 0, 0}},
      {"Shoulder_R", "Chest", {-3, 15, 0}},
      {"UpperArm_R", "Shoulder_R", {-10, 0, 0}},
      {"LowerArm_R", "UpperArm_R", {-25, 0, 0}},
      {"Hand_R", "LowerArm_R", {-25, 0, 0}},
      {"UpperLeg_L", "Hips", {10, -5, 0}},
      {"LowerLeg_L", "UpperLeg_L", {0, -40, 0}},
      {"Foot_L", "LowerLeg_L", {0, -45, 0}},
      {"Toes_L", "Foot_L", {0, -5, 10}},
      {"UpperLeg_R", "Hips", {-10, -5, 0}},
      {"LowerLeg_R", "UpperLeg_R", {0, -40, 0}},
      {"Foot_R", "LowerLeg_R", {0, -45, 0}},
      {"Toes_R", "Foot_R", {0, -5, 10}},
  });
  const absl::StatusOr<JointMap> map = MapToCanonical(s);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(BoundName(s, *map, kHips), "Hips");
  EXPECT_EQ(BoundName(s, *map, kSpine), "Spine");
  EXPECT_EQ(BoundName(s, *map, kSpine2), "Chest");
  EXPECT_EQ(BoundName(s, *map, kLeftArm), "UpperArm_L");
  EXPECT_EQ(BoundName(s, *map, kRightToeBase), "Toes_R");
  EXPECT_TRUE(map->bindings[kSpine1].synthesized);
  EXPECT_EQ(BoundName(s, *map, kSpine1), "Spine");
  const auto rest = CanonicalRestTransforms(s, *map);
  EXPECT_NEAR(rest[kSpine1].translation.y, 95 + 10 + 10, 1e-12);
  EXPECT_NEAR(rest[kSpine1].translation.z, 1, 1e-12);
  EXPECT_THAT(Notes(*map), HasSubstr("synthesized Spine1"));
  EXPECT_THAT(Notes(*map), HasSubstr("'joint_Root' above Hips"));
}

TEST(JointMapTest, DazNamesAndToesAtTheEndSite) {
  Skeleton s = BuildSkeleton({
      {"hip", "", {0, 95, 0}},
      {"abdomen", "hip", {0, 10, 0}},
      {"chest", "abdomen", {0, 20, 0}},
      {"neck", "chest", {0, 20, 0}},
      {"head", "neck", {0, 10, 0}},
      {"leftEye", "head", {3, 5, 5}},
      {"lCollar", "chest", {3, 15, 0}},
      {"lShldr", "lCollar", {10, 0, 0}},
      {"lForeArm", "lShldr", {25, 0, 0}},
      {"lHand", "lForeArm", {25, 0, 0}},
      {"lThumb1", "lHand", {2, 0, 2}},
      {"rCollar", "chest", {-3, 15, 0}},
      {"rShldr", "rCollar", {-10, 0, 0}},
      {"rForeArm", "rShldr", {-25, 0, 0}},
      {"rHand", "rForeArm", {-25, 0, 0}},
      {"lButtock", "hip", {5, -5, 0}},
      {"lThigh", "lButtock", {5, 0, 0}},
      {"lShin", "lThigh", {0, -40, 0}},
      {"lFoot", "lShin", {0, -45, 0}},
      {"rButtock", "hip", {-5, -5, 0}},
      {"rThigh", "rButtock", {-5, 0, 0}},
      {"rShin", "rThigh", {0, -40, 0}},
      {"rFoot", "rShin", {0, -45, 0}},
  });
  s.joints[s.Find("lFoot")].end_site = glm::dvec3(0, -4, 12);
  s.joints[s.Find("rFoot")].end_site = glm::dvec3(0, -4, 12);
  const absl::StatusOr<JointMap> map = MapToCanonical(s);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(BoundName(s, *map, kHips), "hip");
  EXPECT_EQ(BoundName(s, *map, kSpine), "abdomen");
  EXPECT_TRUE(map->bindings[kSpine1].synthesized);
  EXPECT_EQ(BoundName(s, *map, kSpine2), "chest");
  EXPECT_EQ(BoundName(s, *map, kLeftShoulder), "lCollar");
  EXPECT_EQ(BoundName(s, *map, kLeftArm), "lShldr");
  EXPECT_EQ(BoundName(s, *map, kRightUpLeg), "rThigh");
  EXPECT_EQ(BoundName(s, *map, kRightLeg), "rShin");
  EXPECT_TRUE(map->bindings[kLeftToeBase].synthesized);
  EXPECT_EQ(BoundName(s, *map, kLeftToeBase), "lFoot");
  const auto rest = CanonicalRestTransforms(s, *map);
  EXPECT_NEAR(rest[kLeftToeBase].translation.y, 95 - 5 - 40 - 45 - 4, 1e-12);
  EXPECT_NEAR(rest[kLeftToeBase].translation.z, 12, 1e-12);
  EXPECT_THAT(Notes(*map), HasSubstr("folded 'lButtock' into the Hips-LeftUpLeg bone"));
}

TEST(JointMapTest, ReallusionCc3FoldsTwistAndShareBones) {
  const Skeleton s = BuildSkeleton({
      {"RL_BoneRoot", "", {0, 0, 0}},
      {"CC_Base_Hip", "RL_BoneRoot", {0, 95, 0}},
      {"CC_Base_Pelvis", "CC_Base_Hip", {0, 0, 0}},
      {"CC_Base_L_Thigh", "CC_Base_Pelvis", {10, -5, 0}},
      {"CC_Base_L_Calf", "CC_Base_L_Thigh", {0, -40, 0}},
      {"CC_Base_L_Foot", "CC_Base_L_Calf", {0, -45, 0}},
      {"CC_Base_L_ToeBaseShareBone", "CC_Base_L_Foot", {0, -5, 8}},
      {"CC_Base_L_ToeBase", "CC_Base_L_Foot", {0, -5, 10}},
      {"CC_Base_L_ThighTwist01", "CC_Base_L_Thigh", {0, -10, 0}},
      {"CC_Base_R_Thigh", "CC_Base_Pelvis", {-10, -5, 0}},
      {"CC_Base_R_ThighTwist01", "CC_Base_R_Thigh", {0, -10, 0}},
      {"CC_Base_R_Calf", "CC_Base_R_Thigh", {0, -40, 0}},
      {"CC_Base_R_Foot", "CC_Base_R_Calf", {0, -45, 0}},
      {"CC_Base_R_ToeBase", "CC_Base_R_Foot", {0, -5, 10}},
      {"CC_Base_Waist", "CC_Base_Hip", {0, 5, 0}},
      {"CC_Base_Spine01", "CC_Base_Waist", {0, 10, 0}},
      {"CC_Base_Spine02", "CC_Base_Spine01", {0, 10, 0}},
      {"CC_Base_NeckTwist01", "CC_Base_Spine02", {0, 20, 0}},
      {"CC_Base_NeckTwist02", "CC_Base_NeckTwist01", {0, 4, 0}},
      {"CC_Base_Head", "CC_Base_NeckTwist02", {0, 4, 0}},
      {"CC_Base_L_Clavicle", "CC_Base_Spine02", {3, 15, 0}},
      {"CC_Base_L_Upperarm", "CC_Base_L_Clavicle", {10, 0, 0}},
      {"CC_Base_L_UpperarmTwist01", "CC_Base_L_Upperarm", {5, 0, 0}},
      {"CC_Base_L_Forearm", "CC_Base_L_Upperarm", {25, 0, 0}},
      {"CC_Base_L_Hand", "CC_Base_L_Forearm", {25, 0, 0}},
      {"CC_Base_R_Clavicle", "CC_Base_Spine02", {-3, 15, 0}},
      {"CC_Base_R_Upperarm", "CC_Base_R_Clavicle", {-10, 0, 0}},
      {"CC_Base_R_Forearm", "CC_Base_R_Upperarm", {-25, 0, 0}},
      {"CC_Base_R_ForearmTwist01", "CC_Base_R_Forearm", {-5, 0, 0}},
      {"CC_Base_R_Hand", "CC_Base_R_Forearm", {-25, 0, 0}},
      {"CC_Base_R_RibsTwist", "CC_Base_Spine02", {-5, 5, 0}},
  });
  const absl::StatusOr<JointMap> map = MapToCanonical(s);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(BoundName(s, *map, kHips), "CC_Base_Hip");
  EXPECT_EQ(BoundName(s, *map, kSpine), "CC_Base_Waist");
  EXPECT_EQ(BoundName(s, *map, kSpine1), "CC_Base_Spine01");
  EXPECT_EQ(BoundName(s, *map, kSpine2), "CC_Base_Spine02");
  EXPECT_EQ(BoundName(s, *map, kNeck), "CC_Base_NeckTwist01");
  EXPECT_EQ(BoundName(s, *map, kLeftToeBase), "CC_Base_L_ToeBase");
  EXPECT_EQ(BoundName(s, *map, kLeftForeArm), "CC_Base_L_Forearm");
  EXPECT_EQ(BoundName(s, *map, kRightUpLeg), "CC_Base_R_Thigh");
  EXPECT_THAT(Notes(*map), HasSubstr("folded 'CC_Base_Pelvis' into the Hips-LeftUpLeg bone"));
}

TEST(JointMapTest, QuadrupedIsRefusedWithTheMissingJoints) {
  const Skeleton s = BuildSkeleton({
      {"b_Root_00", "", {0, 0, 0}},
      {"b_Hip_01", "b_Root_00", {0, 50, -30}},
      {"b_Spine01_02", "b_Hip_01", {0, 0, 20}},
      {"b_Spine02_03", "b_Spine01_02", {0, 0, 20}},
      {"b_Neck_04", "b_Spine02_03", {0, 5, 10}},
      {"b_Head_05", "b_Neck_04", {0, 5, 10}},
      {"b_RightUpperArm_06", "b_Spine02_03", {-5, -10, 0}},
      {"b_RightForeArm_07", "b_RightUpperArm_06", {0, -20, 0}},
      {"b_RightHand_08", "b_RightForeArm_07", {0, -20, 0}},
      {"b_LeftUpperArm_09", "b_Spine02_03", {5, -10, 0}},
      {"b_LeftForeArm_010", "b_LeftUpperArm_09", {0, -20, 0}},
      {"b_LeftHand_011", "b_LeftForeArm_010", {0, -20, 0}},
      {"b_Tail01_012", "b_Hip_01", {0, 0, -10}},
      {"b_LeftLeg01_015", "b_Hip_01", {5, -10, 0}},
      {"b_LeftLeg02_016", "b_LeftLeg01_015", {0, -20, 0}},
      {"b_LeftFoot01_017", "b_LeftLeg02_016", {0, -20, 0}},
      {"b_RightLeg01_019", "b_Hip_01", {-5, -10, 0}},
      {"b_RightLeg02_020", "b_RightLeg01_019", {0, -20, 0}},
      {"b_RightFoot01_021", "b_RightLeg02_020", {0, -20, 0}},
  });
  const absl::StatusOr<JointMap> map = MapToCanonical(s);
  ASSERT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(map.status().message(), HasSubstr("does not look like a humanoid"));
  EXPECT_THAT(map.status().message(), HasSubstr("--joint-map FILE.json"));
  EXPECT_THAT(map.status().message(), HasSubstr("LeftToeBase"));
}

TEST(JointMapTest, MissingJointsAreListedExactly) {
  std::vector<JointSpec> specs;
  for (const JointSpec& spec : MixamoSpecs()) {
    if (spec.name != "LeftToeBase" && spec.name != "RightHand" && spec.name != "RightHandIndex1") {
      specs.push_back(spec);
    }
  }
  const absl::StatusOr<JointMap> map = MapToCanonical(BuildSkeleton(specs));
  ASSERT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(map.status().message(), HasSubstr("missing LeftToeBase, RightHand."));
  EXPECT_THAT(map.status().message(), Not(HasSubstr("humanoid)")));
}

TEST(JointMapTest, UserMapOverridesAndFillsGaps) {
  std::vector<JointSpec> specs = MixamoSpecs();
  for (JointSpec& spec : specs) {
    if (spec.name == "LeftForeArm") spec.name = "LArmLower";
    if (spec.parent == "LeftForeArm") spec.parent = "LArmLower";
  }
  const Skeleton s = BuildSkeleton(specs, "rig:");
  // An unknown name between two known joints comes from the hierarchy: the
  // forearm is the hand's parent.
  const absl::StatusOr<JointMap> automatic = MapToCanonical(s);
  ASSERT_TRUE(automatic.ok()) << automatic.status();
  EXPECT_EQ(BoundName(s, *automatic, kLeftForeArm), "rig:LArmLower");
  const absl::StatusOr<JointMap> map =
      MapToCanonical(s, {{"LeftForeArm", "LArmLower"}, {"Spine1", "rig:Spine1_split"}});
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(BoundName(s, *map, kLeftForeArm), "rig:LArmLower");
  EXPECT_EQ(BoundName(s, *map, kLeftHand), "rig:LeftHand");
  EXPECT_EQ(BoundName(s, *map, kSpine1), "rig:Spine1_split");
  EXPECT_EQ(BoundName(s, *map, kSpine), "rig:Spine");
}

TEST(JointMapTest, UserMapErrorsNameTheEntry) {
  const Skeleton s = BuildSkeleton(MixamoSpecs());
  absl::StatusOr<JointMap> map = MapToCanonical(s, {{"Chest", "Spine2"}});
  ASSERT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(map.status().message(), HasSubstr("'Chest'"));
  map = MapToCanonical(s, {{"Hips", "Root"}});
  ASSERT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(map.status().message(), HasSubstr("\"Root\" names no joint"));
  map = MapToCanonical(s, {{"Spine", "Spine1"}});
  ASSERT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(map.status().message()),
              HasSubstr("Spine and Spine1 are both mapped to joint 'Spine1'"));
}

TEST(JointMapTest, ReadUserJointMap) {
  const std::string dir = ::retarget::testing::MakeTempDir();
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + "/" + name) << text;
    return dir + "/" + name;
  };
  const absl::StatusOr<UserJointMap> ok =
      ReadUserJointMap(write("ok.json", R"({"Hips": "mixamorig:Hips", "Spine": "S"})"));
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->at("Hips"), "mixamorig:Hips");
  EXPECT_EQ(ok->size(), 2u);

  const std::string bad = write("bad.json", "{\"Hips\": ");
  EXPECT_THAT(ReadUserJointMap(bad).status().message(), HasSubstr(bad));
  EXPECT_THAT(ReadUserJointMap(bad).status().message(), HasSubstr("not valid JSON"));
  EXPECT_THAT(ReadUserJointMap(write("arr.json", "[1]")).status().message(),
              HasSubstr("not an object"));
  EXPECT_THAT(ReadUserJointMap(write("num.json", R"({"Hips": 3})")).status().message(),
              HasSubstr("\"Hips\" is number, not a string"));
  EXPECT_EQ(ReadUserJointMap(dir + "/none.json").status().code(), absl::StatusCode::kNotFound);
}

TEST(JointMapTest, CanonicalWorldTransformsFollowFk) {
  const Skeleton s = BuildSkeleton(MixamoSpecs(true), "", /*random_rest_rotations=*/true);
  const absl::StatusOr<JointMap> map = MapToCanonical(s);
  ASSERT_TRUE(map.ok()) << map.status();
  const Motion m = ::retarget::testing::RandomMotion(s, 3, {});
  const std::vector<Transform> canonical = CanonicalWorldTransforms(s, *map, m);
  ASSERT_EQ(canonical.size(), 3u * kCanonicalJointCount);
  std::vector<Transform> world;
  FrameWorld(s, m, 2, &world);
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const Transform& t = canonical[2 * kCanonicalJointCount + c];
    const Transform& w = world[map->bindings[c].joint];
    EXPECT_NEAR(glm::length(t.translation - w.translation), 0.0, 1e-9);
    EXPECT_NEAR(std::abs(glm::dot(t.rotation, w.rotation)), 1.0, 1e-12);
  }
  const auto rest = CanonicalRestTransforms(s, *map);
  EXPECT_NEAR(rest[kLeftFoot].translation.y, 100 - 5 - 45 - 42, 1e-9);
}

}  // namespace
}  // namespace retarget

namespace retarget {
namespace {

// Maps a BVH file; prints what each canonical joint became (for the report).
void ExpectMaps(const std::string& path) {
  const absl::StatusOr<Animation> a = ReadBvh(path);
  ASSERT_TRUE(a.ok()) << a.status();
  const absl::StatusOr<JointMap> map = MapToCanonical(a->skeleton);
  ASSERT_TRUE(map.ok()) << path << ": " << map.status();
  std::string line;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const CanonicalBinding& b = map->bindings[c];
    const std::string& name = a->skeleton.joints[b.joint].name;
    if (b.synthesized || StripNamespace(name) != kCanonicalNames[c]) {
      line += std::string(kCanonicalNames[c]) + "=" + (b.synthesized ? "synth@" : "") + name + " ";
    }
  }
  std::printf("%s: %s\n", path.c_str(), line.empty() ? "(all by canonical name)" : line.c_str());
  for (const std::string& note : map->notes) std::printf("    %s\n", note.c_str());
}

TEST(JointMapDataTest, EveryMixamoCharacterMaps) {
  REQUIRE_UNPACKED_DATA();
  const std::string dir = ::retarget::testing::UnpackedDataDir() + "/mixamo/rest";
  int count = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    ExpectMaps(entry.path().string());
    ++count;
  }
  EXPECT_EQ(count, 6);
}

TEST(JointMapDataTest, PeerSanSkeletonsMap) {
  REQUIRE_UNPACKED_DATA();
  const std::string dir = ::retarget::testing::UnpackedDataDir() + "/peer-san";
  for (const char* folder : {"input", "target", "results"}) {
    ExpectMaps(dir + "/" + folder + "/0.bvh");
  }
}

TEST(JointMapDataTest, EverySharedBvhMaps) {
  REQUIRE_SHARED_DATA();
  int count = 0;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(
           ::retarget::testing::SharedDataDir() + "/bvh")) {
    if (entry.path().extension() != ".bvh") continue;
    ExpectMaps(entry.path().string());
    ++count;
  }
  EXPECT_EQ(count, 1 + 9 + 15 + 2);
}

}  // namespace
}  // namespace retarget

namespace retarget {
namespace {

TEST(JointMapDataTest, GltfHumanoidsMapAndFoxIsRefused) {
  REQUIRE_SHARED_DATA();
  const std::string dir = ::retarget::testing::SharedDataDir() + "/gltf/";
  for (const char* file : {"Xbot-threejs.glb", "Soldier.glb", "Michelle.glb",
                           "xbot-ybot-dance/Xbot.glb", "xbot-ybot-dance/Ybot.glb"}) {
    const absl::StatusOr<Animation> a = ReadGltf(dir + file);
    ASSERT_TRUE(a.ok()) << file << ": " << a.status();
    const absl::StatusOr<JointMap> map = MapToCanonical(a->skeleton);
    ASSERT_TRUE(map.ok()) << file << ": " << map.status();
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      EXPECT_FALSE(map->bindings[c].synthesized) << file;
      EXPECT_EQ(std::string(StripNamespace(a->skeleton.joints[map->bindings[c].joint].name)),
                kCanonicalNames[c])
          << file;
    }
    const auto rest = CanonicalRestTransforms(a->skeleton, *map);
    EXPECT_GT(rest[kHead].translation.y, rest[kHips].translation.y) << file << " is not Y-up";
    std::printf("%s: maps by name; %zu notes\n", file, map->notes.size());
  }
  const absl::StatusOr<Animation> fox = ReadGltf(dir + "Fox.glb");
  ASSERT_TRUE(fox.ok()) << fox.status();
  const absl::StatusOr<JointMap> map = MapToCanonical(fox->skeleton);
  ASSERT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(map.status().message()), HasSubstr("--joint-map FILE.json"));
  std::printf("Fox.glb: %s\n", std::string(map.status().message()).c_str());
}

}  // namespace
}  // namespace retarget
