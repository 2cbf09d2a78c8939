// The no-truth score (pose_fidelity.h): a motion against itself is perfect, a
// turned limb shows in its segment, and `retarget apply` (copy) carries the
// performer's pose for every shared capture, as source and as target.
#include "model/core/pose_fidelity.h"

#include <algorithm>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/apply_job.h"
#include "model/core/joint_map.h"
#include "model/core/motion_io.h"
#include "tests/model/core/capture_conventions.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

TEST(PoseFidelityTest, AMotionAgainstItselfIsPerfect) {
  const Animation walk = testing::CalibratedWalk(HumanoidProportions());
  const JointMap map = *MapToCanonical(walk.skeleton);
  const absl::StatusOr<PoseFidelity> score = ScorePoseFidelity(walk, map, walk, map);
  ASSERT_TRUE(score.ok()) << score.status();
  EXPECT_EQ(score->frames, walk.motion.frame_count());
  // Directions of the same positions: acos of a dot product rounded near 1
  // is at most ~1e-6 rad (sqrt of 2 eps).
  EXPECT_LT(score->limb_error_p95_deg, 1e-4);
  EXPECT_EQ(score->source_upright, 1.0);
  EXPECT_EQ(score->result_upright, 1.0);
  EXPECT_EQ(score->feet_on_floor, 1.0);
  EXPECT_GT(score->source_contact_slide, 0.0);
  EXPECT_EQ(score->result_contact_slide, score->source_contact_slide);
}

TEST(PoseFidelityTest, ATurnedForearmShowsInItsSegmentOnly) {
  const Animation walk = testing::CalibratedWalk(HumanoidProportions());
  const JointMap map = *MapToCanonical(walk.skeleton);
  Animation bent = walk;
  const int elbow = map.bindings[kLeftForeArm].joint;
  for (int f = 0; f < bent.motion.frame_count(); ++f) {
    bent.motion.rotation(f, elbow) =
        bent.motion.rotation(f, elbow) * glm::angleAxis(glm::radians(40.0), glm::dvec3(0, 0, 1));
  }
  const absl::StatusOr<PoseFidelity> score = ScorePoseFidelity(walk, map, bent, map);
  ASSERT_TRUE(score.ok()) << score.status();
  for (int k = 0; k < kFidelitySegmentCount; ++k) {
    const std::string name = kFidelitySegmentNames[k];
    if (name == "left forearm") {
      EXPECT_GT(score->segment_error_mean_deg[k], 20.0) << name;
    } else {
      // The best constant rotation spreads a little of the forearm's error.
      EXPECT_LT(score->segment_error_mean_deg[k], 5.0) << name;
    }
  }
}

TEST(PoseFidelityTest, FrameCountsThatDifferAreRefused) {
  const Animation walk = testing::CalibratedWalk(HumanoidProportions());
  const JointMap map = *MapToCanonical(walk.skeleton);
  Animation shorter = walk;
  TruncateFrames(&shorter.motion, walk.motion.frame_count() - 1);
  const absl::StatusOr<PoseFidelity> score = ScorePoseFidelity(walk, map, shorter, map);
  EXPECT_EQ(score.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(score.status().message(), HasSubstr("frames"));
}

// Every shared capture onto each of the six Mixamo characters (BVH) and onto
// a glTF character, and a Mixamo motion onto every capture's skeleton: every
// run succeeds with the default job and is scored against its source. The
// per-run bounds hold today's worst run (docs/RESULTS.md "Real captures") with
// a margin, the medians today's typical run; the project's targets (10 and 30
// degrees for every run) are tighter, and RESULTS.md says which runs miss
// them and why.
class CaptureScoreTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = testing::MakeTempDir(); }
  void TearDown() override { fs::remove_all(dir_); }

  struct Run {
    std::string name;
    PoseFidelity score;
  };

  // `retarget apply --source S --target T` and the score of its result.
  void ApplyAndScore(const std::string& source, const std::string& target) {
    const std::string name =
        fs::path(source).stem().string() + " -> " + fs::path(target).stem().string();
    ApplyJob job;
    job.source_path = source;
    job.target_path = target;
    job.out_path = dir_ + "/out" + fs::path(target).extension().string();
    const absl::StatusOr<Animation> result = job.Run();
    ASSERT_TRUE(result.ok()) << name << ": " << result.status();
    const absl::StatusOr<Animation> source_animation = ReadMotionFile(source);
    ASSERT_TRUE(source_animation.ok()) << source_animation.status();
    const absl::StatusOr<JointMap> source_map = MapSkeleton(*source_animation, "", source);
    const absl::StatusOr<JointMap> result_map = MapSkeleton(*result, "", "result");
    ASSERT_TRUE(source_map.ok() && result_map.ok()) << name;
    const absl::StatusOr<PoseFidelity> score =
        ScorePoseFidelity(*source_animation, *source_map, *result, *result_map);
    ASSERT_TRUE(score.ok()) << name << ": " << score.status();
    runs_.push_back({name, *score});
  }

  std::string dir_;
  std::vector<Run> runs_;
};

