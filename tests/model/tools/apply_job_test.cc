// ApplyJob (model/core/apply_job.h) as `retarget apply` runs it, on procedural
// animations written to a temp dir.
#include "model/core/apply_job.h"

#include <filesystem>
#include <fstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/bvh.h"
#include "model/core/metrics.h"
#include "model/core/motion_io.h"
#include "model/core/procedural.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

// Bounds: a copy onto its own skeleton scores 0 but for rounding: double FK
// in memory (~1e-22 cm2) and 9 written BVH digits (~1e-10 cm2): 1e-6 cm2. The
// written rest offsets keep 9 digits of <= ~100 cm (within 1e-6 cm; bound
// 1e-4), the frame rate the Frame Time's digits (1e-3 fps).

using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr double kFps = 24.0;

std::string Message(const absl::Status& status) { return std::string(status.message()); }

// Writes MakeProceduralAnimation(preset, kind) as DIR/<preset>_<kind>.bvh.
std::string WriteProcedural(const std::string& dir, const std::string& preset,
                            const std::string& kind, int frames, double fps = kFps) {
  const absl::StatusOr<Animation> animation = MakeProceduralAnimation(preset, kind, frames, fps);
  EXPECT_TRUE(animation.ok()) << animation.status();
  const std::string path = dir + "/" + preset + "_" + kind + ".bvh";
  const absl::Status written = WriteBvh(*animation, path);
  EXPECT_TRUE(written.ok()) << written;
  return path;
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

void ExpectSameHierarchy(const Skeleton& actual, const Skeleton& expected) {
  ASSERT_EQ(actual.size(), expected.size());
  for (int j = 0; j < expected.size(); ++j) {
    EXPECT_EQ(actual.joints[j].name, expected.joints[j].name) << "joint " << j;
    EXPECT_EQ(actual.joints[j].parent, expected.joints[j].parent) << "joint " << j;
  }
}

void ExpectScoresNearZero(const Animation& pred, const Animation& truth, double tolerance) {
  const absl::StatusOr<std::vector<WindowScores>> windows = ScoreAnimations(pred, truth);
  ASSERT_TRUE(windows.ok()) << windows.status();
  ASSERT_FALSE(windows->empty());
  for (const WindowScores& w : *windows) {
    EXPECT_LT(w.global_mse, tolerance) << "window [" << w.begin << ", " << w.end << ")";
    EXPECT_LT(w.local_mse, tolerance) << "window [" << w.begin << ", " << w.end << ")";
  }
}

class ApplyJobTest : public ::testing::Test {
 protected:
  std::string dir_ = testing::MakeTempDir();
};

TEST_F(ApplyJobTest, CopyOntoItselfScoresZero) {
  const std::string walk = WriteProcedural(dir_, "average", "walk", 60);
  ApplyJob job;
  job.source_path = walk;
  job.target_path = walk;
  job.out_path = dir_ + "/out/walk.bvh";  // the output folder is created
  job.source_options.gltf.fps = kFps;
  const absl::StatusOr<Animation> result = job.Run();
  ASSERT_TRUE(result.ok()) << result.status();
  const absl::StatusOr<Animation> written = ReadMotionFile(job.out_path);
  ASSERT_TRUE(written.ok()) << written.status();
  const absl::StatusOr<Animation> truth = ReadMotionFile(walk);
  ASSERT_TRUE(truth.ok()) << truth.status();
  ExpectScoresNearZero(*result, *truth, 1e-6);
  ExpectScoresNearZero(*written, *truth, 1e-6);
}

TEST_F(ApplyJobTest, CopyOntoAnotherPresetKeepsTimingAndTargetHierarchy) {
  const std::string source = WriteProcedural(dir_, "average", "wave", 50);
  // The target's own motion (other length and rate) is ignored.
  const std::string target = WriteProcedural(dir_, "long_arms", "squat", 7, 60.0);
  ApplyJob job;
  job.source_path = source;
  job.target_path = target;
  job.out_path = dir_ + "/wave_on_long_arms.bvh";
  const absl::StatusOr<Animation> result = job.Run();
  ASSERT_TRUE(result.ok()) << result.status();
  const absl::StatusOr<Animation> target_animation = ReadMotionFile(target);
  ASSERT_TRUE(target_animation.ok()) << target_animation.status();

  EXPECT_EQ(result->motion.frame_count(), 50);
  EXPECT_DOUBLE_EQ(result->motion.fps, kFps);
  ExpectSameHierarchy(result->skeleton, target_animation->skeleton);

  const absl::StatusOr<Animation> written = ReadMotionFile(job.out_path);
  ASSERT_TRUE(written.ok()) << written.status();
  EXPECT_EQ(written->motion.frame_count(), 50);
  EXPECT_NEAR(written->motion.fps, kFps, 1e-3);
  ExpectSameHierarchy(written->skeleton, target_animation->skeleton);
  for (int j = 0; j < written->skeleton.size(); ++j) {
    const Joint& got = written->skeleton.joints[j];
    const Joint& want = target_animation->skeleton.joints[j];
    EXPECT_NEAR(glm::length(got.rest.translation - want.rest.translation), 0.0, 1e-4) << got.name;
    EXPECT_EQ(got.end_site.has_value(), want.end_site.has_value()) << got.name;
  }
}

TEST_F(ApplyJobTest, BvhOntoGltfSkeletonOutput) {
  const std::string walk = WriteProcedural(dir_, "tall", "walk", 30);
  const absl::StatusOr<Animation> truth = ReadMotionFile(walk);
  ASSERT_TRUE(truth.ok()) << truth.status();
  for (const char* extension : {".gltf", ".glb"}) {
    SCOPED_TRACE(extension);
    ApplyJob job;
    job.source_path = walk;
    job.target_path = walk;  // a BVH target: a skeleton-only glTF is written
    job.out_path = dir_ + "/walk" + extension;
    const absl::StatusOr<Animation> result = job.Run();
    ASSERT_TRUE(result.ok()) << result.status();
    ASSERT_TRUE(std::filesystem::is_regular_file(job.out_path));

    MotionReadOptions options;
    options.gltf.fps = kFps;
    const absl::StatusOr<Animation> back = ReadMotionFile(job.out_path, options);
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(back->motion.frame_count(), 30);
    EXPECT_DOUBLE_EQ(back->motion.fps, kFps);
    ExpectSameHierarchy(back->skeleton, truth->skeleton);
    ExpectScoresNearZero(*back, *truth, 1e-6);
  }
}

TEST_F(ApplyJobTest, ValidateMissingSourceIsNotFoundNamingIt) {
  const std::string target = WriteProcedural(dir_, "average", "walk", 5);
  ApplyJob job;
  job.source_path = dir_ + "/no_such_clip.bvh";
  job.target_path = target;
  job.out_path = dir_ + "/out.bvh";
  const absl::Status status = job.Validate();
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(Message(status), AllOf(HasSubstr("source"), HasSubstr(job.source_path)));
  EXPECT_EQ(job.Run().status().code(), absl::StatusCode::kNotFound);
  EXPECT_FALSE(std::filesystem::exists(job.out_path));
}

TEST_F(ApplyJobTest, ValidateMissingTargetIsNotFoundNamingIt) {
  const std::string source = WriteProcedural(dir_, "average", "walk", 5);
  ApplyJob job;
  job.source_path = source;
  job.target_path = dir_ + "/no_such_character.glb";
  job.out_path = dir_ + "/out.bvh";
  const absl::Status status = job.Validate();
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(Message(status), AllOf(HasSubstr("target"), HasSubstr(job.target_path)));
}

TEST_F(ApplyJobTest, ValidateUnsupportedExtensionNamesIt) {
  const std::string walk = WriteProcedural(dir_, "average", "walk", 5);
  const std::string fbx = dir_ + "/clip.fbx";
  WriteText(fbx, "not really fbx");
  {
    ApplyJob job;
    job.source_path = fbx;
    job.target_path = walk;
    job.out_path = dir_ + "/out.bvh";
    const absl::Status status = job.Validate();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(Message(status), AllOf(HasSubstr("'.fbx'"), HasSubstr(fbx)));
  }
  {
    ApplyJob job;
    job.source_path = walk;
    job.target_path = walk;
    job.out_path = dir_ + "/out.fbx";
    const absl::Status status = job.Validate();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(Message(status), HasSubstr("'.fbx'"));
  }
  {
    ApplyJob job;
    job.source_path = walk;
    job.target_path = walk;
    job.out_path = dir_ + "/out";
    const absl::Status status = job.Validate();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(Message(status), HasSubstr("no file extension"));
  }
}

TEST_F(ApplyJobTest, ValidateEmptyPaths) {
  const std::string walk = WriteProcedural(dir_, "average", "walk", 5);
  ApplyJob job;
  job.source_path = walk;
  job.target_path = walk;
  EXPECT_EQ(job.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Message(job.Validate()), HasSubstr("no output file"));
  job.out_path = dir_ + "/out.bvh";
  EXPECT_TRUE(job.Validate().ok()) << job.Validate();
  job.source_path = "";
  EXPECT_EQ(job.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Message(job.Validate()), HasSubstr("no source file"));
}

TEST_F(ApplyJobTest, ParseRetargetMethod) {
  EXPECT_TRUE(ParseRetargetMethod("copy").ok());
  const absl::StatusOr<RetargetMethod> bad = ParseRetargetMethod("magic");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Message(bad.status()), AllOf(HasSubstr("'magic'"), HasSubstr("copy")));
}

