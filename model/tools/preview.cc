#include "model/tools/preview.h"

#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <memory>

#include <glm/geometric.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/core/apply_job.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/foot_contacts.h"
#include "model/core/joint_map.h"
#include "model/core/metrics.h"
#include "model/core/status_macros.h"
#include "model/tools/drawing.h"
#if RETARGET_HAVE_WEBP
#include "model/tools/webp_animation.h"
#endif

namespace retarget {
namespace {

constexpr double kViewWidth = 150.0;  // one view; a cell is front + side
constexpr double kRowHeight = 230.0;
constexpr double kLabelWidth = 80.0;
constexpr double kTitleHeight = 24.0;
constexpr double kPanelHeight = 220.0;

struct LoadedClip {
  CanonicalClip canonical;
  int frames = 0;
  double floor = 0.0;   // lowest foot joint Y over the clip
  double height = 1.0;  // rest extent in Y: the figure's scale
  double fps = 30.0;
  std::vector<bool> contact;  // frame-major, kFootJointCount per frame
};

const glm::dvec3& At(const LoadedClip& clip, int frame, int joint) {
  return clip.canonical.world[static_cast<size_t>(frame) * kCanonicalJointCount + joint].translation;
}

absl::StatusOr<LoadedClip> Load(const PreviewClip& spec) {
  ASSIGN_OR_RETURN(const Animation animation, ReadMotionFile(spec.path, spec.options));
  ASSIGN_OR_RETURN(const JointMap map,
                   MapSkeleton(animation, "", absl::StrCat(spec.label, " '", spec.path, "'")));
  LoadedClip clip;
  clip.canonical.world = CanonicalWorldTransforms(animation.skeleton, map, animation.motion);
  clip.canonical.rest = CanonicalRestTransforms(animation.skeleton, map);
  clip.frames = animation.motion.frame_count();
  clip.fps = animation.motion.fps > 0.0 ? animation.motion.fps : 30.0;
  if (clip.frames == 0) {
    return absl::InvalidArgumentError(absl::StrCat(spec.label, " '", spec.path, "' has no frames"));
  }
  double low = clip.canonical.rest[0].translation.y, high = low;
  for (const Transform& t : clip.canonical.rest) {
    low = std::min(low, t.translation.y);
    high = std::max(high, t.translation.y);
  }
  clip.height = high > low ? high - low : 1.0;
  clip.floor = At(clip, 0, kSkateJoints[0]).y;
  for (int f = 0; f < clip.frames; ++f) {
    for (int c : kSkateJoints) clip.floor = std::min(clip.floor, At(clip, f, c).y);
  }
  clip.contact = DetectFootContacts(clip.canonical.world, clip.canonical.rest, animation.motion.fps);
  return clip;
}

struct CairoDeleter {
  void operator()(cairo_surface_t* s) const { cairo_surface_destroy(s); }
  void operator()(cairo_t* c) const { cairo_destroy(c); }
};

void Text(cairo_t* cr, double x, double y, const std::string& text, double size = 11.0) {
  cairo_set_font_size(cr, size);
  cairo_move_to(cr, x, y);
  cairo_show_text(cr, text.c_str());
}

// One stick figure of `clip` at `frame` in the view whose left edge is `left`
// and whose floor is at `floor_y` (pixels).
PreviewFigure DrawFigure(cairo_t* cr, const LoadedClip& clip, int frame, bool side, double left,
                         double floor_y, const double* color) {
  const double scale = (kRowHeight - 50.0) / (clip.height * 1.15);
  const glm::dvec3& root = At(clip, frame, kHips);
  auto project = [&](int joint) {
    const glm::dvec3& p = At(clip, frame, joint);
    const double across = side ? p.z - root.z : p.x - root.x;
    return glm::dvec2(left + kViewWidth / 2.0 + across * scale, floor_y - (p.y - clip.floor) * scale);
  };
  PreviewFigure figure;
  figure.frame = frame;
  figure.side = side;
  figure.min_x = figure.min_y = 1e300;
  figure.max_x = figure.max_y = -1e300;
  cairo_save(cr);
  cairo_rectangle(cr, left, floor_y - kRowHeight + 30.0, kViewWidth, kRowHeight - 20.0);
  cairo_clip(cr);
  cairo_set_source_rgb(cr, 0.6, 0.6, 0.6);
  cairo_set_line_width(cr, 1.0);
  cairo_move_to(cr, left + 6.0, floor_y);
  cairo_line_to(cr, left + kViewWidth - 6.0, floor_y);
  cairo_stroke(cr);
  cairo_set_source_rgb(cr, color[0], color[1], color[2]);
  cairo_set_line_width(cr, 2.0);
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const glm::dvec2 p = project(c);
    figure.min_x = std::min(figure.min_x, p.x);
    figure.max_x = std::max(figure.max_x, p.x);
    figure.min_y = std::min(figure.min_y, p.y);
    figure.max_y = std::max(figure.max_y, p.y);
    if (kCanonicalParents[c] < 0) continue;
    const glm::dvec2 q = project(kCanonicalParents[c]);
    cairo_move_to(cr, q.x, q.y);
    cairo_line_to(cr, p.x, p.y);
  }
  cairo_stroke(cr);
  const glm::dvec2 head = project(kHead);
  figure.head_y = head.y;
  cairo_arc(cr, head.x, head.y, 5.0, 0.0, 2.0 * M_PI);
  cairo_stroke(cr);
  figure.lowest_foot_y = -1e300;
  for (int i = 0; i < kFootJointCount; ++i) {
    const glm::dvec2 p = project(kSkateJoints[i]);
    figure.lowest_foot_y = std::max(figure.lowest_foot_y, p.y);
    const bool contact = clip.contact[static_cast<size_t>(frame) * kFootJointCount + i];
    if (contact) {
      cairo_set_source_rgb(cr, 0.85, 0.1, 0.1);
    } else {
      cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
    }
    cairo_arc(cr, p.x, p.y, contact ? 3.5 : 1.5, 0.0, 2.0 * M_PI);
    cairo_fill(cr);
  }
  cairo_restore(cr);
  return figure;
}

// The result against the truth: per-joint global MSE bars and the mean joint
// distance per frame (the result moved so the first frames' roots coincide).
absl::Status DrawErrors(cairo_t* cr, const LoadedClip& result, const LoadedClip& truth,
                        const std::vector<int>& frames, double top, double width) {
  const int n = std::min(result.frames, truth.frames);
  CanonicalClip pred = result.canonical, real = truth.canonical;
  pred.world.resize(static_cast<size_t>(n) * kCanonicalJointCount);
  real.world.resize(static_cast<size_t>(n) * kCanonicalJointCount);
  ASSIGN_OR_RETURN(const ClipScores scores, ScoreClip(pred, real));
  const ScoreSummary summary = Summarize(std::vector<ClipScores>{scores});
  cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
  Text(cr, kLabelWidth, top + 16.0,
       absl::StrFormat("result vs truth: global MSE %.4g, local MSE %.4g (file units squared)",
                       summary.global_mse.mean, summary.local_mse.mean));
  // Bars, left half.
  const double bars_left = kLabelWidth, bars_width = (width - kLabelWidth) * 0.45;
  const double base = top + kPanelHeight - 62.0, bar_space = kPanelHeight - 100.0;
  double worst = 0.0;
  for (const MeanSe& v : summary.per_joint_global) worst = std::max(worst, v.mean);
  const double step = bars_width / kCanonicalJointCount;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const double h = worst > 0.0 ? summary.per_joint_global[c].mean / worst * bar_space : 0.0;
    cairo_set_source_rgb(cr, kPalette[1][0], kPalette[1][1], kPalette[1][2]);
    cairo_rectangle(cr, bars_left + c * step + 1.0, base - h, step - 2.0, h);
    cairo_fill(cr);
    cairo_save(cr);
    cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
    cairo_move_to(cr, bars_left + c * step + step * 0.7, base + 4.0);
    cairo_rotate(cr, M_PI / 3.0);
    cairo_set_font_size(cr, 8.0);
    cairo_show_text(cr, std::string(kCanonicalNames[c]).c_str());
    cairo_restore(cr);
  }
  cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
  Text(cr, bars_left, top + 32.0, absl::StrFormat("per-joint global MSE (max %.4g)", worst), 10.0);
  // Error over time, right half.
  const double strip_left = bars_left + bars_width + 30.0, strip_width = width - strip_left - 20.0;
  std::vector<double> error(n, 0.0);
  const glm::dvec3 shift = At(truth, 0, kHips) - At(result, 0, kHips);
  double most = 0.0;
  for (int f = 0; f < n; ++f) {
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      error[f] += glm::length(At(result, f, c) + shift - At(truth, f, c)) / kCanonicalJointCount;
    }
    most = std::max(most, error[f]);
  }
  const double strip_top = top + 40.0, strip_height = kPanelHeight - 80.0;
  cairo_set_source_rgb(cr, 0.85, 0.85, 0.85);
  cairo_rectangle(cr, strip_left, strip_top, strip_width, strip_height);
  cairo_stroke(cr);
  for (int f : frames) {
    const double x = strip_left + (n > 1 ? f * strip_width / (n - 1) : 0.0);
    cairo_move_to(cr, x, strip_top);
    cairo_line_to(cr, x, strip_top + strip_height);
  }
  cairo_stroke(cr);
  cairo_set_source_rgb(cr, kPalette[1][0], kPalette[1][1], kPalette[1][2]);
  cairo_set_line_width(cr, 1.5);
  for (int f = 0; f < n; ++f) {
    const double x = strip_left + (n > 1 ? f * strip_width / (n - 1) : 0.0);
    const double y = strip_top + strip_height - (most > 0.0 ? error[f] / most * strip_height : 0.0);
    if (f == 0) {
      cairo_move_to(cr, x, y);
    } else {
      cairo_line_to(cr, x, y);
    }
  }
  cairo_stroke(cr);
  cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
  Text(cr, strip_left, top + 32.0,
       absl::StrFormat("mean joint distance per frame (max %.4g; ticks: frames drawn)", most), 10.0);
  return absl::OkStatus();
}

