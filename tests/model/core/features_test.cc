#include "model/core/features.h"

#include <cmath>
#include <cstring>

#include <gtest/gtest.h>

namespace retarget {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Tolerances: x_t is float32, computed in double and rounded once, so a
// feature is off by half an ulp of its magnitude plus what the double path adds
// (a few eps): positions of ~100 cm (ulp 7.6e-6) are held to 1e-4, velocities
// of ~2 cm/frame (ulp 2.4e-7) to 1e-5 and yaw rates of ~0.1 rad/frame (ulp
// 7.5e-9) to 1e-6 / 1e-7, each a few to a few tens of ulps. The facing and
// the root are double: 1e-12 for one frame's angle, 1e-9 after 300 frames of
// accumulation (300 additions of a few eps each), and for the circle walk's
// lag after 1,200 frames (the filter's steady state, reached to e^-200 by then;
// 1,200 steps of ~13 rad carry ~1e-11 of rounding: it matched to the last bit).

// A Mixamo-like rest pose (Y up, facing +Z, left at +X): offsets from parents.
std::array<glm::dvec3, kCanonicalJointCount> RestOffsets() {
  return {{
      {0, 100, 0},                                                      // Hips (from the origin)
      {0, 10, 0},  {0, 12, 0},  {0, 13, 0},   {0, 15, 2},  {0, 10, 1},  // spine..head
      {9, -6, 0},  {0, -42, 0}, {0, -40, -2}, {0, -8, 12},              // left leg
      {-9, -6, 0}, {0, -42, 0}, {0, -40, -2}, {0, -8, 12},              // right leg
      {6, 10, 0},  {12, 0, 0},  {26, 0, 0},   {24, 0, 0},               // left arm
      {-6, 10, 0}, {-12, 0, 0}, {-26, 0, 0},  {-24, 0, 0},              // right arm
  }};
}

std::array<glm::dvec3, kCanonicalJointCount> RestPositions() {
  const auto offsets = RestOffsets();
  std::array<glm::dvec3, kCanonicalJointCount> world;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const int parent = kCanonicalParents[c];
    world[c] = (parent < 0 ? glm::dvec3(0.0) : world[parent]) + offsets[c];
  }
  return world;
}

std::array<Transform, kCanonicalJointCount> RestTransforms() {
  std::array<Transform, kCanonicalJointCount> rest;
  const auto world = RestPositions();
  for (int c = 0; c < kCanonicalJointCount; ++c) rest[c].translation = world[c];
  return rest;
}

// One frame: the rest body (with a small arm swing) turned to `heading` about
// +Y, its hips placed at `root`.
void PlaceBody(const glm::dvec3& root, double heading, double swing, Transform* out) {
  auto local = RestPositions();
  for (auto& p : local) p -= local[kHips];
  local[kLeftHand].z += swing;
  local[kRightHand].z -= swing;
  local[kLeftFoot].z -= 0.5 * swing;
  local[kRightFoot].z += 0.5 * swing;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    out[c].translation = root + RotateAboutY(heading, local[c]);
  }
}

// A circle walk: radius 300, 1/600 turn per frame, facing along the path,
// bobbing hips and swinging arms.
std::vector<Transform> CircleWalk(int frames) {
  std::vector<Transform> world(static_cast<size_t>(frames) * kCanonicalJointCount);
  for (int f = 0; f < frames; ++f) {
    const double phi = 2.0 * kPi * f / 600.0;
    const glm::dvec3 root(300.0 * std::cos(phi), 100.0 + 2.0 * std::sin(0.3 * f),
                          300.0 * std::sin(phi));
    const double heading = std::atan2(-std::sin(phi), std::cos(phi));
    PlaceBody(root, heading, 10.0 * std::sin(0.2 * f), &world[f * kCanonicalJointCount]);
  }
  return world;
}

TEST(FeaturesTest, RestPoseAtOriginGivesRestPositionsAndZeroVelocity) {
  std::array<Transform, kCanonicalJointCount> frame = RestTransforms();
  FeatureExtractor extractor;
  for (int f = 0; f < 3; ++f) {
    auto out = extractor.Push(frame.data());
    ASSERT_TRUE(out.ok()) << out.status();
    EXPECT_NEAR(out->facing, 0.0, 1e-12);
    const auto rest = RestPositions();
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      EXPECT_FLOAT_EQ(out->x[3 * c + 0], rest[c].x);
      EXPECT_FLOAT_EQ(out->x[3 * c + 1], rest[c].y);
      EXPECT_FLOAT_EQ(out->x[3 * c + 2], rest[c].z);
    }
    for (int i = 0; i < kVelocityFeatureSize; ++i) EXPECT_EQ(out->x[kPoseFeatureSize + i], 0.0f);
  }
  EXPECT_EQ(extractor.frames_seen(), 3);
}