TEST_F(ApplyJobTest, NonHumanoidTargetIsRefusedWithAdvice) {
  const std::string source = WriteProcedural(dir_, "average", "walk", 5);
  const std::string chain = dir_ + "/chain.bvh";
  WriteText(chain,
            "HIERARCHY\n"
            "ROOT Base\n{\n  OFFSET 0 0 0\n"
            "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
            "  JOINT Middle\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
            "    End Site\n    {\n      OFFSET 0 10 0\n    }\n  }\n}\n"
            "MOTION\nFrames: 1\nFrame Time: 0.033333\n0 0 0 0 0 0 0 0 0\n");
  ApplyJob job;
  job.source_path = source;
  job.target_path = chain;
  job.out_path = dir_ + "/out.bvh";
  const absl::StatusOr<Animation> result = job.Run();
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(
      Message(result.status()),
      AllOf(HasSubstr("target file '" + chain + "'"), HasSubstr("missing"), HasSubstr("Hips"),
            HasSubstr("LeftFoot"), HasSubstr("--target-joint-map"), HasSubstr("JSON")));
  EXPECT_FALSE(std::filesystem::exists(job.out_path));

  // The same skeleton as the source names the source's flag.
  job.source_path = chain;
  job.target_path = source;
  const absl::StatusOr<Animation> reversed = job.Run();
  ASSERT_FALSE(reversed.ok());
  EXPECT_THAT(Message(reversed.status()),
              AllOf(HasSubstr("source file '" + chain + "'"), HasSubstr("--source-joint-map")));
}