TEST_F(CaptureScoreTest, CopyCarriesThePerformersPoseForEveryCapture) {
  REQUIRE_SHARED_DATA();
  REQUIRE_UNPACKED_DATA();
  const std::string captures = testing::UnpackedDataDir() + "/foreign-mocap";
  if (!fs::exists(captures)) GTEST_SKIP() << captures << " not unpacked (foreign-mocap.tar.gz)";
  const std::string mixamo = testing::UnpackedDataDir() + "/mixamo";
  const std::string aj_motion = mixamo + "/Aj/Catwalk Idle To Walk Forward.bvh";
  const std::string gltf_character = testing::SharedDataDir() + "/gltf/Xbot-threejs.glb";
  std::map<std::string, std::vector<std::string>> by_system;
  for (const auto& entry : fs::recursive_directory_iterator(captures)) {
    if (entry.path().extension() == ".bvh") {
      by_system[entry.path().parent_path().filename().string()].push_back(entry.path().string());
    }
  }
  int clips = 0;
  for (auto& [system, files] : by_system) {
    std::sort(files.begin(), files.end());
    for (const std::string& file : files) {
      for (const char* character : {"Aj", "BigVegas", "Goblin_m", "Kaya", "Mremireh_m",
                                    "Vampire_m"}) {
        ApplyAndScore(file, mixamo + "/rest/" + character + ".bvh");
      }
      ApplyAndScore(file, gltf_character);
      ApplyAndScore(aj_motion, file);
      ++clips;
    }
  }
  EXPECT_EQ(clips, 24 + 6 + 3);  // bandai/, animated-drawings/, cmu/
  std::vector<double> means, p95s;
  for (const Run& run : runs_) {
    const PoseFidelity& s = run.score;
    std::printf("%-64s mean %5.1f p95 %5.1f upright %.2f/%.2f feet on floor %.2f\n",
                run.name.c_str(), s.limb_error_mean_deg, s.limb_error_p95_deg, s.source_upright,
                s.result_upright, s.feet_on_floor);
    EXPECT_LT(s.limb_error_mean_deg, 12.0) << run.name;
    EXPECT_LT(s.limb_error_p95_deg, 50.0) << run.name;
    EXPECT_NEAR(s.result_upright, s.source_upright, 0.1) << run.name;
    EXPECT_GT(s.feet_on_floor, 0.6) << run.name;
    means.push_back(s.limb_error_mean_deg);
    p95s.push_back(s.limb_error_p95_deg);
  }
  std::sort(means.begin(), means.end());
  std::sort(p95s.begin(), p95s.end());
  std::printf("%zu runs: median mean %.1f deg (worst %.1f), median p95 %.1f deg (worst %.1f)\n",
              runs_.size(), means[means.size() / 2], means.back(), p95s[p95s.size() / 2],
              p95s.back());
  EXPECT_EQ(runs_.size(), 8u * clips);
  EXPECT_LT(means[means.size() / 2], 4.0);
  EXPECT_LT(p95s[p95s.size() / 2], 12.0);
}

}  // namespace
}  // namespace retarget
