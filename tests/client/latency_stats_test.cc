// Tests of client/latency_stats.cc: nearest-rank percentiles.
#include "client/latency_stats.h"

#include <gtest/gtest.h>

namespace retarget {
namespace {

TEST(ClientLatencyStats, EmptyIsZero) {
  LatencyStats stats;
  EXPECT_EQ(stats.count(), 0);
  EXPECT_EQ(stats.Percentile(50), 0.0);
  EXPECT_EQ(stats.Mean(), 0.0);
  EXPECT_EQ(stats.Max(), 0.0);
}

TEST(ClientLatencyStats, NearestRank) {
  LatencyStats stats;
  for (double v : {4.0, 1.0, 3.0, 2.0}) stats.Add(v);
  EXPECT_EQ(stats.Percentile(50), 2.0);  // rank ceil(2) = 2
  EXPECT_EQ(stats.Percentile(51), 3.0);  // rank ceil(2.04) = 3
  EXPECT_EQ(stats.Percentile(75), 3.0);
  EXPECT_EQ(stats.Percentile(100), 4.0);
  EXPECT_EQ(stats.Percentile(0), 1.0);
  EXPECT_EQ(stats.Percentile(-5), 1.0);
  EXPECT_EQ(stats.Percentile(250), 4.0);
  EXPECT_EQ(stats.Mean(), 2.5);
  EXPECT_EQ(stats.Max(), 4.0);
}

TEST(ClientLatencyStats, HundredSamples) {
  LatencyStats stats;
  for (int i = 100; i >= 1; --i) stats.Add(i);
  EXPECT_EQ(stats.Percentile(50), 50.0);
  EXPECT_EQ(stats.Percentile(95), 95.0);
  EXPECT_EQ(stats.Percentile(99), 99.0);
  EXPECT_EQ(stats.Percentile(99.5), 100.0);
}

TEST(ClientLatencyStats, TwentySamplesP95IsNineteenth) {
  LatencyStats stats;
  for (int i = 1; i <= 20; ++i) stats.Add(i);
  EXPECT_EQ(stats.Percentile(95), 19.0);  // 0.95 * 20 = 19 exactly, not rounded up
}

TEST(ClientLatencyStats, SingleSample) {
  LatencyStats stats;
  stats.Add(7.5);
  EXPECT_EQ(stats.Percentile(1), 7.5);
  EXPECT_EQ(stats.Percentile(99), 7.5);
}

TEST(ClientLatencyStats, MergeAndAddAfterQuery) {
  LatencyStats a, b;
  a.Add(1);
  a.Add(3);
  EXPECT_EQ(a.Percentile(100), 3.0);
  b.Add(2);
  b.Add(10);
  a.Merge(b);
  EXPECT_EQ(a.count(), 4);
  EXPECT_EQ(a.Percentile(100), 10.0);
  EXPECT_EQ(a.Percentile(50), 2.0);
  a.Add(0);
  EXPECT_EQ(a.Percentile(0), 0.0);
}

}  // namespace
}  // namespace retarget
