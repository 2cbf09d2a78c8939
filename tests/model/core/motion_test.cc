#include "model/core/motion.h"

#include <gtest/gtest.h>

namespace retarget {
namespace {

// A 3-frame motion of 2 joints whose values say their frame and joint.
Motion Numbered(bool with_scales) {
  Motion motion;
  motion.joint_count = 2;
  for (int f = 0; f < 3; ++f) {
    for (int j = 0; j < 2; ++j) {
      motion.translations.push_back(glm::dvec3(f, j, 0.0));
      motion.rotations.push_back(glm::dquat(1.0, 0.0, 0.1 * f, 0.01 * j));
      if (with_scales) motion.scales.push_back(glm::dvec3(1.0 + f, 1.0, 1.0 + j));
    }
  }
  return motion;
}

TEST(MotionTest, RepeatFrameAppendsCopiesOfOneFrame) {
  for (const bool with_scales : {false, true}) {
    Motion motion = Numbered(with_scales);
    RepeatFrame(&motion, 1, 2);
    ASSERT_EQ(motion.frame_count(), 5);
    EXPECT_EQ(motion.scales.size(), with_scales ? 10u : 0u);
    for (int f = 3; f < 5; ++f) {
      for (int j = 0; j < 2; ++j) {
        EXPECT_EQ(motion.translation(f, j), motion.translation(1, j));
        EXPECT_EQ(motion.rotation(f, j), motion.rotation(1, j));
        if (with_scales) EXPECT_EQ(motion.scales[f * 2 + j], motion.scales[1 * 2 + j]);
      }
    }
    // The frames before are untouched; zero copies change nothing.
    EXPECT_EQ(motion.translation(2, 1), glm::dvec3(2, 1, 0));
    RepeatFrame(&motion, 4, 0);
    EXPECT_EQ(motion.frame_count(), 5);
  }
}

TEST(MotionTest, TruncateFramesKeepsTheFirstFrames) {
  Motion motion = Numbered(true);
  TruncateFrames(&motion, 2);
  ASSERT_EQ(motion.frame_count(), 2);
  EXPECT_EQ(motion.scales.size(), 4u);
  EXPECT_EQ(motion.translation(1, 1), glm::dvec3(1, 1, 0));
  TruncateFrames(&motion, 5);  // no more than it has: no-op
  EXPECT_EQ(motion.frame_count(), 2);
}

}  // namespace
}  // namespace retarget
