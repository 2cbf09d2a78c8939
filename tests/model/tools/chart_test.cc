#include "model/tools/chart.h"

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "tests/test_data.h"

#ifdef RETARGET_HAVE_PREVIEW
#include <cairo.h>
#endif

namespace retarget {
namespace {

using ::testing::DoubleNear;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

#ifdef RETARGET_HAVE_PREVIEW

TEST(ChartTest, DrawsTheSpecIntoAPngOfTheReportedSize) {
  absl::StatusOr<ChartSpec> spec = ParseChartSpec(R"({"title": "on / off", "series": ["skate", "local"],
      "groups": [{"label": "A -> B", "values": [0.5, 1.2]}, {"label": "C -> D", "values": [0.4, 1.0]}],
      "reference": 1.0})");
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->groups.size(), 2u);
  EXPECT_TRUE(spec->has_reference);
  const std::string dir = testing::MakeTempDir();
  absl::StatusOr<ChartReport> report = RenderChart(*spec, dir + "/chart.png");
  ASSERT_TRUE(report.ok()) << report.status();
  cairo_surface_t* png = cairo_image_surface_create_from_png((dir + "/chart.png").c_str());
  ASSERT_EQ(cairo_surface_status(png), CAIRO_STATUS_SUCCESS);
  EXPECT_EQ(cairo_image_surface_get_width(png), report->width);
  EXPECT_EQ(cairo_image_surface_get_height(png), report->height);
  cairo_surface_destroy(png);
  std::filesystem::remove_all(dir);
}

// Pixels that are not white in column x of the plot area (top 50, base 270: chart.cc's
// layout), i.e. the height of a bar drawn there.
int BarHeightAt(const std::string& png_path, int x) {
  cairo_surface_t* png = cairo_image_surface_create_from_png(png_path.c_str());
  cairo_surface_flush(png);
  const unsigned char* data = cairo_image_surface_get_data(png);
  const int stride = cairo_image_surface_get_stride(png);
  int height = 0;
  for (int y = 51; y < 269; ++y) {
    const uint32_t pixel = *reinterpret_cast<const uint32_t*>(data + y * stride + 4 * x);
    if ((pixel & 0xffffff) != 0xffffff) ++height;
  }
  cairo_surface_destroy(png);
  return height;
}

// Latencies from 1 ms to seconds: on a linear axis the small bar vanishes, on a
// log axis of whole decades it keeps a height proportional to its decades.
TEST(ChartTest, LogScaleKeepsSmallValuesVisible) {
  const char* groups = R"("series": ["p99 ms"], "groups": [{"label": "1", "values": [2]},
      {"label": "96", "values": [5000]}])";
  const std::string dir = testing::MakeTempDir();
  absl::StatusOr<ChartSpec> linear = ParseChartSpec(absl::StrCat("{", groups, "}"));
  absl::StatusOr<ChartSpec> log = ParseChartSpec(absl::StrCat("{", groups, R"(, "log_scale": true})"));
  ASSERT_TRUE(linear.ok() && log.ok()) << linear.status() << log.status();
  EXPECT_TRUE(log->log_scale);
  ASSERT_TRUE(RenderChart(*linear, dir + "/linear.png").ok());
  ASSERT_TRUE(RenderChart(*log, dir + "/log.png").ok());
  // The first group's bar is at x = 60 (left) + 9 (half a gap) + 6.
  EXPECT_LE(BarHeightAt(dir + "/linear.png", 75), 1);
  // 2 on an axis of 1 ... 10^4: log10(2) / 4 of the 220-pixel plot, ~16 pixels
  // (within 2: the bar's ends fall on whole pixels, each anti-aliased by Cairo).
  EXPECT_NEAR(BarHeightAt(dir + "/log.png", 75), 220 * std::log10(2.0) / 4, 2);
  EXPECT_THAT(std::string(ParseChartSpec(absl::StrCat(R"({"series": ["a"], "groups": [{"label": "x",
      "values": [0]}], "log_scale": true})")).status().message()),
              HasSubstr("group 'x' has a value of 0"));
  EXPECT_THAT(std::string(ParseChartSpec(absl::StrCat("{", groups, R"(, "log_scale": 1})"))
                              .status().message()),
              HasSubstr("'log_scale'"));
  std::filesystem::remove_all(dir);
}

TEST(ChartTest, LinearTicksAreRoundStepsFromZeroPastTheLargestValue) {
  EXPECT_THAT(LinearTicks(8.33), ElementsAre(0, 2, 4, 6, 8, 10));
  EXPECT_THAT(LinearTicks(6.0), ElementsAre(0, 1, 2, 3, 4, 5, 6));
  EXPECT_THAT(LinearTicks(13.0), ElementsAre(0, 5, 10, 15));
  EXPECT_THAT(LinearTicks(0.37), ElementsAre(0, DoubleNear(0.1, 1e-12), DoubleNear(0.2, 1e-12),
                                             DoubleNear(0.3, 1e-12), DoubleNear(0.4, 1e-12)));
  EXPECT_THAT(LinearTicks(4400.0), ElementsAre(0, 1000, 2000, 3000, 4000, 5000));
  for (const double most : {1e-3, 0.9, 1.0, 7.7, 12.1, 59.0, 61.0, 1.6e5}) {
    const std::vector<double> ticks = LinearTicks(most);
    EXPECT_GE(ticks.size(), 4u) << most;  // 3 to 6 intervals
    EXPECT_LE(ticks.size(), 7u) << most;
    EXPECT_GE(ticks.back(), most * (1 - 1e-12)) << most;
    EXPECT_LT(ticks[ticks.size() - 2], most) << most;  // the first tick at or above it ends
  }
  EXPECT_THAT(LinearTicks(0.0),
              ElementsAre(0, DoubleNear(0.2, 1e-12), DoubleNear(0.4, 1e-12), DoubleNear(0.6, 1e-12),
                          DoubleNear(0.8, 1e-12), DoubleNear(1.0, 1e-12)));  // as for 1
}

TEST(ChartTest, BadSpecsNameTheProblem) {
  EXPECT_THAT(std::string(ParseChartSpec("[1, 2]").status().message()), HasSubstr("not a JSON object"));
  EXPECT_THAT(std::string(ParseChartSpec(R"({"groups": []})").status().message()), HasSubstr("'series'"));
  EXPECT_THAT(std::string(ParseChartSpec(R"({"series": ["a"], "groups": [{"label": "x", "values": [1, 2]}]})")
                              .status().message()),
              HasSubstr("groups[0] needs a 'label' and 1 'values'"));
  EXPECT_THAT(std::string(ParseChartSpec(R"({"series": ["a"], "groups": [{"label": "x", "values": [-1]}]})")
                              .status().message()),
              HasSubstr("finite number >= 0"));
  ChartSpec spec = *ParseChartSpec(R"({"series": ["a"], "groups": [{"label": "x", "values": [1]}]})");
  EXPECT_EQ(RenderChart(spec, "/tmp/chart.jpg").status().code(), absl::StatusCode::kInvalidArgument);
}

#else

TEST(ChartTest, NotBuiltWithoutCairo) { GTEST_SKIP() << "Cairo not found: no retarget chart"; }

#endif

}  // namespace
}  // namespace retarget
