#include "model/core/resample.h"

#include <cmath>

#include <gtest/gtest.h>
#include <glm/gtc/quaternion.hpp>

namespace retarget {
namespace {

// Tolerances (double precision, eps = 2.2e-16): interpolated values of size
// <= ~2 are a handful of operations, a few eps: 1e-12; the angle of a slerped
// rotation is read back through acos of w = cos(angle / 2), conditioned by
// 1 / sin(angle / 2) (40 at 0.05 rad): ~1e-14, so 1e-12 too (it was 1e-9).

// Two joints; frame f: root x = f, joint 1 rotated f * 0.1 rad about Y.
Motion Ramp(int frames, double fps) {
  Motion m;
  m.fps = fps;
  m.joint_count = 2;
  for (int f = 0; f < frames; ++f) {
    m.translations.push_back({f, 100, 0});
    m.translations.push_back({0, 10, 0});
    m.rotations.push_back(glm::dquat(1, 0, 0, 0));
    m.rotations.push_back(glm::angleAxis(0.1 * f, glm::dvec3(0, 1, 0)));
  }
  return m;
}

TEST(ResampleTest, SixtyToThirtyHalvesAndCopiesEvenFrames) {
  for (int n : {1, 2, 120, 121, 7}) {
    const Motion m = Ramp(n, 60);
    auto r = ResampleMotion(m, 30);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->fps, 30);
    EXPECT_EQ(r->frame_count(), (n - 1) / 2 + 1) << n;
    for (int k = 0; k < r->frame_count(); ++k) {
      for (int j = 0; j < 2; ++j) {
        EXPECT_EQ(r->translation(k, j), m.translation(2 * k, j));
        EXPECT_EQ(r->rotation(k, j), m.rotation(2 * k, j));
      }
    }
  }
}

TEST(ResampleTest, RoundedBvhFrameTimeStillDecimatesExactly) {
  const Motion m = Ramp(217, 1.0 / 0.016667);  // 59.9988 fps as Mixamo files say
  auto r = ResampleMotion(m, 30);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->frame_count(), 109);
  for (int k = 0; k < r->frame_count(); ++k) {
    EXPECT_EQ(r->translation(k, 0), m.translation(2 * k, 0)) << k;
  }
}

TEST(ResampleTest, UpsamplingInterpolates) {
  Motion m = Ramp(3, 30);
  // Frame 2 stores the same rotation with flipped sign: slerp must take the short arc.
  m.rotation(2, 1) = -m.rotation(2, 1);
  auto r = ResampleMotion(m, 60);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->frame_count(), 5);
  EXPECT_NEAR(r->translation(1, 0).x, 0.5, 1e-12);
  EXPECT_NEAR(r->translation(3, 0).x, 1.5, 1e-12);
  const glm::dquat expected = glm::angleAxis(0.15, glm::dvec3(0, 1, 0));
  EXPECT_NEAR(std::abs(glm::dot(r->rotation(3, 1), expected)), 1.0, 1e-12);
  EXPECT_NEAR(glm::angle(r->rotation(1, 1)), 0.05, 1e-12);
}

TEST(ResampleTest, SameRateIsIdentityAndBadRatesFail) {
  const Motion m = Ramp(10, 60);
  auto r = ResampleMotion(m, 60);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->translations, m.translations);
  EXPECT_EQ(r->rotations, m.rotations);
  EXPECT_FALSE(ResampleMotion(m, 0).ok());
  EXPECT_FALSE(ResampleMotion(m, NAN).ok());
  Motion bad = m;
  bad.fps = 0;
  EXPECT_FALSE(ResampleMotion(bad, 30).ok());
}

}  // namespace
}  // namespace retarget
