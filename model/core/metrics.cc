#include "model/core/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>

#include "absl/strings/str_format.h"

namespace retarget {
namespace {

constexpr int kJ = kCanonicalJointCount;

const glm::dvec3& Pos(const CanonicalClip& clip, int frame, int joint) {
  return clip.world[static_cast<size_t>(frame) * kJ + joint].translation;
}

double Sq(const glm::dvec3& v) { return glm::dot(v, v); }

// Rotates `v` about +Y so that `heading` (unit, XZ) maps onto +Z.
glm::dvec3 IntoHeadingFrame(const glm::dvec3& v, const glm::dvec3& heading) {
  // heading = (sin a, 0, cos a); rotate by -a about Y.
  const double s = heading.x;
  const double c = heading.z;
  return {c * v.x - s * v.z, v.y, s * v.x + c * v.z};
}

absl::Status CheckClip(const CanonicalClip& clip, const char* which) {
  if (clip.world.empty() || clip.world.size() % kJ != 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s clip has %d canonical transforms, not a positive multiple of %d", which,
                        static_cast<int>(clip.world.size()), kJ));
  }
  return absl::OkStatus();
}

}  // namespace

MeanSe ComputeMeanSe(const std::vector<double>& values) {
  MeanSe out;
  out.count = static_cast<int>(values.size());
  if (values.empty()) return out;
  double sum = 0.0;
  for (double v : values) sum += v;
  out.mean = sum / values.size();
  if (values.size() >= 2) {
    double ss = 0.0;
    for (double v : values) ss += (v - out.mean) * (v - out.mean);
    const double sample_std = std::sqrt(ss / (values.size() - 1));
    out.se = sample_std / std::sqrt(static_cast<double>(values.size()));
  }
  return out;
}

std::vector<std::pair<int, int>> ScoreWindows(int frame_count) {
  std::vector<std::pair<int, int>> windows;
  if (frame_count <= 0) return windows;
  if (frame_count <= kScoreWindowFrames) {
    windows.emplace_back(0, frame_count);
    return windows;
  }
  int begin = 0;
  for (; begin + kScoreWindowFrames <= frame_count; begin += kScoreWindowFrames) {
    windows.emplace_back(begin, begin + kScoreWindowFrames);
  }
  if (begin < frame_count) {
    windows.emplace_back(frame_count - kScoreWindowFrames, frame_count);
  }
  return windows;
}

double CanonicalHeight(const std::array<Transform, kCanonicalJointCount>& rest) {
  static constexpr int kChain[] = {kSpine, kSpine1,  kSpine2,   kNeck,
                                   kHead,  kLeftLeg, kLeftFoot, kLeftToeBase};
  // The two chains of method.md, literally: Hips..Head (5 bones) and
  // LeftUpLeg..LeftToeBase (3 bones); the Hips-LeftUpLeg bone is in neither.
  double h = 0.0;
  for (int joint : kChain) {
    h += glm::length(rest[joint].translation - rest[kCanonicalParents[joint]].translation);
  }
  return h;
}

std::optional<glm::dvec3> RootHeading(const CanonicalClip& clip, int frame) {
  const glm::dquat& world = clip.world[static_cast<size_t>(frame) * kJ + kHips].rotation;
  const glm::dquat& rest = clip.rest[kHips].rotation;
  glm::dvec3 forward = (world * glm::inverse(rest)) * glm::dvec3(0.0, 0.0, 1.0);
  forward.y = 0.0;
  const double len = glm::length(forward);
  if (!(len > 1e-6)) return std::nullopt;
  return forward / len;
}

