#include "server/proc_stat.h"

#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;

TEST(ProcStatTest, FieldsCountFromTheNamesLastParenthesis) {
  // A thread may name itself with spaces and parentheses.
  absl::StatusOr<ProcStat> stat =
      ProcStat::Parse("123 (a b) (c)) S 1 2 3 4 5 6 7 8 9 10 42 7\n", "fixture");
  ASSERT_TRUE(stat.ok()) << stat.status();
  EXPECT_EQ(*stat->Field(3), "S");
  EXPECT_EQ(*stat->Number(4), 1);
  EXPECT_EQ(*stat->Number(14), 42);  // utime
  EXPECT_EQ(*stat->Number(15), 7);   // stime; the newline is no part of it
}

TEST(ProcStatTest, ShortOrMalformedLinesNameThePathAndTheField) {
  EXPECT_THAT(ProcStat::Parse("123 no name", "/proc/123/stat").status().message(),
              HasSubstr("/proc/123/stat: no name field"));
  absl::StatusOr<ProcStat> stat = ProcStat::Parse("123 (x) S 1 two", "/proc/123/stat");
  ASSERT_TRUE(stat.ok());
  EXPECT_EQ(stat->Field(41).status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(stat->Field(41).status().message(), HasSubstr("/proc/123/stat: no field 41"));
  EXPECT_THAT(stat->Number(5).status().message(), HasSubstr("field 5 is 'two', not a number"));
  EXPECT_EQ(stat->Field(2).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ProcStat::Read("/proc/nonexistent/stat").status().code(), absl::StatusCode::kNotFound);
}

TEST(ProcStatTest, ReadsThisProcess) {
  absl::StatusOr<ProcStat> stat = ProcStat::Read(absl::StrCat("/proc/", getpid(), "/stat"));
  ASSERT_TRUE(stat.ok()) << stat.status();
  EXPECT_EQ(*stat->Field(3), "R");  // reading its own stat, it is running
  EXPECT_GE(*stat->Number(14), 0);
  EXPECT_TRUE(stat->Number(41).ok());  // the policy field exists
}

}  // namespace
}  // namespace retarget
