#include <gtest/gtest.h>

#include "model/core/dataset.h"

namespace retarget {
namespace {

std::vector<int> Starts(const std::vector<WindowRange>& ranges, int length) {
  std::vector<int> starts;
  for (const WindowRange& r : ranges) {
    EXPECT_EQ(r.length, length);
    starts.push_back(r.start);
  }
  return starts;
}

TEST(DatasetWindowsTest, TrainingWindowsStrideAndTail) {
  EXPECT_EQ(Starts(TrainingWindowRanges(150, 60, 30), 60), (std::vector<int>{0, 30, 60, 90}));
  EXPECT_EQ(Starts(TrainingWindowRanges(160, 60, 30), 60), (std::vector<int>{0, 30, 60, 90, 100}));
  EXPECT_EQ(Starts(TrainingWindowRanges(60, 60, 30), 60), (std::vector<int>{0}));
  EXPECT_EQ(Starts(TrainingWindowRanges(61, 60, 30), 60), (std::vector<int>{0, 1}));
  EXPECT_TRUE(TrainingWindowRanges(59, 60, 30).empty());  // too short: skipped
  EXPECT_TRUE(TrainingWindowRanges(100, 60, 0).empty());
}

TEST(DatasetWindowsTest, TestWindowsFollowTheScoringRule) {
  EXPECT_EQ(Starts(TestWindowRanges(360, 120), 120), (std::vector<int>{0, 120, 240}));
  EXPECT_EQ(Starts(TestWindowRanges(300, 120), 120), (std::vector<int>{0, 120, 180}));
  EXPECT_EQ(Starts(TestWindowRanges(121, 120), 120), (std::vector<int>{0, 1}));
  EXPECT_EQ(Starts(TestWindowRanges(120, 120), 120), (std::vector<int>{0}));
  const auto short_clip = TestWindowRanges(50, 120);  // one window of the whole clip
  ASSERT_EQ(short_clip.size(), 1u);
  EXPECT_EQ(short_clip[0].start, 0);
  EXPECT_EQ(short_clip[0].length, 50);
  EXPECT_TRUE(TestWindowRanges(0, 120).empty());
}

TEST(DatasetWindowsTest, DatasetWindowsCoverEveryClip) {
  Dataset dataset;
  dataset.clips.resize(3);
  dataset.clips[0].frame_count = 150;
  dataset.clips[1].frame_count = 40;
  dataset.clips[2].frame_count = 300;
  const auto train = TrainingWindows(dataset);  // 60 / 30
  EXPECT_EQ(train.size(), 4u + 0u + 9u);
  const auto test = TestWindows(dataset);  // 120
  ASSERT_EQ(test.size(), 2u + 1u + 3u);
  EXPECT_EQ(test[2].clip, 1);
  EXPECT_EQ(test[2].range.length, 40);
}

}  // namespace
}  // namespace retarget
