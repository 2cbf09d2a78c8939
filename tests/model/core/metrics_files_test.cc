// ScoreAnimations: scoring through the joint mapping (metrics_files.cc).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/forward_kinematics.h"
#include "model/core/metrics.h"
#include "model/core/procedural.h"
#include "tests/model/core/procedural_clip_fixture.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;

Animation Procedural(std::string_view preset, std::string_view kind, int frames) {
  absl::StatusOr<Animation> a = MakeProceduralAnimation(preset, kind, frames, 30.0);
  EXPECT_TRUE(a.ok()) << a.status();
  return *std::move(a);
}

TEST(ScoreAnimationsTest, WalkAgainstItselfScoresZero) {
  const Animation walk = Procedural("average", "walk", 250);
  absl::StatusOr<std::vector<WindowScores>> windows = ScoreAnimations(walk, walk);
  ASSERT_TRUE(windows.ok()) << windows.status();
  ASSERT_EQ(windows->size(), 3u);
  for (const WindowScores& w : *windows) {
    EXPECT_EQ(w.global_mse, 0.0);
    EXPECT_EQ(w.local_mse, 0.0);
    ASSERT_TRUE(w.skate.has_value());
    // Behaviour, not rounding: where the truth's foot is planted the procedural walk's
    // own foot moves less than 10 um per frame (the identical error terms are exactly 0).
    EXPECT_LT(*w.skate, 1e-3);
  }
}

TEST(ScoreAnimationsTest, MatchesScoringTheCanonicalSkeletonDirectly) {
  // The procedural humanoid is already canonical: mapping it must give its own
  // FK transforms, and a namespace prefix on the prediction changes nothing.
  const Animation truth = Procedural("average", "walk", 130);
  Animation pred = Procedural("tall", "walk", 130);
  for (Joint& joint : pred.skeleton.joints) joint.name = "mixamorig:" + joint.name;
  absl::StatusOr<std::vector<WindowScores>> mapped = ScoreAnimations(pred, truth);
  ASSERT_TRUE(mapped.ok()) << mapped.status();

  absl::StatusOr<ClipScores> direct = ScoreClip(::retarget::testing::ProceduralClipOf(pred),
                                                ::retarget::testing::ProceduralClipOf(truth));
  ASSERT_TRUE(direct.ok()) << direct.status();
  ASSERT_EQ(mapped->size(), direct->windows.size());
  for (size_t i = 0; i < mapped->size(); ++i) {
    const WindowScores& a = (*mapped)[i];
    const WindowScores& b = direct->windows[i];
    EXPECT_GT(a.global_mse, 0.0);
    // Both paths are double throughout and differ at most in the order they add frames and
    // joints: n terms (here 130 frames x 22 canonical joints) put them within 2n * 2^-53 relatively, under 1e-12;
    // 1e-9 would still catch a joint mapped wrong (an error of whole percent).
    EXPECT_NEAR(a.global_mse, b.global_mse, 1e-9 * b.global_mse);
    EXPECT_NEAR(a.local_mse, b.local_mse, 1e-9 * b.local_mse);
    EXPECT_EQ(a.skate.has_value(), b.skate.has_value());
    if (a.skate && b.skate) {
      EXPECT_NEAR(*a.skate, *b.skate, 1e-9);  // cm, double: the same reasoning, absolute
    }
  }
}

TEST(ScoreAnimationsTest, MismatchedFramesAreInvalid) {
  const absl::StatusOr<std::vector<WindowScores>> windows =
      ScoreAnimations(Procedural("average", "squat", 100), Procedural("child", "squat", 90));
  EXPECT_EQ(windows.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(windows.status().message(), HasSubstr("procedural:child:squat"));
}

TEST(ScoreAnimationsTest, UnmappableSkeletonNamesTheClip) {
  Animation pred = Procedural("average", "wave", 10);
  // Names no rule knows on a star of bones (every joint on the root): neither
  // the names nor the shape map it.
  for (int j = 0; j < pred.skeleton.size(); ++j) {
    pred.skeleton.joints[j].name = "bone_" + pred.skeleton.joints[j].name;
    pred.skeleton.joints[j].parent = j == 0 ? -1 : 0;
  }
  pred.source = "odd.bvh";
  const absl::StatusOr<std::vector<WindowScores>> windows =
      ScoreAnimations(pred, Procedural("average", "wave", 10));
  EXPECT_FALSE(windows.ok());
  EXPECT_THAT(windows.status().message(), HasSubstr("odd.bvh"));
}

}  // namespace
}  // namespace retarget
