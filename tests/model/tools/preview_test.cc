#include "model/tools/preview.h"

#include <filesystem>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/copy_retarget.h"
#include "model/core/motion_io.h"
#include "model/core/procedural.h"
#include "tests/test_data.h"

#ifdef RETARGET_HAVE_PREVIEW
#include <cairo.h>
#endif
#if RETARGET_HAVE_WEBP
#include <webp/demux.h>

#include <fstream>
#include <iterator>
#endif

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

#ifdef RETARGET_HAVE_PREVIEW

class PreviewTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir();
    const Animation source = *MakeProceduralAnimation("average", "walk", 60, 30.0);
    const Animation truth = *MakeProceduralAnimation("short_legs", "walk", 60, 30.0);
    Animation result;
    result.skeleton = truth.skeleton;
    result.motion = *CopyRetarget(source, *MapToCanonical(source.skeleton), truth.skeleton,
                                  *MapToCanonical(truth.skeleton));
    ASSERT_TRUE(WriteMotionFile(source, dir_ + "/source.bvh").ok());
    ASSERT_TRUE(WriteMotionFile(truth, dir_ + "/truth.bvh").ok());
    ASSERT_TRUE(WriteMotionFile(result, dir_ + "/result.bvh").ok());
  }
  void TearDown() override { fs::remove_all(dir_); }

  PreviewJob Job() const {
    PreviewJob job;
    for (const char* label : {"source", "result", "truth"}) {
      job.clips.push_back({label, dir_ + "/" + label + ".bvh", {}});
    }
    job.result = 1;
    job.truth = 2;
    job.frame_count = 4;
    job.out_path = dir_ + "/preview.png";
    return job;
  }

  std::string dir_;
};

TEST_F(PreviewTest, WritesAPngWithEveryFigureInsideAndHeadsAboveFeet) {
  absl::StatusOr<PreviewReport> report = RenderPreview(Job());
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->frames, (std::vector<int>{0, 20, 39, 59}));
  cairo_surface_t* png = cairo_image_surface_create_from_png((dir_ + "/preview.png").c_str());
  ASSERT_EQ(cairo_surface_status(png), CAIRO_STATUS_SUCCESS);
  EXPECT_EQ(cairo_image_surface_get_width(png), report->width);
  EXPECT_EQ(cairo_image_surface_get_height(png), report->height);
  cairo_surface_destroy(png);
  // 3 clips x 4 frames x (front, side).
  ASSERT_EQ(report->figures.size(), 24u);
  for (const PreviewFigure& figure : report->figures) {
    EXPECT_GE(figure.min_x, 0.0);
    EXPECT_LE(figure.max_x, report->width);
    EXPECT_GE(figure.min_y, 0.0);
    EXPECT_LE(figure.max_y, report->height);
    // y grows downwards: a standing walker's head is well above its feet.
    if (!figure.side) {
      EXPECT_LT(figure.head_y, figure.lowest_foot_y - 100.0) << figure.row;
    }
  }
}

TEST_F(PreviewTest, ChosenFramesAndClearErrors) {
  PreviewJob job = Job();
  job.frames = {0, 59};
  absl::StatusOr<PreviewReport> report = RenderPreview(job);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->frames, (std::vector<int>{0, 59}));
  job.frames = {0, 60};
  EXPECT_THAT(std::string(RenderPreview(job).status().message()),
              HasSubstr("frame 60 is beyond source"));
  job = Job();
  job.out_path = dir_ + "/preview.jpg";
  EXPECT_EQ(RenderPreview(job).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(RenderPreview(job).status().message()),
              HasSubstr("must end in .png (frames) or .webp (an animation)"));
  job = Job();
  job.clips[0].path = dir_ + "/missing.bvh";
  EXPECT_EQ(RenderPreview(job).status().code(), absl::StatusCode::kNotFound);
}

#if RETARGET_HAVE_WEBP
// .webp: every frame, decoded again with libwebp's own decoder: as many frames
// as drawn, at 30 fps, each with its figures drawn where the report says and
// white far from them.
TEST_F(PreviewTest, WritesAnAnimatedWebpOfEveryFrame) {
  PreviewJob job = Job();
  job.out_path = dir_ + "/preview.webp";
  absl::StatusOr<PreviewReport> report = RenderPreview(job);
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_EQ(report->frames.size(), 60u);
  ASSERT_EQ(report->figures.size(), 60u * 3 * 2);  // frames x clips x (front, side)
  for (const PreviewFigure& figure : report->figures) {
    EXPECT_GE(figure.min_x, 0.0);
    EXPECT_LE(figure.max_x, report->width);
    if (!figure.side) {
      EXPECT_LT(figure.head_y, figure.lowest_foot_y - 100.0) << figure.frame;
    }
  }
  std::ifstream in(job.out_path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  WebPData data = {reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()};
  WebPAnimDecoderOptions options;
  ASSERT_TRUE(WebPAnimDecoderOptionsInit(&options));
  options.color_mode = MODE_RGBA;
  WebPAnimDecoder* decoder = WebPAnimDecoderNew(&data, &options);
  ASSERT_NE(decoder, nullptr);
  WebPAnimInfo info;
  ASSERT_TRUE(WebPAnimDecoderGetInfo(decoder, &info));
  EXPECT_EQ(static_cast<int>(info.canvas_width), report->width);
  EXPECT_EQ(static_cast<int>(info.canvas_height), report->height);
  EXPECT_EQ(info.frame_count, 60u);
  auto dark = [&](const uint8_t* rgba, int x, int y) {
    const uint8_t* p = rgba + 4 * (static_cast<size_t>(y) * info.canvas_width + x);
    return p[0] + p[1] + p[2] < 3 * 200;
  };
  int frame = 0, last_ms = 0;
  uint8_t* rgba = nullptr;
  int timestamp_ms = 0;
  while (WebPAnimDecoderHasMoreFrames(decoder) &&
         WebPAnimDecoderGetNext(decoder, &rgba, &timestamp_ms)) {
    // Figures of this frame: something drawn inside each box, and the bottom
    // right corner (no figure reaches it) white.
    for (const PreviewFigure& figure : report->figures) {
      if (figure.frame != report->frames[frame]) continue;
      int inked = 0;
      for (int y = static_cast<int>(figure.min_y); y <= static_cast<int>(figure.max_y); ++y) {
        for (int x = static_cast<int>(figure.min_x); x <= static_cast<int>(figure.max_x); ++x) {
          inked += dark(rgba, x, y);
        }
      }
      EXPECT_GT(inked, 20) << "frame " << frame << " row " << figure.row;
    }
    EXPECT_FALSE(dark(rgba, report->width - 3, report->height - 3));
    last_ms = timestamp_ms;
    ++frame;
  }
  WebPAnimDecoderDelete(decoder);
  EXPECT_EQ(frame, 60);
  // Each frame shown 1/30 s; WebP keeps whole milliseconds, and the encoder's
  // timestamps are rounded once each, so the total is within 1 ms.
  EXPECT_NEAR(last_ms, 60 * 1000.0 / 30.0, 1.0);
}
#endif

#else

TEST(PreviewTest, NotBuiltWithoutCairo) { GTEST_SKIP() << "Cairo not found: no retarget preview"; }

#endif

}  // namespace
}  // namespace retarget
