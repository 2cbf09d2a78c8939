#include "model/core/metrics.h"

#include <cmath>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>

#include "model/core/forward_kinematics.h"
#include "model/core/procedural.h"
#include "tests/model/core/procedural_clip_fixture.h"

namespace retarget {
namespace {

constexpr int kJ = kCanonicalJointCount;

// Tolerances (double precision, eps = 2.2e-16; positions within ~300 cm, one
// ulp there 5.7e-14):
// - "Exactly zero" after a rigid motion applied and taken away again (a shift,
//   a turn about the root): each coordinate is off by a few ulps, so a squared
//   distance by ~1e-26; 1e-18 / 1e-20 hold that with margin, and any real
//   error (1e-6 cm or more: 1e-12 cm2) is far above.
// - Values built from exactly representable offsets (3-4-5, 1 cm/frame): each
//   squared distance d^2 is off by about 2 d ulp (d <= 120 cm: 1.4e-11), a mean
//   of them by as much; 1e-9 .. 1e-12 are chosen per magnitude above that.
// - Sums of a handful of bone lengths or unit vectors (height, heading): a few
//   eps of the value, 1e-9 for ~170 cm and 1e-12 for 1.

CanonicalClip ClipOf(const Animation& animation) {
  return ::retarget::testing::ProceduralClipOf(animation);
}

// A clip holding the average humanoid's rest pose for `frames` frames.
CanonicalClip StaticClip(int frames) {
  Animation a;
  a.skeleton = MakeHumanoid({});
  a.motion = RestMotion(a.skeleton, frames, 30.0);
  return ClipOf(a);
}

Animation Procedural(std::string_view kind, int frames) {
  absl::StatusOr<Animation> a = MakeProceduralAnimation("average", kind, frames, 30.0);
  EXPECT_TRUE(a.ok()) << a.status();
  return *std::move(a);
}

glm::dvec3& P(CanonicalClip& clip, int frame, int joint);

// The rest pose with the ankles lowered onto the toes' height, so all four foot
// joints are on the floor (the rest ankle stands ~0.05 h high, at the contact
// threshold, which would make these tests depend on the proportions).
CanonicalClip FlatFootedClip(int frames) {
  CanonicalClip clip = StaticClip(frames);
  for (int f = 0; f < frames; ++f) {
    P(clip, f, kLeftFoot).y = P(clip, f, kLeftToeBase).y;
    P(clip, f, kRightFoot).y = P(clip, f, kRightToeBase).y;
  }
  return clip;
}

glm::dvec3& P(CanonicalClip& clip, int frame, int joint) {
  return clip.world[static_cast<size_t>(frame) * kJ + joint].translation;
}
const glm::dvec3& P(const CanonicalClip& clip, int frame, int joint) {
  return clip.world[static_cast<size_t>(frame) * kJ + joint].translation;
}

TEST(MetricsTest, ScoreWindows) {
  using W = std::vector<std::pair<int, int>>;
  EXPECT_EQ(ScoreWindows(0), W{});
  EXPECT_EQ(ScoreWindows(1), (W{{0, 1}}));
  EXPECT_EQ(ScoreWindows(100), (W{{0, 100}}));
  EXPECT_EQ(ScoreWindows(120), (W{{0, 120}}));
  EXPECT_EQ(ScoreWindows(121), (W{{0, 120}, {1, 121}}));
  EXPECT_EQ(ScoreWindows(240), (W{{0, 120}, {120, 240}}));
  EXPECT_EQ(ScoreWindows(250), (W{{0, 120}, {120, 240}, {130, 250}}));
}

TEST(MetricsTest, ScoreClipUsesTheWindows) {
  for (int n : {100, 120, 250}) {
    const CanonicalClip clip = StaticClip(n);
    absl::StatusOr<ClipScores> scores = ScoreClip(clip, clip);
    ASSERT_TRUE(scores.ok()) << scores.status();
    const auto windows = ScoreWindows(n);
    ASSERT_EQ(scores->windows.size(), windows.size());
    for (size_t i = 0; i < windows.size(); ++i) {
      EXPECT_EQ(scores->windows[i].begin, windows[i].first);
      EXPECT_EQ(scores->windows[i].end, windows[i].second);
    }
  }
}

TEST(MetricsTest, IdenticalClipsScoreZero) {
  const CanonicalClip clip = ClipOf(Procedural("walk", 250));
  absl::StatusOr<ClipScores> scores = ScoreClip(clip, clip);
  ASSERT_TRUE(scores.ok()) << scores.status();
  ASSERT_EQ(scores->windows.size(), 3u);
  for (const WindowScores& w : scores->windows) {
    EXPECT_EQ(w.global_mse, 0.0);
    EXPECT_EQ(w.local_mse, 0.0);
    EXPECT_EQ(w.norm, 0.0);
    ASSERT_TRUE(w.skate.has_value()) << "the walk's feet are planted on some frames";
    EXPECT_GT(w.contact_count, 0);
    // Skate is the output's own foot speed on the truth's contact frames, so
    // it is not 0 here: it is what the truth itself skates, which for the
    // procedural walk is tiny (contact frames include the first frames of a
    // swing, when the foot moves slower than 0.005 h per frame).
    EXPECT_LT(*w.skate, 1e-3);
    for (int j = 0; j < kJ; ++j) {
      EXPECT_EQ(w.per_joint_global[j], 0.0);
      EXPECT_EQ(w.per_joint_local[j], 0.0);
    }
  }
  const ScoreSummary summary = Summarize(std::vector<ClipScores>{*scores});
  EXPECT_EQ(summary.windows, 3);
  EXPECT_EQ(summary.global_mse.mean, 0.0);
  EXPECT_EQ(summary.skate.count, 3);
}

TEST(MetricsTest, ConstantOffsetIsAlignedAway) {
  const CanonicalClip truth = ClipOf(Procedural("walk", 250));
  absl::StatusOr<ClipScores> self = ScoreClip(truth, truth);
  ASSERT_TRUE(self.ok()) << self.status();
  CanonicalClip pred = truth;
  for (Transform& t : pred.world) t.translation += glm::dvec3(37.0, -12.5, 80.25);
  absl::StatusOr<ClipScores> scores = ScoreClip(pred, truth);
  ASSERT_TRUE(scores.ok()) << scores.status();
  ASSERT_EQ(scores->windows.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    const WindowScores& w = scores->windows[i];
    EXPECT_NEAR(w.global_mse, 0.0, 1e-20);
    EXPECT_NEAR(w.local_mse, 0.0, 1e-20);
    // Skate is a speed (a difference of two positions): the shift cancels to
    // an ulp of the ~300 cm coordinates per frame, 1e-9 is far above that.
    EXPECT_NEAR(*w.skate, *self->windows[i].skate, 1e-9);
  }
}

TEST(MetricsTest, RootDriftIsAlignedPerWindow) {
  // The prediction drifts by 1 cm/frame along X: each window is re-aligned at
  // its first frame, so the error grows from 0 within each window only.
  const CanonicalClip truth = StaticClip(240);
  CanonicalClip pred = truth;
  for (int f = 0; f < 240; ++f) {
    for (int j = 0; j < kJ; ++j) P(pred, f, j).x += f;
  }
  absl::StatusOr<ClipScores> scores = ScoreClip(pred, truth);
  ASSERT_TRUE(scores.ok()) << scores.status();
  // mean over k = 0..119 of k^2 = 119 * 239 / 6.
  const double expected = 119.0 * 239.0 / 6.0;
  ASSERT_EQ(scores->windows.size(), 2u);
  for (const WindowScores& w : scores->windows) {
    EXPECT_NEAR(w.global_mse, expected, 1e-9);
    EXPECT_NEAR(w.local_mse, 0.0, 1e-18);
  }
}

TEST(MetricsTest, OneJointOffsetGivesDSquaredOver22) {
  const CanonicalClip truth = StaticClip(50);
  CanonicalClip pred = truth;
  for (int f = 0; f < 50; ++f) P(pred, f, kLeftHand) += glm::dvec3(3.0, 0.0, 4.0);  // d = 5
  absl::StatusOr<ClipScores> scores = ScoreClip(pred, truth);
  ASSERT_TRUE(scores.ok()) << scores.status();
  ASSERT_EQ(scores->windows.size(), 1u);
  const WindowScores& w = scores->windows[0];
  EXPECT_NEAR(w.global_mse, 25.0 / 22.0, 1e-12);
  EXPECT_NEAR(w.local_mse, 25.0 / 22.0, 1e-12);
  EXPECT_NEAR(w.per_joint_global[kLeftHand], 25.0, 1e-12);
  EXPECT_NEAR(w.per_joint_local[kLeftHand], 25.0, 1e-12);
  EXPECT_NEAR(w.per_joint_global[kRightHand], 0.0, 1e-24);
  EXPECT_NEAR(w.norm, 25.0 / 22.0 / (scores->height * scores->height) * 1000.0, 1e-15);
}

TEST(MetricsTest, HeightIsTheSpineAndLeftLegChain) {
  const CanonicalClip clip = StaticClip(1);
  const Skeleton s = MakeHumanoid({});
  double h = 0.0;
  for (int j : {kSpine, kSpine1, kSpine2, kNeck, kHead, kLeftLeg, kLeftFoot, kLeftToeBase}) {
    h += glm::length(s.joints[j].rest.translation);
  }
  EXPECT_NEAR(CanonicalHeight(clip.rest), h, 1e-9);
  absl::StatusOr<ClipScores> scores = ScoreClip(clip, clip);
  ASSERT_TRUE(scores.ok());
  EXPECT_NEAR(scores->height, h, 1e-9);
  EXPECT_NEAR(scores->floor_height, 0.0, 1e-9);
}

TEST(MetricsTest, LocalMseIgnoresHeading) {
  // The prediction is the truth turned 70 degrees about the vertical through
  // its root (root rotation included): the local MSE does not see it.
  const CanonicalClip truth = ClipOf(Procedural("walk", 100));
  CanonicalClip pred = truth;
  const glm::dquat turn = glm::angleAxis(glm::radians(70.0), glm::dvec3(0, 1, 0));
  for (int f = 0; f < 100; ++f) {
    const glm::dvec3 root = P(truth, f, kHips);
    for (int j = 0; j < kJ; ++j) {
      Transform& t = pred.world[f * kJ + j];
      t.translation = root + turn * (t.translation - root);
      t.rotation = turn * t.rotation;
    }
  }
  absl::StatusOr<ClipScores> scores = ScoreClip(pred, truth);
  ASSERT_TRUE(scores.ok()) << scores.status();
  EXPECT_NEAR(scores->windows[0].local_mse, 0.0, 1e-18);
  EXPECT_GT(scores->windows[0].global_mse, 10.0);
}

TEST(MetricsTest, HeadingUsesRestRelativeRootRotation) {
  // A rig whose root rest rotation is not identity (a glTF Z-up armature): the
  // heading is where the rest pose's +Z has turned to, so the rest pose faces +Z.
  CanonicalClip clip = StaticClip(1);
  const glm::dquat rest_rot = glm::angleAxis(glm::radians(-90.0), glm::dvec3(1, 0, 0));
  clip.rest[kHips].rotation = rest_rot;
  clip.world[kHips].rotation = rest_rot;
  auto heading = RootHeading(clip, 0);
  ASSERT_TRUE(heading.has_value());
  EXPECT_NEAR(heading->z, 1.0, 1e-12);
  clip.world[kHips].rotation = glm::angleAxis(glm::radians(90.0), glm::dvec3(0, 1, 0)) * rest_rot;
  heading = RootHeading(clip, 0);
  ASSERT_TRUE(heading.has_value());
  EXPECT_NEAR(heading->x, 1.0, 1e-12);
  // Root's +Z pointing straight up: no heading.
  clip.rest[kHips].rotation = glm::dquat(1, 0, 0, 0);
  clip.world[kHips].rotation = glm::angleAxis(glm::radians(-90.0), glm::dvec3(1, 0, 0));
  EXPECT_FALSE(RootHeading(clip, 0).has_value());
}

TEST(MetricsTest, SkateCountsOnlyContactHeight) {
  // Truth: rest pose with the right foot and toe lifted 20 cm (> 0.05 h) off
  // the floor. Prediction: all four foot joints slide 2 cm/frame along X and
  // 1 cm/frame up (vertical motion is not skate).
  const int n = 30;
  CanonicalClip truth = FlatFootedClip(n);
  for (int f = 0; f < n; ++f) {
    P(truth, f, kRightFoot).y += 20.0;
    P(truth, f, kRightToeBase).y += 20.0;
  }
  CanonicalClip pred = truth;
  for (int f = 0; f < n; ++f) {
    for (int j : kSkateJoints) P(pred, f, j) += glm::dvec3(2.0 * f, 1.0 * f, 0.0);
  }
  absl::StatusOr<ClipScores> scores = ScoreClip(pred, truth);
  ASSERT_TRUE(scores.ok()) << scores.status();
  const WindowScores& w = scores->windows[0];
  EXPECT_EQ(w.contact_count, 2 * (n - 1));  // left foot + toe, frames 1..n-1
  ASSERT_TRUE(w.skate.has_value());
  EXPECT_NEAR(*w.skate, 2.0, 1e-12);
}

TEST(MetricsTest, SkateCountsOnlyContactSpeed) {
  // Truth: the left foot moves 1 cm/frame (> 0.005 h) on the floor: not in
  // contact; the other three are. The prediction slides every foot joint.
  const int n = 40;
  CanonicalClip truth = FlatFootedClip(n);
  for (int f = 0; f < n; ++f) P(truth, f, kLeftFoot).z += 1.0 * f;
  CanonicalClip pred = truth;
  for (int f = 0; f < n; ++f) {
    P(pred, f, kLeftFoot).x += 10.0 * f;
    P(pred, f, kLeftToeBase).x += 3.0 * f;
    P(pred, f, kRightFoot).x += 3.0 * f;
    P(pred, f, kRightToeBase).z -= 3.0 * f;
  }
  absl::StatusOr<ClipScores> scores = ScoreClip(pred, truth);
  ASSERT_TRUE(scores.ok()) << scores.status();
  const WindowScores& w = scores->windows[0];
  EXPECT_EQ(w.contact_count, 3 * (n - 1));
  EXPECT_NEAR(*w.skate, 3.0, 1e-12);
}

TEST(MetricsTest, WindowWithoutContactHasNoSkate) {
  // All four truth foot joints move 2 cm/frame: no contact anywhere.
  const int n = 20;
  CanonicalClip truth = StaticClip(n);
  for (int f = 0; f < n; ++f) {
    for (int j : kSkateJoints) P(truth, f, j).x += 2.0 * f;
  }
  absl::StatusOr<ClipScores> scores = ScoreClip(truth, truth);
  ASSERT_TRUE(scores.ok()) << scores.status();
  EXPECT_FALSE(scores->windows[0].skate.has_value());
  EXPECT_EQ(scores->windows[0].contact_count, 0);
  std::vector<WindowScores> windows = scores->windows;
  WindowScores with_skate;
  with_skate.skate = 4.0;
  windows.push_back(with_skate);
  const ScoreSummary summary = Summarize(windows);
  EXPECT_EQ(summary.windows, 2);
  EXPECT_EQ(summary.windows_without_contact, 1);
  EXPECT_EQ(summary.skate.count, 1);
  EXPECT_EQ(summary.skate.mean, 4.0);
}

TEST(MetricsTest, MeanAndStandardError) {
  const MeanSe empty = ComputeMeanSe({});
  EXPECT_EQ(empty.count, 0);
  const MeanSe one = ComputeMeanSe({5.0});
  EXPECT_EQ(one.mean, 5.0);
  EXPECT_EQ(one.se, 0.0);
  const MeanSe m = ComputeMeanSe({1.0, 2.0, 3.0, 4.0});
  EXPECT_EQ(m.count, 4);
  EXPECT_DOUBLE_EQ(m.mean, 2.5);
  // sample std = sqrt(5/3); se = that / 2.
  EXPECT_NEAR(m.se, std::sqrt(5.0 / 3.0) / 2.0, 1e-15);

  std::vector<WindowScores> windows(3);
  const double values[3] = {1.0, 4.0, 7.0};
  for (int i = 0; i < 3; ++i) {
    windows[i].global_mse = values[i];
    windows[i].local_mse = 2.0 * values[i];
    windows[i].norm = 10.0 * values[i];
    windows[i].skate = values[i];
    windows[i].per_joint_global[kHead] = values[i];
  }
  const ScoreSummary s = Summarize(windows);
  EXPECT_EQ(s.windows, 3);
  EXPECT_DOUBLE_EQ(s.global_mse.mean, 4.0);
  EXPECT_NEAR(s.global_mse.se, std::sqrt(3.0), 1e-12);  // std 3, / sqrt(3)
  EXPECT_DOUBLE_EQ(s.local_mse.mean, 8.0);
  EXPECT_DOUBLE_EQ(s.norm.mean, 40.0);
  EXPECT_DOUBLE_EQ(s.skate.mean, 4.0);
  EXPECT_DOUBLE_EQ(s.per_joint_global[kHead].mean, 4.0);
  EXPECT_EQ(s.per_joint_global[kHips].mean, 0.0);
}

TEST(MetricsTest, MismatchedFramesAreInvalid) {
  const absl::StatusOr<ClipScores> scores = ScoreClip(StaticClip(10), StaticClip(11));
  EXPECT_EQ(scores.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ScoreClip(CanonicalClip{}, CanonicalClip{}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(MetricsTest, WalkWithSlidingFeetSkates) {
  const CanonicalClip truth = ClipOf(Procedural("walk", 240));
  CanonicalClip pred = truth;
  // Feet and toes creep 0.5 cm/frame sideways on top of the real motion.
  for (int f = 0; f < 240; ++f) {
    for (int j : kSkateJoints) P(pred, f, j).x += 0.5 * f;
  }
  absl::StatusOr<ClipScores> scores = ScoreClip(pred, truth);
  ASSERT_TRUE(scores.ok()) << scores.status();
  for (const WindowScores& w : scores->windows) {
    ASSERT_TRUE(w.skate.has_value());
    // Planted truth feet barely move, so the prediction's speed is the creep:
    // the contact rule admits truth speeds up to 0.005 h per frame, the walk's
    // planted feet move far less, and 0.05 (10 % of the creep) tells a creep
    // from the truth's own motion.
    EXPECT_NEAR(*w.skate, 0.5, 0.05);
    EXPECT_GT(w.global_mse, 0.0);
  }
}

}  // namespace
}  // namespace retarget

namespace retarget {
namespace {

TEST(MetricsTest, ContactSlideIsTheDriftOverEachContactRun) {
  // Truth: flat feet on the floor, the right foot and toe lifted on frames
  // 10..14, so they have two contact runs (1..9 and 15..29) and the left joints
  // one (1..29). Prediction: every foot joint slides 1 cm/frame along X.
  const int n = 30;
  CanonicalClip truth = FlatFootedClip(n);
  for (int f = 10; f < 15; ++f) {
    P(truth, f, kRightFoot).y += 20.0;
    P(truth, f, kRightToeBase).y += 20.0;
  }
  CanonicalClip pred = truth;
  for (int f = 0; f < n; ++f) {
    for (int j : kSkateJoints) P(pred, f, j).x += 1.0 * f;
  }
  absl::StatusOr<ClipScores> scores = ScoreClip(pred, truth);
  ASSERT_TRUE(scores.ok()) << scores.status();
  const WindowScores& w = scores->windows[0];
  ASSERT_TRUE(w.slide.has_value());
  // Runs: left 2 x (frames 0..29: 29 cm); right 2 x (0..9: 9 cm) and 2 x
  // (frame 15 is a contact again, but its velocity starts at the lifted frame 14,
  // which is 20 cm up: not slow, so the run is 16..29, from 15: 14 cm).
  EXPECT_NEAR(*w.slide, (2 * 29.0 + 2 * 9.0 + 2 * 14.0) / 6.0, 1e-9);
  EXPECT_EQ(w.penetration, 0.0);
}

TEST(MetricsTest, PenetrationIsTheMeanDepthBelowTheTruthsFloor) {
  const int n = 10;
  const CanonicalClip truth = FlatFootedClip(n);
  CanonicalClip pred = truth;
  const double floor = P(truth, 0, kLeftToeBase).y;
  // One joint of four 2 cm below the floor on every frame; one other 1 cm above it.
  for (int f = 0; f < n; ++f) {
    P(pred, f, kLeftToeBase).y = floor - 2.0;
    P(pred, f, kRightToeBase).y = floor + 1.0;
  }
  absl::StatusOr<ClipScores> scores = ScoreClip(pred, truth);
  ASSERT_TRUE(scores.ok()) << scores.status();
  EXPECT_NEAR(scores->windows[0].penetration, 2.0 / 4.0, 1e-12);
  EXPECT_NEAR(Summarize(std::vector<ClipScores>{*scores}).penetration.mean, 0.5, 1e-12);
}

}  // namespace
}  // namespace retarget
