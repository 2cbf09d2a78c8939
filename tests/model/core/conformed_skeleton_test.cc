// The same motion on the same body written in each capture convention (Z up,
// metres, inches, bones along X with their orients in the rotations, an
// A-pose rest, a lying zero pose, six channels on every joint, a ground-level
// root above the hips, CMU names) must retarget through `retarget apply`'s
// path to the motion itself, as source and as target.
#include "model/core/conformed_skeleton.h"

#include <filesystem>
#include <functional>
#include <map>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/apply_job.h"
#include "model/core/forward_kinematics.h"
#include "model/core/motion_io.h"
#include "model/core/pose_fidelity.h"
#include "model/core/procedural.h"
#include "model/core/rotation.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;

// The procedural walk with a T-pose first frame (a capture's calibration
// pose), so a convention whose zero pose is not a T-pose finds the exact
// reference in the file.
Animation CalibratedWalk(const HumanoidProportions& body) {
  Animation a;
  a.skeleton = MakeHumanoid(body);
  Motion walk = *MakeProceduralMotion(a.skeleton, "walk", 40, 30.0);
  Motion out = RestMotion(a.skeleton, 1, 30.0);
  out.translations.insert(out.translations.end(), walk.translations.begin(),
                          walk.translations.end());
  out.rotations.insert(out.rotations.end(), walk.rotations.begin(), walk.rotations.end());
  a.motion = out;
  return a;
}

// Every joint's frame turned by orient[j] (world, in the T-pose): offsets and
// rotations change, world positions do not (a rig with joint orients baked in).
Animation Reorient(const Animation& in, const std::function<glm::dquat(int)>& orient) {
  Animation out = in;
  const Skeleton& s = in.skeleton;
  for (int j = 0; j < s.size(); ++j) {
    const int p = s.joints[j].parent;
    const glm::dquat op = p < 0 ? glm::dquat(1, 0, 0, 0) : orient(p);
    out.skeleton.joints[j].rest.translation = glm::inverse(op) * s.joints[j].rest.translation;
    if (s.joints[j].end_site) out.skeleton.joints[j].end_site = glm::inverse(orient(j)) * *s.joints[j].end_site;
    for (int f = 0; f < in.motion.frame_count(); ++f) {
      out.motion.rotation(f, j) = glm::normalize(glm::inverse(op) * in.motion.rotation(f, j) * orient(j));
      out.motion.translation(f, j) = glm::inverse(op) * in.motion.translation(f, j);
    }
  }
  return out;
}

// The whole world turned by `turn` and scaled by `scale` (another up axis,
// another unit): every offset and translation turned and scaled, every local
// rotation conjugated, so the zero pose stands along the turned up axis.
Animation World(const Animation& in, const glm::dquat& turn, double scale) {
  Animation out = in;
  for (Joint& joint : out.skeleton.joints) {
    joint.rest.translation = scale * (turn * joint.rest.translation);
    if (joint.end_site) joint.end_site = scale * (turn * *joint.end_site);
  }
  for (glm::dvec3& t : out.motion.translations) t = scale * (turn * t);
  for (glm::dquat& q : out.motion.rotations) q = glm::normalize(turn * q * glm::inverse(turn));
  return out;
}

struct Convention {
  std::string name;
  std::function<Animation(const Animation&)> make;
  // Maps the convention's world positions back into the original's.
  std::function<glm::dvec3(const glm::dvec3&)> to_original;
};

glm::dvec3 Same(const glm::dvec3& p) { return p; }