TEST(FeaturesTest, SkeletonVectorIsParentOffsetsWithRootHeight) {
  const auto s = SkeletonVector(RestTransforms());
  ASSERT_EQ(s.size(), static_cast<size_t>(kPoseFeatureSize));
  const auto offsets = RestOffsets();
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    EXPECT_FLOAT_EQ(s[3 * c + 0], offsets[c].x) << c;
    EXPECT_FLOAT_EQ(s[3 * c + 1], offsets[c].y) << c;
    EXPECT_FLOAT_EQ(s[3 * c + 2], offsets[c].z) << c;
  }
  // The root's horizontal rest position is dropped.
  auto moved = RestTransforms();
  for (auto& t : moved) t.translation += glm::dvec3(5, 0, -7);
  EXPECT_EQ(SkeletonVector(moved), s);
}

TEST(FeaturesTest, PoseIsInvariantToHeadingAndHorizontalPlacement) {
  std::array<Transform, kCanonicalJointCount> a, b;
  PlaceBody({0, 100, 0}, 0.0, 3.0, a.data());
  PlaceBody({250, 100, -80}, 0.5 * kPi, 3.0, b.data());
  FeatureExtractor ea, eb;
  auto fa = ea.Push(a.data());
  auto fb = eb.Push(b.data());
  ASSERT_TRUE(fa.ok() && fb.ok());
  EXPECT_NEAR(fb->facing, 0.5 * kPi, 1e-12);
  for (int i = 0; i < kPoseFeatureSize; ++i) EXPECT_NEAR(fa->x[i], fb->x[i], 1e-4) << i;
}

TEST(FeaturesTest, StraightWalkHasForwardVelocityInFacingFrame) {
  // Walking along +X while facing +X: 2 cm/frame forward, i.e. +Z in the facing frame.
  FeatureExtractor extractor;
  std::array<Transform, kCanonicalJointCount> frame;
  for (int f = 0; f < 10; ++f) {
    PlaceBody({2.0 * f, 100, 0}, 0.5 * kPi, 0.0, frame.data());
    auto out = extractor.Push(frame.data());
    ASSERT_TRUE(out.ok());
    if (f == 0) continue;
    EXPECT_NEAR(out->x[kPoseFeatureSize + 0], 0.0, 1e-5);
    EXPECT_NEAR(out->x[kPoseFeatureSize + 1], 0.0, 1e-5);
    EXPECT_NEAR(out->x[kPoseFeatureSize + 2], 2.0, 1e-5);
    EXPECT_NEAR(out->x[kPoseFeatureSize + 3], 0.0, 1e-7);
  }
}

TEST(FeaturesTest, WholeClipEqualsStreamingBitForBit) {
  const auto world = CircleWalk(500);
  auto clip = ExtractClipFeatures(world, RestTransforms());
  ASSERT_TRUE(clip.ok()) << clip.status();
  ASSERT_EQ(clip->frame_count, 500);
  ASSERT_EQ(clip->x.size(), 500u * kFrameFeatureSize);
  FeatureExtractor extractor;
  for (int f = 0; f < 500; ++f) {
    auto out = extractor.Push(&world[f * kCanonicalJointCount]);
    ASSERT_TRUE(out.ok());
    ASSERT_EQ(std::memcmp(out->x.data(), &clip->x[f * kFrameFeatureSize],
                          sizeof(float) * kFrameFeatureSize),
              0)
        << "frame " << f;
    ASSERT_EQ(out->facing, clip->facing[f]);
  }
  // Reset makes the extractor start over identically.
  extractor.Reset();
  auto first = extractor.Push(&world[0]);
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(std::memcmp(first->x.data(), clip->x.data(), sizeof(float) * kFrameFeatureSize), 0);
}

TEST(FeaturesTest, AppendingFutureFramesNeverChangesEarlierFeatures) {
  const auto world = CircleWalk(400);
  auto full = ExtractClipFeatures(world, RestTransforms());
  ASSERT_TRUE(full.ok());
  for (int n : {1, 2, 37, 200}) {
    std::vector<Transform> prefix(world.begin(), world.begin() + n * kCanonicalJointCount);
    // Replace the future with something very different: it must not matter.
    auto head = ExtractClipFeatures(prefix, RestTransforms());
    ASSERT_TRUE(head.ok());
    ASSERT_EQ(head->x.size(), static_cast<size_t>(n) * kFrameFeatureSize);
    EXPECT_EQ(std::memcmp(head->x.data(), full->x.data(), head->x.size() * sizeof(float)), 0) << n;
  }
}