// One row per clip (its label, then front and side views at each of
// `frames`, one column each); the figures' places appended to *figures.
void DrawRows(cairo_t* cr, const PreviewJob& job, const std::vector<LoadedClip>& clips,
              const std::vector<int>& frames, std::vector<PreviewFigure>* figures) {
  for (size_t r = 0; r < clips.size(); ++r) {
    const double floor_y = kTitleHeight + (r + 1) * kRowHeight - 20.0;
    const double* color = kPalette[std::min<size_t>(r, 3)];
    cairo_set_source_rgb(cr, color[0], color[1], color[2]);
    Text(cr, 8.0, floor_y - kRowHeight / 2.0, job.clips[r].label, 13.0);
    for (size_t k = 0; k < frames.size(); ++k) {
      const double left = kLabelWidth + k * 2 * kViewWidth;
      for (const bool side : {false, true}) {
        PreviewFigure figure = DrawFigure(cr, clips[r], frames[k], side,
                                          left + (side ? kViewWidth : 0.0), floor_y, color);
        figure.row = static_cast<int>(r);
        figures->push_back(figure);
      }
    }
  }
}

bool IsWebpPath(const std::string& path) { return HasExtension(path, ".webp"); }

#if RETARGET_HAVE_WEBP
// Every frame (every k-th beyond kMaxAnimationFrames) of the shortest clip as
// one animation frame: each clip's row, front and side, played at the first
// clip's rate.
constexpr int kMaxAnimationFrames = 600;