std::vector<Convention> Conventions() {
  const glm::dquat z_up = glm::angleAxis(kPi / 2, glm::dvec3(1, 0, 0));  // +Y -> +Z
  std::vector<Convention> c;
  c.push_back({"z_up", [=](const Animation& a) { return World(a, z_up, 1.0); },
               [=](const glm::dvec3& p) { return glm::inverse(z_up) * p; }});
  c.push_back({"metres", [](const Animation& a) { return World(a, glm::dquat(1, 0, 0, 0), 0.01); },
               [](const glm::dvec3& p) { return p / 0.01; }});
  c.push_back({"inches", [](const Animation& a) { return World(a, glm::dquat(1, 0, 0, 0), 1 / 2.54); },
               [](const glm::dvec3& p) { return p * 2.54; }});
  c.push_back({"bones_along_x",
               [](const Animation& a) {
                 return Reorient(a, [&](int j) {
                   // Each joint's local X along its bone to its first child.
                   const std::vector<int> children = a.skeleton.Children(j);
                   glm::dvec3 bone = children.empty() ? glm::dvec3(0, 1, 0)
                                                      : a.skeleton.joints[children[0]].rest.translation;
                   if (glm::length(bone) < 1e-9) bone = glm::dvec3(0, 1, 0);
                   return SmallestRotation(glm::dvec3(1, 0, 0), glm::normalize(bone));
                 });
               },
               Same});
  c.push_back({"a_pose_rest",
               [](const Animation& a) {
                 return Reorient(a, [&](int j) {
                   const std::string& n = a.skeleton.joints[j].name;
                   if (n == "LeftArm" || n == "LeftForeArm" || n == "LeftHand")
                     return glm::angleAxis(kPi / 4, glm::dvec3(0, 0, 1));
                   if (n == "RightArm" || n == "RightForeArm" || n == "RightHand")
                     return glm::angleAxis(-kPi / 4, glm::dvec3(0, 0, 1));
                   return glm::dquat(1, 0, 0, 0);
                 });
               },
               Same});
  c.push_back({"lying_zero_pose",
               [](const Animation& a) {
                 return Reorient(a, [](int) { return glm::angleAxis(-kPi / 2, glm::dvec3(1, 0, 0)); });
               },
               Same});
  c.push_back({"six_channels",
               [](const Animation& a) {
                 Animation out = a;
                 for (Joint& joint : out.skeleton.joints) {
                   joint.channels = {Channel::kXposition, Channel::kYposition, Channel::kZposition,
                                     Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
                 }
                 return out;
               },
               Same});
  c.push_back({"ground_root",
               [](const Animation& a) {
                 Animation out;
                 out.skeleton.joints.push_back(Joint{"joint_Root", -1, {}, a.skeleton.joints[0].channels, {}});
                 for (Joint joint : a.skeleton.joints) {
                   joint.parent += 1;
                   if (joint.parent == 0) joint.channels = {Channel::kXposition, Channel::kYposition,
                                                            Channel::kZposition, Channel::kZrotation,
                                                            Channel::kXrotation, Channel::kYrotation};
                   out.skeleton.joints.push_back(joint);
                 }
                 const int n = out.skeleton.size();
                 out.motion = RestMotion(out.skeleton, a.motion.frame_count(), a.motion.fps);
                 for (int f = 0; f < a.motion.frame_count(); ++f) {
                   const glm::dvec3 hips = a.motion.translation(f, 0);
                   out.motion.translation(f, 0) = glm::dvec3(hips.x, 0.0, hips.z);
                   out.motion.translation(f, 1) = glm::dvec3(0.0, hips.y, 0.0);
                   for (int j = 1; j < n; ++j) out.motion.rotation(f, j) = a.motion.rotation(f, j - 1);
                 }
                 return out;
               },
               Same});
  return c;
}

class ConventionsTest : public ::testing::TestWithParam<int> {
 protected:
  void SetUp() override { dir_ = testing::MakeTempDir(); }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Write(const Animation& a, const std::string& name) {
    const std::string path = dir_ + "/" + name + ".bvh";
    EXPECT_TRUE(WriteMotionFile(a, path).ok());
    return path;
  }
  Animation Apply(const std::string& source, const std::string& target) {
    ApplyJob job;
    job.source_path = source;
    job.target_path = target;
    job.out_path = dir_ + "/out.bvh";
    absl::StatusOr<Animation> out = job.Run();
    EXPECT_TRUE(out.ok()) << out.status();
    return out.ok() ? *out : Animation();
  }
  std::string dir_;
};

// Canonical joint positions (by the original's joint names) of an animation.
std::vector<glm::dvec3> Positions(const Animation& a) {
  return WorldPositions(a.skeleton, a.motion);
}

TEST_P(ConventionsTest, TheSameBodyInAnyConventionReproducesTheMotionBothWays) {
  const Convention convention = Conventions()[GetParam()];
  SCOPED_TRACE(convention.name);
  const Animation original = CalibratedWalk(HumanoidProportions());
  const Animation converted = convention.make(original);
  const std::string original_path = Write(original, "original");
  const std::string converted_path = Write(converted, convention.name);
  const double height = 176.0;  // the procedural average body (procedural.h)
  const std::vector<glm::dvec3> truth = Positions(original);
  const int n = original.skeleton.size();
  // The worst distance between `result`'s joints (mapped back into the
  // original's world) and the original's of the same name; files order their
  // joints depth first, and renamed joints are compared through `rename`.
  auto worst_error = [&](const Animation& result, auto&& to_original) {
    const std::vector<glm::dvec3> got = Positions(result);
    const int m = result.skeleton.size();
    double worst = 0.0;
    int compared = 0;
    for (int j = 0; j < m; ++j) {
      const int o = original.skeleton.Find(result.skeleton.joints[j].name);
      if (o < 0) continue;
      ++compared;
      for (int f = 0; f < original.motion.frame_count(); ++f) {
        worst = std::max(worst, glm::length(to_original(got[f * m + j]) - truth[f * n + o]));
      }
    }
    EXPECT_GE(compared, 5);
    return worst;
  };
  // As the source, onto the original-convention body.
  const Animation onto_original = Apply(converted_path, original_path);
  EXPECT_LT(worst_error(onto_original, Same), 1e-3 * height) << "as source";
  // As the target: the original motion onto the converted body.
  const Animation onto_converted = Apply(original_path, converted_path);
  EXPECT_LT(worst_error(onto_converted, convention.to_original), 1e-3 * height) << "as target";

  // The no-truth score agrees: limbs where the performer's are.
  absl::StatusOr<JointMap> source_map = MapToCanonical(converted.skeleton);
  absl::StatusOr<JointMap> result_map = MapToCanonical(onto_original.skeleton);
  ASSERT_TRUE(source_map.ok() && result_map.ok());
  absl::StatusOr<PoseFidelity> score =
      ScorePoseFidelity(converted, *source_map, onto_original, *result_map);
  ASSERT_TRUE(score.ok()) << score.status();
  EXPECT_LT(score->limb_error_mean_deg, 0.1);
  EXPECT_EQ(score->result_upright, score->source_upright);
  EXPECT_EQ(score->feet_on_floor, 1.0);
}

INSTANTIATE_TEST_SUITE_P(AllConventions, ConventionsTest,
                         ::testing::Range(0, static_cast<int>(Conventions().size())),
                         [](const ::testing::TestParamInfo<int>& info) {
                           return Conventions()[info.param].name;
                         });

TEST(ConformedSkeletonTest, TheProjectsOwnConventionsAreLeftAsTheyAre) {
  const Animation walk = CalibratedWalk(HumanoidProportions());
  const JointMap map = *MapToCanonical(walk.skeleton);
  absl::StatusOr<ConformedSkeleton> conformed =
      ConformSkeleton(walk.skeleton, map, &walk.motion, {}, "walk");
  ASSERT_TRUE(conformed.ok()) << conformed.status();
  EXPECT_TRUE(conformed->identity());
  EXPECT_EQ(conformed->reference().source, ReferenceSource::kZeroPose);
  EXPECT_EQ(conformed->reference().unit, "cm");
  const Motion same = conformed->Conform(walk.motion);
  EXPECT_EQ(same.rotations, walk.motion.rotations);
  EXPECT_EQ(same.translations, walk.motion.translations);
}

TEST(ConformedSkeletonTest, TheUnitAndUpAxisAreFoundFromTheBody) {
  const Animation walk = CalibratedWalk(HumanoidProportions());
  const std::vector<Convention> conventions = Conventions();
  const std::map<std::string, std::pair<std::string, double>> expected = {
      {"z_up", {"cm", 1.0}}, {"metres", {"m", 100.0}}, {"inches", {"inch", 2.54}}};
  for (const Convention& c : conventions) {
    const auto it = expected.find(c.name);
    if (it == expected.end()) continue;
    SCOPED_TRACE(c.name);
    const Animation converted = c.make(walk);
    const JointMap map = *MapToCanonical(converted.skeleton);
    absl::StatusOr<ReferencePose> reference =
        FindReferencePose(converted.skeleton, map, &converted.motion);
    ASSERT_TRUE(reference.ok()) << reference.status();
    EXPECT_EQ(reference->unit, it->second.first);
    EXPECT_EQ(reference->centimetres_per_unit, it->second.second);
    EXPECT_EQ(reference->up, c.name == "z_up" ? glm::dvec3(0, 0, 1) : glm::dvec3(0, 1, 0));
  }
}

TEST(ConformedSkeletonTest, AZeroPoseThatIsNoStandingPoseWithoutFramesIsDoubtful) {
  const Animation walk = CalibratedWalk(HumanoidProportions());
  // Every bone along X and no motion to find a pose in: the reference is the
  // zero pose straightened, and it says so.
  const Convention along_x = Conventions()[3];
  ASSERT_EQ(along_x.name, "bones_along_x");
  const Animation folded = along_x.make(walk);
  const JointMap map = *MapToCanonical(folded.skeleton);
  absl::StatusOr<ReferencePose> reference = FindReferencePose(folded.skeleton, map, nullptr);
  ASSERT_TRUE(reference.ok()) << reference.status();
  EXPECT_EQ(reference->source, ReferenceSource::kDerivedFromZeroPose);
  EXPECT_TRUE(reference->doubtful);
  EXPECT_THAT(reference->description, HasSubstr("DOUBTFUL"));
}

TEST(ConformedSkeletonTest, ANamedReferenceFrameThatDoesNotExistIsRefused) {
  const Animation walk = CalibratedWalk(HumanoidProportions());
  const JointMap map = *MapToCanonical(walk.skeleton);
  absl::StatusOr<ReferencePose> reference =
      FindReferencePose(walk.skeleton, map, &walk.motion, ReferenceOptions{1000});
  EXPECT_EQ(reference.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(reference.status().message(), HasSubstr("reference frame 1000 does not exist"));
}

}  // namespace
}  // namespace retarget