TEST(FeaturesTest, FacingUnwrapsOverManyTurns) {
  // Spinning in place, 0.1 rad/frame for 300 frames (~4.8 turns).
  FeatureOptions options;
  options.facing_time_constant_s = 0.0;
  FeatureExtractor extractor(options);
  std::array<Transform, kCanonicalJointCount> frame;
  double last = 0.0;
  for (int f = 0; f < 300; ++f) {
    PlaceBody({0, 100, 0}, 0.1 * f, 0.0, frame.data());
    auto out = extractor.Push(frame.data());
    ASSERT_TRUE(out.ok());
    if (f > 0) {
      EXPECT_NEAR(out->x[kPoseFeatureSize + 3], 0.1, 1e-6) << f;
      EXPECT_GT(out->facing, last);
    }
    last = out->facing;
  }
  EXPECT_NEAR(last, 29.9, 1e-9);
}

TEST(FeaturesTest, SmoothingIsCausalExponential) {
  // A sudden 90 degree turn at frame 10: smoothed facing approaches it gradually.
  FeatureOptions options;
  options.fps = 60.0;
  options.facing_time_constant_s = 0.1;  // 6 frames
  FeatureExtractor extractor(options);
  const double alpha = 1.0 - std::exp(-1.0 / 6.0);
  std::array<Transform, kCanonicalJointCount> frame;
  double expected = 0.0;
  for (int f = 0; f < 40; ++f) {
    const double target = f < 10 ? 0.0 : 0.5 * kPi;
    PlaceBody({0, 100, 0}, target, 0.0, frame.data());
    auto out = extractor.Push(frame.data());
    ASSERT_TRUE(out.ok());
    if (f > 0) expected += alpha * (target - expected);
    EXPECT_NEAR(out->facing, expected, 1e-12) << f;
  }
  EXPECT_GT(expected, 0.5 * kPi * 0.98);
}

TEST(FeaturesTest, RootIntegratorInvertsExtractorOnCircleWalk) {
  const int frames = 1200;  // two laps
  const auto world = CircleWalk(frames);
  auto clip = ExtractClipFeatures(world, RestTransforms());
  ASSERT_TRUE(clip.ok());
  // Sanity: the facing turns by -2 pi per lap; in steady state the causal filter
  // lags the true heading by omega (1 - a) / a.
  const double omega = -2.0 * kPi / 600.0;
  const double alpha = 1.0 - std::exp(-1.0 / 6.0);
  EXPECT_NEAR(clip->facing[frames - 1] - clip->facing[0],
              omega * (frames - 1) - omega * (1.0 - alpha) / alpha, 1e-9);
  RootIntegrator integrator({clip->root[0], clip->facing[0]});
  double max_root_error = 0.0, max_joint_error = 0.0;
  std::array<glm::dvec3, kCanonicalJointCount> joints;
  for (int f = 0; f < frames; ++f) {
    const float* x = &clip->x[f * kFrameFeatureSize];
    const RootPose pose = integrator.Push(x + kPoseFeatureSize);
    max_root_error = std::max(max_root_error, glm::length(pose.position - clip->root[f]));
    RootIntegrator::PoseToWorld(pose, x, &joints);
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      max_joint_error =
          std::max(max_joint_error,
                   glm::length(joints[c] - world[f * kCanonicalJointCount + c].translation));
    }
  }
  EXPECT_LT(max_root_error, 1e-3);  // cm, after 1200 frames of float velocities
  EXPECT_LT(max_joint_error, 1e-3);
  // Reset returns to the start pose.
  integrator.Reset();
  EXPECT_EQ(integrator.pose().position, clip->root[0]);
}

TEST(FeaturesTest, RejectsNonFiniteAndBadSizes) {
  std::array<Transform, kCanonicalJointCount> frame = RestTransforms();
  frame[kLeftHand].translation.y = std::nan("");
  FeatureExtractor extractor;
  auto out = extractor.Push(frame.data());
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(out.status().message().find("LeftHand"), std::string::npos);
  EXPECT_EQ(extractor.frames_seen(), 0);
  EXPECT_FALSE(extractor.Push(nullptr).ok());

  std::vector<Transform> bad(kCanonicalJointCount + 1);
  EXPECT_EQ(ExtractClipFeatures(bad, RestTransforms()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace retarget
