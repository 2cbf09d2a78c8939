#include "model/core/normalization.h"

#include <cmath>
#include <fstream>

#include <gtest/gtest.h>

#include "tests/test_data.h"

namespace retarget {
namespace {

// Tolerances: the statistics are accumulated in double over a few hundred
// values of at most ~300, so they are off by ~1e-13 of their magnitude;
// 1e-12 holds them. Normalising and denormalising float32 features rounds
// twice to float (x / std and back, values up to ~300: ulp 3e-5), so a round
// trip is off by a few ulps: 1e-4. Re-measured statistics of normalised
// float32 data are off by about their float rounding (~1e-7 relative, summed
// in double): 1e-6. The floored std is compared with a floor computed here
// from the other stds, which leaves out the floored entry's own pre-floor std
// (~6e-5: its square, ~4e-9, is lost against the others' sum of squares),
// measured 2e-13 relative here; 1e-9 relative holds that on any CPU.

// A clip whose frame f has x[i] = base + i + f (pose) and v = f * (1, 2, 3, 4).
ClipFeatures MakeClip(int frames, float base, float s_value) {
  ClipFeatures clip;
  clip.frame_count = frames;
  for (int f = 0; f < frames; ++f) {
    for (int i = 0; i < kPoseFeatureSize; ++i) clip.x.push_back(base + i + f);
    for (int i = 0; i < kVelocityFeatureSize; ++i) clip.x.push_back(f * (i + 1.0f));
  }
  clip.s.assign(kPoseFeatureSize, s_value);
  clip.s[0] = 0.0f;  // with p[0] constant below, this makes component 0 degenerate
  return clip;
}

TEST(NormalizationTest, PoseStatsPoolPAndSkeletonVelocitySeparate) {
  std::vector<ClipFeatures> clips = {MakeClip(4, 10.0f, 2.0f), MakeClip(2, 20.0f, 6.0f)};
  // Make component 0 constant 0 everywhere (p and s): std 0 -> 1.
  for (auto& c : clips) {
    for (int f = 0; f < c.frame_count; ++f) c.x[f * kFrameFeatureSize] = 0.0f;
  }
  auto n = ComputeNormalization(clips);
  ASSERT_TRUE(n.ok()) << n.status();
  EXPECT_DOUBLE_EQ(n->pose_mean[0], 0.0);
  EXPECT_DOUBLE_EQ(n->pose_std[0], 1.0);

  // Reference for component i > 0: the p values of all frames plus each clip's
  // s once (as NKN's preprocessing: the rest pose is one sample per clip).
  for (int i : {1, 5, kPoseFeatureSize - 1}) {
    std::vector<double> values;
    for (const auto& c : clips) {
      for (int f = 0; f < c.frame_count; ++f) values.push_back(c.x[f * kFrameFeatureSize + i]);
      values.push_back(c.s[i]);
    }
    double mean = 0.0, var = 0.0;
    for (double v : values) mean += v;
    mean /= values.size();
    for (double v : values) var += (v - mean) * (v - mean);
    var /= values.size();
    EXPECT_NEAR(n->pose_mean[i], mean, 1e-12) << i;
    EXPECT_NEAR(n->pose_std[i], std::sqrt(var), 1e-12) << i;
  }
  // Velocity: frames 0..3 and 0..1 of f * (k + 1).
  const double frames[] = {0, 1, 2, 3, 0, 1};
  for (int k = 0; k < kVelocityFeatureSize; ++k) {
    double mean = 0.0, var = 0.0;
    for (double f : frames) mean += f * (k + 1);
    mean /= 6.0;
    for (double f : frames) var += (f * (k + 1) - mean) * (f * (k + 1) - mean);
    var /= 6.0;
    EXPECT_NEAR(n->velocity_mean[k], mean, 1e-12);
    EXPECT_NEAR(n->velocity_std[k], std::sqrt(var), 1e-12);
  }
}

TEST(NormalizationTest, NormalizeDenormalizeRoundTrip) {
  const std::vector<ClipFeatures> clips = {MakeClip(5, 1.0f, 3.0f), MakeClip(7, -4.0f, 1.0f)};
  auto n = ComputeNormalization(clips);
  ASSERT_TRUE(n.ok());
  std::vector<float> x = clips[0].x;
  ASSERT_TRUE(n->NormalizeFrames(&x).ok());
  EXPECT_NE(x, clips[0].x);
  ASSERT_TRUE(n->DenormalizeFrames(&x).ok());
  for (size_t i = 0; i < x.size(); ++i) EXPECT_NEAR(x[i], clips[0].x[i], 1e-4) << i;
  std::vector<float> s = clips[1].s;
  ASSERT_TRUE(n->NormalizeSkeleton(&s).ok());
  ASSERT_TRUE(n->DenormalizeSkeleton(&s).ok());
  for (size_t i = 0; i < s.size(); ++i) EXPECT_NEAR(s[i], clips[1].s[i], 1e-4) << i;

  // Normalised velocities of the pooled data have mean 0, std 1.
  NormalizationAccumulator check;
  for (const auto& c : clips) {
    std::vector<float> nx = c.x;
    n->NormalizeFrames(nx.data(), c.frame_count);
    check.AddFrames(nx.data(), c.frame_count);
  }
  auto after = check.Finish();
  ASSERT_TRUE(after.ok());
  for (int k = 0; k < kVelocityFeatureSize; ++k) {
    EXPECT_NEAR(after->velocity_mean[k], 0.0, 1e-6);
    EXPECT_NEAR(after->velocity_std[k], 1.0, 1e-6);
  }

  std::vector<float> bad(kFrameFeatureSize + 1);
  EXPECT_EQ(n->NormalizeFrames(&bad).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(n->NormalizeSkeleton(&bad).code(), absl::StatusCode::kInvalidArgument);
}

TEST(NormalizationTest, EmptyDatasetIsAnError) {
  EXPECT_EQ(ComputeNormalization({}).status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(NormalizationTest, SaveLoadRoundTripIsExact) {
  auto n = ComputeNormalization({MakeClip(9, 0.3f, 1.7f)});
  ASSERT_TRUE(n.ok());
  const std::string path = testing::MakeTempDir() + "/norm.json";
  ASSERT_TRUE(SaveNormalization(*n, path).ok());
  auto loaded = LoadNormalization(path);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->pose_mean, n->pose_mean);
  EXPECT_EQ(loaded->pose_std, n->pose_std);
  EXPECT_EQ(loaded->velocity_mean, n->velocity_mean);
  EXPECT_EQ(loaded->velocity_std, n->velocity_std);
  // The text names its fields and version.
  const std::string text = NormalizationToJson(*n);
  for (const char* field : {"\"version\"", "\"pose_mean\"", "\"velocity_std\"", "\"Hips\""}) {
    EXPECT_NE(text.find(field), std::string::npos) << field;
  }
}

void ExpectLoadError(const std::string& text, const std::string& needle) {
  const std::string path = testing::MakeTempDir() + "/bad_norm.json";
  {
    std::ofstream out(path);
    out << text;
  }
  auto loaded = LoadNormalization(path);
  ASSERT_FALSE(loaded.ok()) << needle;
  EXPECT_EQ(loaded.status().code(), absl::StatusCode::kInvalidArgument);
  const std::string message(loaded.status().message());
  EXPECT_NE(message.find(path), std::string::npos) << message;
  EXPECT_NE(message.find(needle), std::string::npos) << message;
}

TEST(NormalizationTest, LoadErrorsNameFileAndField) {
  auto n = ComputeNormalization({MakeClip(3, 0.0f, 1.0f)});
  ASSERT_TRUE(n.ok());
  const std::string good = NormalizationToJson(*n);
  auto edit = [&](const std::string& from, const std::string& to) {
    std::string text = good;
    const size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return text.replace(at, from.size(), to);
  };
  ExpectLoadError(edit("\"pose_std\"", "\"pose_sd\""), "missing field 'pose_std'");
  ExpectLoadError(edit("\"velocity_mean\": [", "\"velocity_mean\": [1.5,"),
                  "field 'velocity_mean' has 5 values, expected 4");
  ExpectLoadError(edit("\"velocity_std\": [", "\"velocity_std\": [null,"),
                  "field 'velocity_std'[0] is not a finite number");
  ExpectLoadError(edit("\"version\": 1", "\"version\": 7"), "field 'version'");
  ExpectLoadError("{ not json", "not valid JSON");

  Normalization zero_std = *n;
  zero_std.pose_std[3] = 0.0;
  ExpectLoadError(NormalizationToJson(zero_std), "field 'pose_std'[3]");
  Normalization inf_mean = *n;
  inf_mean.pose_mean[2] = INFINITY;
  ExpectLoadError(NormalizationToJson(inf_mean), "field 'pose_mean'[2]");

  auto missing = LoadNormalization("/nonexistent/dir/norm.json");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("/nonexistent/dir/norm.json"), std::string::npos);
}

// A std that is tiny next to its group's is floored at 10 % of the group's RMS
// (pose; velocity x, y, z), the yaw rate's at 0.01 rad/frame; a constant
// component still gets 1.
TEST(NormalizationTest, TinyStdsAreFloored) {
  std::vector<ClipFeatures> clips = {MakeClip(4, 10.0f, 2.0f), MakeClip(2, 20.0f, 6.0f)};
  for (auto& c : clips) {
    for (int f = 0; f < c.frame_count; ++f) {
      c.x[f * kFrameFeatureSize] = 0.0f;                            // constant: std 1
      c.x[f * kFrameFeatureSize + 4] = 5.0f + 1e-4f * f;            // tiny sway
      c.x[f * kFrameFeatureSize + kPoseFeatureSize + 3] = 1e-5f * f;  // a near-straight walk
    }
    c.s[4] = 5.0f;
  }
  auto n = ComputeNormalization(clips);
  ASSERT_TRUE(n.ok()) << n.status();
  EXPECT_DOUBLE_EQ(n->pose_std[0], 1.0);
  double sum = 0.0;
  int count = 0;
  for (double sd : n->pose_std) {
    if (sd != 1.0) sum += sd * sd, ++count;
  }
  // The floor comes from the stds before flooring, where entry 4's (~6e-5) adds
  // nothing measurable to the RMS.
  const double others = sum - n->pose_std[4] * n->pose_std[4];
  const double floor = 0.1 * std::sqrt(others / count);
  EXPECT_NEAR(n->pose_std[4], floor, 1e-9 * floor);
  EXPECT_DOUBLE_EQ(n->velocity_std[3], 0.01);
}

}  // namespace
}  // namespace retarget
