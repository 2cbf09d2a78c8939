#include "model/core/joint_map.h"

#include <filesystem>
#include <fstream>
#include <map>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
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
  EXPECT_THAT(map.status().message(), HasSubstr("Nor does its shape map"));
}

// The skeleton of `specs` with each joint renamed by `rename` (Mixamo name ->
// new name); joints it does not list become "Bone_<index>", a name no rule knows.
Skeleton Renamed(std::vector<JointSpec> specs, const std::map<std::string, std::string>& rename,
                 bool random_rest_rotations = false) {
  std::map<std::string, std::string> name_of;
  for (size_t i = 0; i < specs.size(); ++i) {
    const auto it = rename.find(specs[i].name);
    name_of[specs[i].name] = it != rename.end() ? it->second : absl::StrCat("Bone_", i);
  }
  for (JointSpec& spec : specs) {
    spec.name = name_of[spec.name];
    if (!spec.parent.empty()) spec.parent = name_of[spec.parent];
  }
  return BuildSkeleton(specs, "", random_rest_rotations);
}

void ExpectSameBindings(const JointMap& expected, const JointMap& actual, const std::string& what) {
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    EXPECT_EQ(actual.bindings[c].joint, expected.bindings[c].joint)
        << what << ": " << kCanonicalNames[c];
    EXPECT_EQ(actual.bindings[c].synthesized, expected.bindings[c].synthesized)
        << what << ": " << kCanonicalNames[c];
  }
}

TEST(JointMapTest, NamesNoRuleKnowsMapByShape) {
  struct Case {
    std::string what;
    std::vector<JointSpec> specs;
    bool random_rest_rotations;
  };
  const std::vector<Case> cases = {
      {"Mixamo", MixamoSpecs(), false},
      {"Mixamo with rest rotations (glTF-like)", MixamoSpecs(), true},
      {"Mixamo with a pelvis under the hips", MixamoSpecs(/*pelvis=*/true), false},
      {"CMU (hip joints, two necks)", CmuSpecs(), false},
  };
  for (const Case& test : cases) {
    const absl::StatusOr<JointMap> by_name = MapToCanonical(BuildSkeleton(test.specs));
    ASSERT_TRUE(by_name.ok()) << test.what << ": " << by_name.status();
    Skeleton unnamed = Renamed(test.specs, {}, test.random_rest_rotations);
    if (test.what.rfind("CMU", 0) == 0) {  // a BVH: every leaf ends in an End Site
      for (int j = 0; j < unnamed.size(); ++j) {
        if (unnamed.Children(j).empty()) unnamed.joints[j].end_site = glm::dvec3(0, 5, 0);
      }
    }
    const absl::StatusOr<JointMap> by_shape = MapToCanonical(unnamed);
    ASSERT_TRUE(by_shape.ok()) << test.what << ": " << by_shape.status();
    ExpectSameBindings(*by_name, *by_shape, test.what);
    EXPECT_EQ(by_shape->bindings[kLeftUpLeg].rule, "shape") << test.what;
    EXPECT_EQ(by_shape->bindings[kHips].rule, "shape") << test.what;
    EXPECT_THAT(Notes(*by_shape), HasSubstr("mapped by its shape")) << test.what;
    EXPECT_THAT(Notes(*by_shape), HasSubstr("left and right from the facing in the rest pose"))
        << test.what;
  }
}

TEST(JointMapTest, ShapeTakesLeftAndRightFromNamesThatSayThem) {
  // Sided names in a language no rule knows, on a body mirrored so that its
  // facing says the opposite: the names win.
  std::vector<JointSpec> specs = MixamoSpecs();
  std::map<std::string, std::string> rename;
  for (size_t i = 0; i < specs.size(); ++i) {
    const std::string& name = specs[i].name;
    const bool left = name.rfind("Left", 0) == 0;
    const bool right = name.rfind("Right", 0) == 0;
    rename[name] = absl::StrCat(left ? "L_" : (right ? "R_" : ""), "Knochen", i);
  }
  for (JointSpec& spec : specs) spec.offset.x = -spec.offset.x;
  const Skeleton s = Renamed(specs, rename);
  const absl::StatusOr<JointMap> map = MapToCanonical(s);
  ASSERT_TRUE(map.ok()) << map.status();
  for (int c : {kLeftUpLeg, kLeftFoot, kLeftShoulder, kLeftArm, kLeftHand}) {
    EXPECT_EQ(BoundName(s, *map, c).substr(0, 2), "L_") << kCanonicalNames[c];
  }
  for (int c : {kRightUpLeg, kRightFoot, kRightArm, kRightHand}) {
    EXPECT_EQ(BoundName(s, *map, c).substr(0, 2), "R_") << kCanonicalNames[c];
  }
  EXPECT_THAT(Notes(*map), HasSubstr("left and right as the names say"));
}

