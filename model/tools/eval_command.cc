#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "absl/strings/str_format.h"
#include "model/core/apply_job.h"
#include "model/core/metrics.h"
#include "model/core/pose_fidelity.h"
#include "model/core/motion_io.h"
#include "model/core/status_macros.h"
#include "model/tools/command_line.h"
#include "model/tools/progress.h"
#include "model/tools/commands.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;

struct FilePair {
  std::string pred;
  std::string truth;
};

// Motion files directly in `dir`, by file name.
std::map<std::string, std::string> MotionFilesIn(const std::string& dir) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.is_regular_file() && FormatOfPath(entry.path().string()).ok()) {
      files[entry.path().filename().string()] = entry.path().string();
    }
  }
  return files;
}

// Pairs files, or the files of two folders by name. Names only in one folder
// are reported on stderr.
absl::StatusOr<std::vector<FilePair>> PairInputs(const std::string& pred,
                                                 const std::string& truth) {
  for (const std::string& path : {pred, truth}) {
    if (!fs::exists(path)) return absl::NotFoundError(absl::StrFormat("'%s' does not exist", path));
  }
  if (fs::is_directory(pred) != fs::is_directory(truth)) {
    return absl::InvalidArgumentError("--pred and --truth must both be files or both be folders");
  }
  if (!fs::is_directory(pred)) return std::vector<FilePair>{{pred, truth}};
  const auto pred_files = MotionFilesIn(pred);
  const auto truth_files = MotionFilesIn(truth);
  std::vector<FilePair> pairs;
  for (const auto& [name, path] : pred_files) {
    auto it = truth_files.find(name);
    if (it == truth_files.end()) {
      std::fprintf(stderr, "warning: %s has no ground truth in %s; skipped\n", path.c_str(),
                   truth.c_str());
      continue;
    }
    pairs.push_back({path, it->second});
  }
  if (pairs.empty()) {
    return absl::NotFoundError(
        absl::StrFormat("no motion file names in common between '%s' and '%s'", pred, truth));
  }
  return pairs;
}

nlohmann::json MeanSeJson(const MeanSe& v) { return nlohmann::json::array({v.mean, v.se}); }

void PrintTable(const ScoreSummary& s, int pairs, int skipped, const std::string& unit_note) {
  std::printf("pairs scored: %d (skipped %d), windows: %d\n", pairs, skipped, s.windows);
  std::printf("lengths in %s: MSEs in their squares\n", unit_note.c_str());
  std::printf("%-22s %14s %12s\n", "metric", "mean", "+- SE");
  const std::pair<const char*, const MeanSe*> rows[] = {{"local MSE", &s.local_mse},
                                                        {"global MSE", &s.global_mse},
                                                        {"normalised error", &s.norm},
                                                        {"foot skate", &s.skate},
                                                        {"contact slide", &s.slide},
                                                        {"foot penetration", &s.penetration}};
  for (const auto& [name, value] : rows) {
    std::printf("%-22s %14.6f %12.6f\n", name, value->mean, value->se);
  }
  std::printf(
      "(foot skate: mean speed per frame, contact slide: mean drift per contact run, over %d\n"
      "windows with ground-truth contact; penetration: mean depth of the feet below the\n"
      "truth's floor)\n\n",
      s.skate.count);
  std::printf("%-16s %14s %10s %14s %10s\n", "joint", "global MSE", "+- SE", "local MSE", "+- SE");
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    std::printf("%-16s %14.6f %10.6f %14.6f %10.6f\n", std::string(kCanonicalNames[c]).c_str(),
                s.per_joint_global[c].mean, s.per_joint_global[c].se, s.per_joint_local[c].mean,
                s.per_joint_local[c].se);
  }
}