TEST_F(ApplyJobTest, MalformedUserJointMapNamesTheFile) {
  const std::string walk = WriteProcedural(dir_, "average", "walk", 5);
  const std::string map = dir_ + "/map.json";
  WriteText(map, "{\"Hips\": \"Hips\",");
  for (const bool on_source : {true, false}) {
    SCOPED_TRACE(on_source ? "source map" : "target map");
    ApplyJob job;
    job.source_path = walk;
    job.target_path = walk;
    job.out_path = dir_ + "/out.bvh";
    (on_source ? job.source_joint_map_path : job.target_joint_map_path) = map;
    const absl::StatusOr<Animation> result = job.Run();
    ASSERT_FALSE(result.ok());
    EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(Message(result.status()), AllOf(HasSubstr(map), HasSubstr("JSON")));
  }
}

TEST_F(ApplyJobTest, MissingUserJointMapNamesTheFile) {
  const std::string walk = WriteProcedural(dir_, "average", "walk", 5);
  ApplyJob job;
  job.source_path = walk;
  job.target_path = walk;
  job.out_path = dir_ + "/out.bvh";
  job.target_joint_map_path = dir_ + "/absent.json";
  const absl::StatusOr<Animation> result = job.Run();
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(Message(result.status()), HasSubstr(job.target_joint_map_path));
}

TEST_F(ApplyJobTest, ValidUserJointMapIsUsed) {
  const std::string walk = WriteProcedural(dir_, "average", "walk", 20);
  const std::string map = dir_ + "/map.json";
  WriteText(map, "{\"Hips\": \"Hips\", \"LeftFoot\": \"LeftFoot\"}");
  ApplyJob job;
  job.source_path = walk;
  job.target_path = walk;
  job.out_path = dir_ + "/out.bvh";
  job.source_joint_map_path = map;
  job.target_joint_map_path = map;
  const absl::StatusOr<Animation> result = job.Run();
  ASSERT_TRUE(result.ok()) << result.status();
  const absl::StatusOr<Animation> truth = ReadMotionFile(walk);
  ASSERT_TRUE(truth.ok()) << truth.status();
  ExpectScoresNearZero(*result, *truth, 1e-6);
}

}  // namespace
}  // namespace retarget