TEST(JointMapTest, ShapeMappingRefusesALevelSpineAndFeetAlongTheSpine) {
  // A humanoid's hierarchy lying on its front in the rest pose still maps...
  std::vector<JointSpec> lying = MixamoSpecs();
  for (JointSpec& spec : lying) spec.offset = glm::dvec3(spec.offset.x, -spec.offset.z, spec.offset.y);
  EXPECT_TRUE(MapToCanonical(Renamed(lying, {})).ok());
  // ...but legs at right angles to the spine do not (a quadruped's).
  std::vector<JointSpec> level = MixamoSpecs();
  for (JointSpec& spec : level) {
    if (spec.name == "Spine" || spec.name == "Spine1" || spec.name == "Spine1_split" ||
        spec.name == "Spine2") {
      spec.offset = glm::dvec3(0, 0, glm::length(spec.offset));
    }
  }
  const absl::StatusOr<JointMap> map = MapToCanonical(Renamed(level, {}));
  ASSERT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(map.status().message(), HasSubstr("do not point away from the spine"));
  EXPECT_THAT(map.status().message(), HasSubstr("--joint-map FILE.json"));
}

TEST(JointMapTest, CommonDialectsMapByName) {
  const std::vector<std::string> mixamo = {
      "Hips",         "Spine",       "Spine1",      "Spine1_split", "Spine2",        "Neck",
      "Head",         "LeftShoulder", "LeftArm",     "LeftForeArm",  "LeftHand",      "RightShoulder",
      "RightArm",     "RightForeArm", "RightHand",   "LeftUpLeg",    "LeftLeg",       "LeftFoot",
      "LeftToeBase",  "RightUpLeg",  "RightLeg",    "RightFoot",    "RightToeBase"};
  // Each dialect's names for the joints above, in that order.
  const std::map<std::string, std::vector<std::string>> dialects = {
      {"Unreal mannequin",
       {"pelvis", "spine_01", "spine_02", "spine_025", "spine_03", "neck_01", "head",
        "clavicle_l", "upperarm_l", "lowerarm_l", "hand_l", "clavicle_r", "upperarm_r",
        "lowerarm_r", "hand_r", "thigh_l", "calf_l", "foot_l", "ball_l", "thigh_r", "calf_r",
        "foot_r", "ball_r"}},
      {"Xsens MVN",
       {"Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head", "LeftShoulder", "LeftUpperArm",
        "LeftForeArm", "LeftHand", "RightShoulder", "RightUpperArm", "RightForeArm", "RightHand",
        "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe", "RightUpperLeg", "RightLowerLeg",
        "RightFoot", "RightToe"}},
      {"VRoid VRM",
       {"J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_C_Chest", "J_Bip_C_Chest_2",
        "J_Bip_C_UpperChest", "J_Bip_C_Neck", "J_Bip_C_Head", "J_Bip_L_Shoulder",
        "J_Bip_L_UpperArm", "J_Bip_L_LowerArm", "J_Bip_L_Hand", "J_Bip_R_Shoulder",
        "J_Bip_R_UpperArm", "J_Bip_R_LowerArm", "J_Bip_R_Hand", "J_Bip_L_UpperLeg",
        "J_Bip_L_LowerLeg", "J_Bip_L_Foot", "J_Bip_L_ToeBase", "J_Bip_R_UpperLeg",
        "J_Bip_R_LowerLeg", "J_Bip_R_Foot", "J_Bip_R_ToeBase"}},
      {"Unity humanoid",
       {"Hips", "Spine", "Chest", "Chest2", "UpperChest", "Neck", "Head", "LeftShoulder",
        "LeftUpperArm", "LeftLowerArm", "LeftHand", "RightShoulder", "RightUpperArm",
        "RightLowerArm", "RightHand", "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToes",
        "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToes"}},
      {"3ds Max biped",
       {"Bip01 Pelvis", "Bip01 Spine", "Bip01 Spine1", "Bip01 Spine1b", "Bip01 Spine2",
        "Bip01 Neck", "Bip01 Head", "Bip01 L Clavicle", "Bip01 L UpperArm", "Bip01 L Forearm",
        "Bip01 L Hand", "Bip01 R Clavicle", "Bip01 R UpperArm", "Bip01 R Forearm",
        "Bip01 R Hand", "Bip01 L Thigh", "Bip01 L Calf", "Bip01 L Foot", "Bip01 L Toe0",
        "Bip01 R Thigh", "Bip01 R Calf", "Bip01 R Foot", "Bip01 R Toe0"}},
  };
  const absl::StatusOr<JointMap> mixamo_map = MapToCanonical(BuildSkeleton(MixamoSpecs()));
  ASSERT_TRUE(mixamo_map.ok()) << mixamo_map.status();
  for (const auto& [dialect, names] : dialects) {
    ASSERT_EQ(names.size(), mixamo.size()) << dialect;
    std::map<std::string, std::string> rename;
    for (size_t i = 0; i < names.size(); ++i) rename[mixamo[i]] = names[i];
    const Skeleton s = Renamed(MixamoSpecs(), rename);
    const absl::StatusOr<JointMap> map = MapToCanonical(s);
    ASSERT_TRUE(map.ok()) << dialect << ": " << map.status();
    ExpectSameBindings(*mixamo_map, *map, dialect);
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      EXPECT_NE(map->bindings[c].rule, "shape") << dialect << ": " << kCanonicalNames[c];
    }
    EXPECT_EQ(map->bindings[kLeftUpLeg].rule, "name") << dialect;
    EXPECT_EQ(map->bindings[kSpine2].rule, "hierarchy") << dialect;
  }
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