// --source without --truth: how faithfully each result carries its source's
// pose (pose_fidelity.h), pooled over the pairs by frame count.
absl::Status RunSourceEval(const CommandLine& cl, const MotionReadOptions& options) {
  ASSIGN_OR_RETURN(const std::vector<FilePair> pairs, PairInputs(cl.Get("pred"), cl.Get("source")));
  MotionReadOptions pred_options = options;
  pred_options.gltf.animation = cl.Get("pred-animation");
  double frames = 0, mean = 0, p95 = 0, source_up = 0, result_up = 0, floor = 0;
  double source_slide = 0, result_slide = 0;
  std::array<double, kFidelitySegmentCount> segments{};  // frame-weighted sums
  nlohmann::json clips = nlohmann::json::array();
  for (const FilePair& pair : pairs) {
    ASSIGN_OR_RETURN(const Animation source, ReadMotionFile(pair.truth, options));
    // A glTF result is sampled at the source's rate unless --fps says otherwise
    // (a 119.88 fps capture read back at 120 would lose its last frame).
    MotionReadOptions pred_read = pred_options;
    if (!cl.Has("fps")) pred_read.gltf.fps = source.motion.fps;
    ASSIGN_OR_RETURN(const Animation pred, ReadMotionFile(pair.pred, pred_read));
    ASSIGN_OR_RETURN(const JointMap pred_map,
                     MapSkeleton(pred, "", absl::StrFormat("'%s'", pair.pred)));
    ASSIGN_OR_RETURN(const JointMap source_map,
                     MapSkeleton(source, "", absl::StrFormat("'%s'", pair.truth)));
    absl::StatusOr<PoseFidelity> score = ScorePoseFidelity(source, source_map, pred, pred_map);
    if (!score.ok()) {
      return absl::Status(score.status().code(), absl::StrFormat("%s: %s", pair.pred,
                                                                 score.status().message()));
    }
    const double n = score->frames;
    frames += n;
    mean += n * score->limb_error_mean_deg;
    p95 = std::max(p95, score->limb_error_p95_deg);
    source_up += n * score->source_upright;
    result_up += n * score->result_upright;
    floor += n * score->feet_on_floor;
    source_slide += n * score->source_contact_slide;
    for (int k = 0; k < kFidelitySegmentCount; ++k) {
      segments[k] += n * score->segment_error_mean_deg[k];
    }
    result_slide += n * score->result_contact_slide;
    nlohmann::json segments = nlohmann::json::object();
    for (int k = 0; k < kFidelitySegmentCount; ++k) {
      segments[kFidelitySegmentNames[k]] = score->segment_error_mean_deg[k];
    }
    clips.push_back({{"pred", pair.pred},
                     {"limb_error_mean_deg", score->limb_error_mean_deg},
                     {"segment_error_mean_deg", segments},
                     {"limb_error_p95_deg", score->limb_error_p95_deg},
                     {"source_upright", score->source_upright},
                     {"result_upright", score->result_upright},
                     {"feet_on_floor", score->feet_on_floor},
                     {"source_contact_slide", score->source_contact_slide},
                     {"result_contact_slide", score->result_contact_slide}});
  }
  if (cl.Switch("json")) {
    std::printf("%s\n", nlohmann::json({{"limb_error_mean_deg", mean / frames},
                                        {"limb_error_p95_deg_worst_clip", p95},
                                        {"source_upright", source_up / frames},
                                        {"result_upright", result_up / frames},
                                        {"feet_on_floor", floor / frames},
                                        {"source_contact_slide", source_slide / frames},
                                        {"result_contact_slide", result_slide / frames},
                                        {"pairs", pairs.size()},
                                        {"clips", clips}})
                             .dump()
                             .c_str());
    return absl::OkStatus();
  }
  std::printf("%zu pair(s), %.0f frames, scored against the source (no ground truth)\n",
              pairs.size(), frames);
  std::printf("  limb direction error  mean %.2f deg, 95th percentile %.2f deg (worst clip)\n",
              mean / frames, p95);
  std::printf("  upright               source %.3f, result %.3f of frames\n", source_up / frames,
              result_up / frames);
  std::printf("  feet on the floor     %.3f of the source's floor frames\n", floor / frames);
  std::printf("  contact slide         source %.3f, result %.3f leg lengths per second\n",
              source_slide / frames, result_slide / frames);
  // Which limbs are off: the three segments with the largest mean error.
  std::array<int, kFidelitySegmentCount> order;
  for (int k = 0; k < kFidelitySegmentCount; ++k) order[k] = k;
  std::sort(order.begin(), order.end(), [&](int a, int b) { return segments[a] > segments[b]; });
  std::printf("  worst segments        %s %.1f, %s %.1f, %s %.1f deg (mean)\n",
              kFidelitySegmentNames[order[0]], segments[order[0]] / frames,
              kFidelitySegmentNames[order[1]], segments[order[1]] / frames,
              kFidelitySegmentNames[order[2]], segments[order[2]] / frames);
  return absl::OkStatus();
}

}  // namespace