absl::StatusOr<PreviewReport> RenderAnimation(const PreviewJob& job,
                                              const std::vector<LoadedClip>& clips, int shortest) {
  PreviewReport report;
  report.animation = true;
  report.width = static_cast<int>(kLabelWidth + 2 * kViewWidth + 10.0);
  report.height = static_cast<int>(kTitleHeight + clips.size() * kRowHeight);
  const int every = (shortest + kMaxAnimationFrames - 1) / kMaxAnimationFrames;
  const double frame_ms = 1000.0 * every / clips[0].fps;
  ASSIGN_OR_RETURN(std::unique_ptr<WebpAnimation> animation,
                   WebpAnimation::Create(report.width, report.height));
  std::unique_ptr<cairo_surface_t, CairoDeleter> surface(
      cairo_image_surface_create(CAIRO_FORMAT_RGB24, report.width, report.height));
  for (int f = 0; f < shortest; f += every) {
    std::unique_ptr<cairo_t, CairoDeleter> context(cairo_create(surface.get()));
    cairo_t* cr = context.get();
    ClearPage(cr);
    Text(cr, kLabelWidth + 8.0, 16.0, absl::StrFormat("frame %d / %d: front | side", f, shortest));
    DrawRows(cr, job, clips, {f}, &report.figures);
    context.reset();
    RETURN_IF_ERROR(animation->Add(surface.get(), static_cast<int>(std::lround(
                                                       report.frames.size() * frame_ms))));
    report.frames.push_back(f);
  }
  RETURN_IF_ERROR(animation->Write(static_cast<int>(std::lround(report.frames.size() * frame_ms)),
                                   job.out_path));
  return report;
}
#endif

}  // namespace