absl::StatusOr<ClipScores> ScoreClip(const CanonicalClip& pred, const CanonicalClip& truth) {
  if (absl::Status s = CheckClip(pred, "predicted"); !s.ok()) return s;
  if (absl::Status s = CheckClip(truth, "ground-truth"); !s.ok()) return s;
  const int n = truth.frame_count();
  if (pred.frame_count() != n) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "predicted clip has %d frames but the ground truth has %d", pred.frame_count(), n));
  }
  ClipScores out;
  out.height = CanonicalHeight(truth.rest);
  if (!(out.height > 0.0) || !std::isfinite(out.height)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("ground-truth height h = %g is not positive", out.height));
  }
  const double h = out.height;

  double floor_y = std::numeric_limits<double>::infinity();
  for (int f = 0; f < n; ++f) {
    for (int j : kSkateJoints) floor_y = std::min(floor_y, Pos(truth, f, j).y);
  }
  out.floor_height = floor_y;
  const double contact_height = 0.05 * h;
  const double contact_speed = 0.005 * h;

  for (const auto& [begin, end] : ScoreWindows(n)) {
    WindowScores w;
    w.begin = begin;
    w.end = end;
    const glm::dvec3 shift = Pos(truth, begin, kHips) - Pos(pred, begin, kHips);
    std::array<double, kJ> sum_global{};
    std::array<double, kJ> sum_local{};
    glm::dvec3 heading_pred(0.0, 0.0, 1.0);
    glm::dvec3 heading_truth(0.0, 0.0, 1.0);
    double skate_sum = 0.0;
    double penetration_sum = 0.0;
    double slide_sum = 0.0;
    int slide_runs = 0;
    // Per skate joint: the prediction's position where its current contact run began.
    std::array<std::optional<glm::dvec3>, kSkateJoints.size()> run_start;
    std::array<glm::dvec3, kSkateJoints.size()> run_last{};
    auto end_run = [&](size_t k) {
      if (!run_start[k]) return;
      glm::dvec3 d = run_last[k] - *run_start[k];
      d.y = 0.0;
      slide_sum += glm::length(d);
      ++slide_runs;
      run_start[k].reset();
    };
    for (int f = begin; f < end; ++f) {
      if (auto hp = RootHeading(pred, f)) heading_pred = *hp;
      if (auto ht = RootHeading(truth, f)) heading_truth = *ht;
      const glm::dvec3& root_pred = Pos(pred, f, kHips);
      const glm::dvec3& root_truth = Pos(truth, f, kHips);
      for (int j = 0; j < kJ; ++j) {
        const glm::dvec3& p = Pos(pred, f, j);
        const glm::dvec3& t = Pos(truth, f, j);
        sum_global[j] += Sq(p + shift - t);
        sum_local[j] += Sq(IntoHeadingFrame(p - root_pred, heading_pred) -
                           IntoHeadingFrame(t - root_truth, heading_truth));
      }
      for (int j : kSkateJoints) penetration_sum += std::max(0.0, floor_y - Pos(pred, f, j).y);
      if (f == begin) continue;
      for (size_t k = 0; k < kSkateJoints.size(); ++k) {
        const int j = kSkateJoints[k];
        const glm::dvec3& t = Pos(truth, f, j);
        const double truth_speed = glm::length(t - Pos(truth, f - 1, j));
        if (t.y - floor_y < contact_height && truth_speed < contact_speed) {
          glm::dvec3 v = Pos(pred, f, j) - Pos(pred, f - 1, j);
          v.y = 0.0;
          skate_sum += glm::length(v);
          ++w.contact_count;
          // A run's first contact frame f holds since f - 1 (the velocity's start).
          if (!run_start[k]) run_start[k] = Pos(pred, f - 1, j);
          run_last[k] = Pos(pred, f, j);
        } else {
          end_run(k);
        }
      }
    }
    for (size_t k = 0; k < kSkateJoints.size(); ++k) end_run(k);
    const double frames = end - begin;
    double total_global = 0.0;
    double total_local = 0.0;
    for (int j = 0; j < kJ; ++j) {
      w.per_joint_global[j] = sum_global[j] / frames;
      w.per_joint_local[j] = sum_local[j] / frames;
      total_global += sum_global[j];
      total_local += sum_local[j];
    }
    w.global_mse = total_global / (frames * kJ);
    w.local_mse = total_local / (frames * kJ);
    w.norm = w.global_mse / (h * h) * 1000.0;
    if (w.contact_count > 0) w.skate = skate_sum / w.contact_count;
    if (slide_runs > 0) w.slide = slide_sum / slide_runs;
    w.penetration = penetration_sum / (frames * kSkateJoints.size());
    out.windows.push_back(w);
  }
  return out;
}

void ScaleLengths(double factor, WindowScores* w) {
  const double area = factor * factor;
  w->global_mse *= area;
  w->local_mse *= area;
  for (double& v : w->per_joint_global) v *= area;
  for (double& v : w->per_joint_local) v *= area;
  if (w->skate) *w->skate *= factor;
  if (w->slide) *w->slide *= factor;
  w->penetration *= factor;
}

ScoreSummary Summarize(const std::vector<WindowScores>& windows) {
  ScoreSummary out;
  out.windows = static_cast<int>(windows.size());
  std::vector<double> global;
  std::vector<double> local;
  std::vector<double> norm;
  std::vector<double> skate;
  std::vector<double> slide;
  std::vector<double> penetration;
  std::array<std::vector<double>, kJ> joint_global;
  std::array<std::vector<double>, kJ> joint_local;
  for (const WindowScores& w : windows) {
    global.push_back(w.global_mse);
    local.push_back(w.local_mse);
    norm.push_back(w.norm);
    penetration.push_back(w.penetration);
    if (w.slide.has_value()) slide.push_back(*w.slide);
    if (w.skate.has_value()) {
      skate.push_back(*w.skate);
    } else {
      ++out.windows_without_contact;
    }
    for (int j = 0; j < kJ; ++j) {
      joint_global[j].push_back(w.per_joint_global[j]);
      joint_local[j].push_back(w.per_joint_local[j]);
    }
  }
  out.global_mse = ComputeMeanSe(global);
  out.local_mse = ComputeMeanSe(local);
  out.norm = ComputeMeanSe(norm);
  out.skate = ComputeMeanSe(skate);
  out.slide = ComputeMeanSe(slide);
  out.penetration = ComputeMeanSe(penetration);
  for (int j = 0; j < kJ; ++j) {
    out.per_joint_global[j] = ComputeMeanSe(joint_global[j]);
    out.per_joint_local[j] = ComputeMeanSe(joint_local[j]);
  }
  return out;
}

ScoreSummary Summarize(const std::vector<ClipScores>& clips) {
  std::vector<WindowScores> all;
  for (const ClipScores& clip : clips) {
    all.insert(all.end(), clip.windows.begin(), clip.windows.end());
  }
  return Summarize(all);
}

}  // namespace retarget