absl::Status RunEvalCommand(const std::vector<std::string>& args) {
  FlagSpec spec;
  spec.value_flags = {"pred", "truth", "source", "fps", "pred-animation", "truth-animation",
                      "unit"};
  spec.switch_flags = {"json", "trim"};
  spec.required = {"pred"};
  ASSIGN_OR_RETURN(const CommandLine cl, ParseCommandLine(args, spec));
  MotionReadOptions options;
  ASSIGN_OR_RETURN(options.gltf.fps, cl.GetDouble("fps", 30.0));
  if (!(options.gltf.fps > 0.0)) return absl::InvalidArgumentError("--fps must be positive");
  if (cl.Has("source") && cl.Has("truth")) {
    return absl::InvalidArgumentError("give --truth (score against ground truth) or --source "
                                      "(score against the source, no truth), not both");
  }
  if (cl.Has("source")) return RunSourceEval(cl, options);
  if (!cl.Has("truth")) {
    return absl::InvalidArgumentError(
        "eval needs --truth T (ground truth) or --source S (the clip that was retargeted)");
  }
  ASSIGN_OR_RETURN(const std::vector<FilePair> pairs, PairInputs(cl.Get("pred"), cl.Get("truth")));
  // glTF files hold several animations: a result written onto a REF that has
  // animations keeps them first, so the one to score is chosen by name or index.
  MotionReadOptions pred_options = options, truth_options = options;
  pred_options.gltf.animation = cl.Get("pred-animation");
  truth_options.gltf.animation = cl.Get("truth-animation");

  // Lengths: glTF is in metres (its specification); BVH declares no unit (the
  // shared Mixamo data is in centimetres), so --unit takes BVH as centimetres.
  const std::string unit = cl.Get("unit", "file");
  if (unit != "file" && unit != "cm" && unit != "m") {
    return absl::InvalidArgumentError(
        absl::StrFormat("--unit expects file, cm or m, got '%s'", unit));
  }
  bool any_gltf = false, any_bvh = false;

  std::vector<WindowScores> windows;
  int scored = 0;
  std::vector<std::string> skipped;
  Progress progress("retarget eval", static_cast<int>(pairs.size()));
  for (const FilePair& pair : pairs) {
    progress.Start(fs::path(pair.pred).filename().string());
    ASSIGN_OR_RETURN(Animation pred, ReadMotionFile(pair.pred, pred_options));
    ASSIGN_OR_RETURN(Animation truth, ReadMotionFile(pair.truth, truth_options));
    progress.Clear();  // the notes below, and the table, start on a clean line
    // --trim: glTF clips resampled from slightly different key times can end a
    // frame apart; score the frames both have.
    if (cl.Switch("trim") && pred.motion.frame_count() != truth.motion.frame_count()) {
      const int common = std::min(pred.motion.frame_count(), truth.motion.frame_count());
      std::fprintf(stderr, "note: %s has %d frames and %s %d; the first %d are scored (--trim)\n",
                   pair.pred.c_str(), pred.motion.frame_count(), pair.truth.c_str(),
                   truth.motion.frame_count(), common);
      TruncateFrames(&pred.motion, common);
      TruncateFrames(&truth.motion, common);
    }
    if (pred.motion.frame_count() != truth.motion.frame_count()) {
      std::fprintf(stderr, "warning: %s has %d frames but %s has %d; pair skipped\n",
                   pair.pred.c_str(), pred.motion.frame_count(), pair.truth.c_str(),
                   truth.motion.frame_count());
      skipped.push_back(pair.pred);
      continue;
    }
    ASSIGN_OR_RETURN(std::vector<WindowScores> clip_windows, ScoreAnimations(pred, truth));
    ASSIGN_OR_RETURN(const MotionFormat format, FormatOfPath(pair.truth));
    const bool gltf = format == MotionFormat::kGltf;
    (gltf ? any_gltf : any_bvh) = true;
    const double factor = unit == "cm" ? (gltf ? 100.0 : 1.0) : unit == "m" ? (gltf ? 1.0 : 0.01) : 1.0;
    if (factor != 1.0) {
      for (WindowScores& w : clip_windows) ScaleLengths(factor, &w);
    }
    windows.insert(windows.end(), clip_windows.begin(), clip_windows.end());
    ++scored;
  }
  if (windows.empty()) return absl::InvalidArgumentError("no pair could be scored");
  const ScoreSummary summary = Summarize(windows);
  // What the lengths are in, said with every result.
  std::string unit_label = unit;
  std::string unit_note;
  if (unit == "file") {
    unit_label = any_gltf && any_bvh ? "mixed" : any_gltf ? "m" : "bvh";
    unit_note = any_gltf && any_bvh
                    ? "the files' own: m for glTF, BVH as written; --unit cm converts both"
                : any_gltf ? "m (glTF); --unit cm converts"
                           : "the BVH files' own (cm for Mixamo data; BVH declares none)";
  } else {
    unit_note = unit + (unit == "cm" ? " (glTF metres x 100; BVH taken as cm)"
                                     : " (BVH taken as cm, x 0.01; glTF as is)");
  }
  if (cl.Switch("json")) {
    nlohmann::json out = {{"global_mse", MeanSeJson(summary.global_mse)},
                          {"local_mse", MeanSeJson(summary.local_mse)},
                          {"norm", MeanSeJson(summary.norm)},
                          {"skate", MeanSeJson(summary.skate)},
                          {"slide", MeanSeJson(summary.slide)},
                          {"penetration", MeanSeJson(summary.penetration)},
                          {"unit", unit_label},
                          {"windows", summary.windows},
                          {"pairs", scored},
                          {"skipped", skipped}};
    std::printf("%s\n", out.dump().c_str());
  } else {
    PrintTable(summary, scored, static_cast<int>(skipped.size()), unit_note);
  }
  return absl::OkStatus();
}

}  // namespace retarget
