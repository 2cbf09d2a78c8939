// The same motion on the same body written in each capture convention (Z up,
// metres, inches, bones along X with their orients in the rotations, an
// A-pose rest, a lying zero pose, six channels on every joint, a ground-level
// root above the hips, names no rule knows) must retarget through `retarget apply`'s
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
#include "tests/model/core/capture_conventions.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

using testing::CalibratedWalk;
using testing::Convention;
using testing::Conventions;
using testing::Same;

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
      const int o = original.skeleton.Find(convention.original_name(result.skeleton.joints[j].name));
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
  absl::StatusOr<JointMap> source_map = MapToCanonical(converted.skeleton, {}, &converted.motion);
  absl::StatusOr<JointMap> result_map = MapToCanonical(onto_original.skeleton);
  ASSERT_TRUE(source_map.ok() && result_map.ok());
  absl::StatusOr<PoseFidelity> score =
      ScorePoseFidelity(converted, *source_map, onto_original, *result_map);
  ASSERT_TRUE(score.ok()) << score.status();
  EXPECT_LT(score->limb_error_mean_deg, 0.1);
  EXPECT_EQ(score->result_upright, score->source_upright);
  EXPECT_EQ(score->feet_on_floor, 1.0);
  EXPECT_GT(score->source_contact_slide, 0.0);  // the walk has planted steps
  EXPECT_NEAR(score->result_contact_slide, score->source_contact_slide, 1e-6);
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

namespace retarget {
namespace {

// A reference pose given as a file (a calibration take of the same rig): its
// first frame is taken as a named frame of the clip is; another rig's file,
// or a frame and a file for one side, is refused naming what is wrong.
TEST(ReferencePoseFileTest, AFilesFirstFrameIsTakenAsTheClipsOwnFrameWouldBe) {
  const std::string dir = testing::MakeTempDir();
  const Animation original = CalibratedWalk(HumanoidProportions());
  Animation converted;
  for (const Convention& convention : Conventions()) {
    if (convention.name == "bones_along_x") converted = convention.make(original);
  }
  ASSERT_GT(converted.skeleton.size(), 0);
  Animation calibration = converted;
  TruncateFrames(&calibration.motion, 1);
  ASSERT_TRUE(WriteMotionFile(converted, dir + "/capture.bvh").ok());
  ASSERT_TRUE(WriteMotionFile(calibration, dir + "/calibration.bvh").ok());
  ASSERT_TRUE(WriteMotionFile(original, dir + "/character.bvh").ok());
  const auto apply = [&](int frame, const std::string& pose) {
    ApplyJob job;
    job.source_path = dir + "/capture.bvh";
    job.target_path = dir + "/character.bvh";
    job.out_path = dir + "/out.bvh";
    job.source_reference_frame = frame;
    job.source_reference_pose_path = pose;
    return job.Run();
  };
  const absl::StatusOr<Animation> by_frame = apply(0, "");
  const absl::StatusOr<Animation> by_file = apply(-1, dir + "/calibration.bvh");
  ASSERT_TRUE(by_frame.ok()) << by_frame.status();
  ASSERT_TRUE(by_file.ok()) << by_file.status();
  const std::vector<glm::dvec3> a = WorldPositions(by_frame->skeleton, by_frame->motion);
  const std::vector<glm::dvec3> b = WorldPositions(by_file->skeleton, by_file->motion);
  ASSERT_EQ(a.size(), b.size());
  double worst = 0.0;
  for (size_t i = 0; i < a.size(); ++i) worst = std::max(worst, glm::length(a[i] - b[i]));
  EXPECT_LT(worst, 1e-9);  // the same pose, floor and feet: the same arithmetic

  ASSERT_TRUE(WriteMotionFile(testing::Renamed(calibration), dir + "/other_rig.bvh").ok());
  const absl::StatusOr<Animation> other_rig = apply(-1, dir + "/other_rig.bvh");
  EXPECT_EQ(other_rig.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(other_rig.status().message(), HasSubstr("other_rig.bvh"));
  EXPECT_THAT(other_rig.status().message(), HasSubstr("same rig"));
  const absl::StatusOr<Animation> both = apply(0, dir + "/calibration.bvh");
  EXPECT_EQ(both.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(both.status().message(), HasSubstr("not both"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace retarget

namespace retarget {
namespace {

// A skeleton mapped by its shape is said, as an assumed reference pose is.
TEST(ApplyNotesTest, AMappingByShapeIsSaid) {
  const std::string dir = testing::MakeTempDir();
  const Animation original = CalibratedWalk(HumanoidProportions());
  ASSERT_TRUE(WriteMotionFile(testing::Renamed(original), dir + "/unknown.bvh").ok());
  ASSERT_TRUE(WriteMotionFile(original, dir + "/named.bvh").ok());
  std::vector<std::string> notes;
  ApplyJob job;
  job.source_path = dir + "/unknown.bvh";
  job.target_path = dir + "/named.bvh";
  job.out_path = dir + "/out.bvh";
  job.note = [&](const std::string& line) { notes.push_back(line); };
  ASSERT_TRUE(job.Run().ok());
  ASSERT_FALSE(notes.empty());
  EXPECT_THAT(notes[0], HasSubstr("unknown.bvh"));
  EXPECT_THAT(notes[0], HasSubstr("mapped by its shape"));
  for (const std::string& line : notes) EXPECT_THAT(line, ::testing::Not(HasSubstr("named.bvh': no naming")));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace retarget
