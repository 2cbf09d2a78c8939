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

// --contacts off (the default) is the method's output bit for bit; on, it is
// that output planted (PlantFeet), for any method.
TEST_F(ApplyJobModelTest, PlantingIsOffByDefaultAndOnPlantsTheMethodsOutput) {
  const std::string target = dir_ + "/short_legs.bvh";
  Animation short_legs;
  short_legs.skeleton = MakeHumanoid(*HumanoidPreset("short_legs"));
  short_legs.motion = RestMotion(short_legs.skeleton, 1, 30.0);
  ASSERT_TRUE(WriteMotionFile(short_legs, target).ok());
  ApplyJob job;
  job.method = RetargetMethod::kCopy;
  job.source_path = source_;
  job.target_path = target;
  job.out_path = dir_ + "/off.bvh";
  EXPECT_FALSE(job.plant_feet);
  absl::StatusOr<Animation> off = job.Run();
  ASSERT_TRUE(off.ok()) << off.status();
  absl::StatusOr<Animation> source = ReadMotionFile(source_);
  ASSERT_TRUE(source.ok());
  const JointMap source_map = *MapToCanonical(source->skeleton);
  const JointMap target_map = *MapToCanonical(off->skeleton);
  absl::StatusOr<Motion> copy = CopyRetarget(*source, source_map, off->skeleton, target_map);
  ASSERT_TRUE(copy.ok());
  EXPECT_EQ(off->motion.rotations, copy->rotations);
  EXPECT_EQ(off->motion.translations, copy->translations);

  job.plant_feet = true;
  job.out_path = dir_ + "/on.bvh";
  absl::StatusOr<Animation> on = job.Run();
  ASSERT_TRUE(on.ok()) << on.status();
  Motion planted = *copy;
  ASSERT_TRUE(PlantFeet(*source, source_map, off->skeleton, target_map, FootPlantingOptions(),
                        &planted)
                  .ok());
  EXPECT_EQ(on->motion.rotations, planted.rotations);
  EXPECT_NE(on->motion.rotations, copy->rotations);
}

}  // namespace
}  // namespace retarget
