#include "model/core/apply_job.h"

#include <filesystem>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/copy_retarget.h"
#include "model/core/procedural.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

TEST(ApplyJobTest, ParsesTheModelMethod) {
  EXPECT_EQ(*ParseRetargetMethod("copy"), RetargetMethod::kCopy);
  EXPECT_EQ(*ParseRetargetMethod("model"), RetargetMethod::kModel);
  EXPECT_THAT(ParseRetargetMethod("nkn").status().message(), HasSubstr("available: copy, model"));
}

class ApplyJobModelTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir();
    Animation clip;
    clip.skeleton = MakeHumanoid(HumanoidProportions());
    absl::StatusOr<Motion> motion = MakeProceduralMotion(clip.skeleton, "walk", 12, 30.0);
    ASSERT_TRUE(motion.ok()) << motion.status();
    clip.motion = *motion;
    source_ = dir_ + "/walk.bvh";
    ASSERT_TRUE(WriteMotionFile(clip, source_).ok());
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string dir_;
  std::string source_;
};

TEST_F(ApplyJobModelTest, ModelMethodWithoutARetargeterIsRejected) {
  ApplyJob job;
  job.method = RetargetMethod::kModel;
  job.source_path = job.target_path = source_;
  job.out_path = dir_ + "/out.bvh";
  const absl::Status status = job.Validate();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("--model"));
}

TEST_F(ApplyJobModelTest, ModelMethodRunsThePluggedInRetargeter) {
  int calls = 0;
  ApplyJob job;
  job.method = RetargetMethod::kModel;
  job.source_path = job.target_path = source_;
  job.out_path = dir_ + "/out/model.bvh";
  job.model_retargeter = [&calls](const Animation& source, const JointMap& source_map,
                                  const Skeleton& target, const JointMap& target_map) {
    ++calls;
    return CopyRetarget(source, source_map, target, target_map);
  };
  absl::StatusOr<Animation> result = job.Run();
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(result->motion.frame_count(), 12);
  EXPECT_TRUE(fs::is_regular_file(job.out_path));
}

}  // namespace
}  // namespace retarget
