#include "model/tools/curves.h"

#include <cmath>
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

#ifdef RETARGET_HAVE_PREVIEW  // the curves tool is built with Cairo

constexpr char kLog[] =
    R"({"step": 50, "time": 1, "steps_per_s": 3, "cycle": 100, "adversarial": 0, "total": 101, "same_fraction": 0.2}
{"step": 100, "time": 2, "steps_per_s": 3, "cycle": 10, "adversarial": 0, "total": 11, "same_fraction": 0.2}
{"step": 100, "validation": {"position_mse": 300, "velocity_mse": 2, "windows": 4, "pairs": 2}, "checkpoint": "m/1"}

{"step": 150, "time": 3, "steps_per_s": 3, "cycle": 1, "adversarial": 0, "total": 2, "same_fraction": 0.2}
{"step": 150, "validation": {"position_mse": 30, "velocity_mse": 1, "windows": 4, "pairs": 2}, "checkpoint": "m/2"}
)";

TEST(CurvesTest, ParsesTermsAndValidation) {
  absl::StatusOr<TrainLog> log = ParseTrainLog(kLog, "log.jsonl");
  ASSERT_TRUE(log.ok()) << log.status();
  ASSERT_EQ(log->terms.count("cycle"), 1u);
  EXPECT_EQ(log->terms.at("cycle"), (CurvePoints{{50, 100}, {100, 10}, {150, 1}}));
  // Bookkeeping fields are not loss terms.
  EXPECT_EQ(log->terms.count("time"), 0u);
  EXPECT_EQ(log->terms.count("same_fraction"), 0u);
  EXPECT_EQ(log->validation_position_mse, (CurvePoints{{100, 300}, {150, 30}}));
  // One log: every term that is ever positive (adversarial is always 0 here).
  std::vector<CurvePanel> panels = LearningCurvePanels({*log}, {"run"});
  ASSERT_EQ(panels.size(), 2u);
  ASSERT_EQ(panels[0].series.size(), 2u);
  EXPECT_EQ(panels[0].series[0].label, "cycle");
  EXPECT_EQ(panels[0].series[1].label, "total");
  // Two logs: their totals and validation errors, labelled.
  panels = LearningCurvePanels({*log, *log}, {"a", "b"});
  ASSERT_EQ(panels[0].series.size(), 2u);
  EXPECT_EQ(panels[0].series[1].label, "b");
  EXPECT_EQ(panels[1].series[0].points.size(), 2u);
}

TEST(CurvesTest, BadLinesNameTheLine) {
  absl::StatusOr<TrainLog> log = ParseTrainLog("{\"step\": 1, \"cycle\": 2}\nnot json\n", "x.jsonl");
  ASSERT_FALSE(log.ok());
  EXPECT_THAT(std::string(log.status().message()), HasSubstr("x.jsonl:2"));
  EXPECT_FALSE(ParseTrainLog("{\"cycle\": 2}\n", "x.jsonl").ok());
  EXPECT_EQ(ReadTrainLog("/nonexistent/train_log.jsonl").status().code(),
            absl::StatusCode::kNotFound);
}

// The topmost and bottommost rows of pixels of colour `rgb` in columns [x0, x1).
std::pair<int, int> RowsOfColour(cairo_surface_t* png, int x0, int x1, uint32_t rgb) {
  const int stride = cairo_image_surface_get_stride(png);
  const unsigned char* data = cairo_image_surface_get_data(png);
  int top = -1, bottom = -1;
  for (int y = 0; y < cairo_image_surface_get_height(png); ++y) {
    for (int x = x0; x < x1; ++x) {
      const uint32_t pixel = *reinterpret_cast<const uint32_t*>(data + y * stride + 4 * x) & 0xffffff;
      if (pixel == rgb) {
        if (top < 0) top = y;
        bottom = y;
      }
    }
  }
  return {top, bottom};
}

TEST(CurvesTest, AFallingCurveFallsInThePicture) {
  CurvePanel panel{"loss", {{"falling", {{0, 100}, {100, 1}}}}};
  const std::string dir = testing::MakeTempDir();
  absl::StatusOr<CurvesReport> report = RenderCurves({panel}, "t", dir + "/curves.png");
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->lines, 1);
  cairo_surface_t* png = cairo_image_surface_create_from_png((dir + "/curves.png").c_str());
  ASSERT_EQ(cairo_surface_status(png), CAIRO_STATUS_SUCCESS);
  EXPECT_EQ(cairo_image_surface_get_width(png), report->width);
  EXPECT_EQ(cairo_image_surface_get_height(png), report->height);
  // The first palette colour, as Cairo stores it (0x00RRGGBB of 0.15, 0.35, 0.75).
  const uint32_t blue = (uint32_t(std::lround(0.15 * 255)) << 16) |
                        (uint32_t(std::lround(0.35 * 255)) << 8) | uint32_t(std::lround(0.75 * 255));
  // Plot columns start at 70 px and span 520 px: the line's left end is high,
  // its right end low.
  const auto left = RowsOfColour(png, 72, 90, blue);
  const auto right = RowsOfColour(png, 570, 588, blue);
  ASSERT_GE(left.first, 0);
  ASSERT_GE(right.first, 0);
  EXPECT_LT(left.first + 100, right.first);
  cairo_surface_destroy(png);
  // Nothing positive to draw, and a path that is not a PNG.
  CurvePanel zeros{"loss", {{"zero", {{0, 0}, {1, 0}}}}};
  EXPECT_EQ(RenderCurves({zeros}, "t", dir + "/z.png").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(RenderCurves({panel}, "t", dir + "/z.jpg").status().code(),
            absl::StatusCode::kInvalidArgument);
  std::filesystem::remove_all(dir);
}

#else

TEST(CurvesTest, NotBuiltWithoutCairo) { GTEST_SKIP() << "Cairo not found: no retarget curves"; }

#endif

}  // namespace
}  // namespace retarget