absl::Status PreviewJob::Validate() const {
  if (clips.empty()) return absl::InvalidArgumentError("preview: no clip to draw");
  if (out_path.empty()) return absl::InvalidArgumentError("preview: no output file (--out)");
  if (IsWebpPath(out_path)) {
#if !RETARGET_HAVE_WEBP
    return absl::FailedPreconditionError(
        "preview: built without libwebp, so no animation (apt install libwebp-dev, rebuild)");
#endif
  } else if (!CheckPngPath(out_path, "preview").ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("preview: --out must end in .png (frames) or .webp (an animation), got '",
                     out_path, "'"));
  }
  if (frames.empty() && !(frame_count >= 1 && frame_count <= 32)) {
    return absl::InvalidArgumentError("preview: --frames N must be 1 to 32");
  }
  if (frames.size() > 32) return absl::InvalidArgumentError("preview: at most 32 frames");
  for (const int f : frames) {
    if (f < 0) return absl::InvalidArgumentError(absl::StrCat("preview: frame ", f, " is negative"));
  }
  if ((truth >= 0) != (result >= 0) || truth >= static_cast<int>(clips.size()) ||
      result >= static_cast<int>(clips.size())) {
    return absl::InvalidArgumentError("preview: a truth needs a result to score");
  }
  return absl::OkStatus();
}

absl::StatusOr<PreviewReport> RenderPreview(const PreviewJob& job) {
  RETURN_IF_ERROR(job.Validate());
  std::vector<LoadedClip> clips;
  int shortest = 0;
  for (const PreviewClip& spec : job.clips) {
    ASSIGN_OR_RETURN(LoadedClip clip, Load(spec));
    shortest = clips.empty() ? clip.frames : std::min(shortest, clip.frames);
    clips.push_back(std::move(clip));
  }
#if RETARGET_HAVE_WEBP
  if (IsWebpPath(job.out_path)) return RenderAnimation(job, clips, shortest);
#endif
  PreviewReport report;
  report.frames = job.frames;
  if (report.frames.empty()) {
    const int k = std::min(job.frame_count, shortest);
    for (int i = 0; i < k; ++i) {
      report.frames.push_back(k == 1 ? 0 : static_cast<int>(std::lround(i * (shortest - 1.0) / (k - 1))));
    }
  }
  for (const int f : report.frames) {
    for (size_t i = 0; i < clips.size(); ++i) {
      if (f >= clips[i].frames) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "preview: frame %d is beyond %s '%s' (%d frames)", f, job.clips[i].label,
            job.clips[i].path, clips[i].frames));
      }
    }
  }
  const bool panel = job.truth >= 0;
  report.width = static_cast<int>(kLabelWidth + report.frames.size() * 2 * kViewWidth + 10.0);
  report.width = std::max(report.width, 640);
  report.height = static_cast<int>(kTitleHeight + clips.size() * kRowHeight + (panel ? kPanelHeight : 0.0));
  std::unique_ptr<cairo_surface_t, CairoDeleter> surface(
      cairo_image_surface_create(CAIRO_FORMAT_RGB24, report.width, report.height));
  std::unique_ptr<cairo_t, CairoDeleter> context(cairo_create(surface.get()));
  cairo_t* cr = context.get();
  ClearPage(cr);
  for (size_t k = 0; k < report.frames.size(); ++k) {
    const double left = kLabelWidth + k * 2 * kViewWidth;
    Text(cr, left + 8.0, 16.0, absl::StrFormat("frame %d: front | side", report.frames[k]));
  }
  DrawRows(cr, job, clips, report.frames, &report.figures);
  if (panel) {
    RETURN_IF_ERROR(DrawErrors(cr, clips[job.result], clips[job.truth], report.frames,
                               kTitleHeight + clips.size() * kRowHeight, report.width));
  }
  RETURN_IF_ERROR(WritePng(surface.get(), job.out_path, "preview"));
  return report;
}

}  // namespace retarget
