#include "model/tools/chart.h"

#include <filesystem>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/test_data.h"

#ifdef RETARGET_HAVE_PREVIEW
#include <cairo.h>
#endif

namespace retarget {
namespace {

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
