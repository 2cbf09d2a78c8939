#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "model/core/status_macros.h"
#include "model/tools/command_line.h"
#include "model/tools/commands.h"
#include "model/tools/chart.h"
#include "model/tools/curves.h"
#include "model/tools/preview.h"

namespace retarget {

absl::Status RunPreviewCommand(const std::vector<std::string>& args) {
  FlagSpec spec;
  spec.value_flags = {"out",    "source", "result", "truth", "frames", "fps", "source-animation",
                      "result-animation", "truth-animation"};
  spec.required = {"out"};
  ASSIGN_OR_RETURN(const CommandLine cl, ParseCommandLine(args, spec));
  PreviewJob job;
  job.out_path = cl.Get("out");
  ASSIGN_OR_RETURN(const double fps, cl.GetDouble("fps", 30.0));
  if (!(fps > 0.0)) return absl::InvalidArgumentError("--fps must be positive");
  for (const char* label : {"source", "result", "truth"}) {
    if (!cl.Has(label)) continue;
    PreviewClip clip;
    clip.label = label;
    clip.path = cl.Get(label);
    clip.options.gltf.fps = fps;
    clip.options.gltf.animation = cl.Get(absl::StrCat(label, "-animation"));
    if (std::string(label) == "truth") job.truth = static_cast<int>(job.clips.size());
    if (std::string(label) == "result") job.result = static_cast<int>(job.clips.size());
    job.clips.push_back(clip);
  }
  if (job.clips.empty()) {
    return absl::InvalidArgumentError("preview needs at least one of --source, --result, --truth");
  }
  if (job.truth < 0 || job.result < 0) job.truth = job.result = -1;  // nothing to score: draw
  const std::string frames = cl.Get("frames", "6");
  if (frames.find(',') == std::string::npos) {
    if (!absl::SimpleAtoi(frames, &job.frame_count)) {
      return absl::InvalidArgumentError(
          absl::StrCat("--frames expects a count or a list a,b,c, got '", frames, "'"));
    }
  } else {
    for (const absl::string_view part : absl::StrSplit(frames, ',')) {
      int f = 0;
      if (!absl::SimpleAtoi(part, &f)) {
        return absl::InvalidArgumentError(
            absl::StrCat("--frames expects a count or a list a,b,c, got '", frames, "'"));
      }
      job.frames.push_back(f);
    }
  }
  ASSIGN_OR_RETURN(const PreviewReport report, RenderPreview(job));
  std::printf("wrote %s: %d x %d, %zu clips at frames", job.out_path.c_str(), report.width,
              report.height, job.clips.size());
  if (report.animation) {
    std::printf(" %d to %d (%zu frames)", report.frames.front(), report.frames.back(),
                report.frames.size());
  } else {
    for (const int f : report.frames) std::printf(" %d", f);
  }
  std::printf("\n");
  return absl::OkStatus();
}

absl::Status RunChartCommand(const std::vector<std::string>& args) {
  FlagSpec spec;
  spec.value_flags = {"spec", "out"};
  spec.required = {"spec", "out"};
  ASSIGN_OR_RETURN(const CommandLine cl, ParseCommandLine(args, spec));
  std::ifstream in(cl.Get("spec"));
  if (!in) return absl::NotFoundError(absl::StrCat("chart spec '", cl.Get("spec"), "' cannot be read"));
  std::ostringstream text;
  text << in.rdbuf();
  absl::StatusOr<ChartSpec> chart = ParseChartSpec(text.str());
  if (!chart.ok()) {
    return absl::Status(chart.status().code(),
                        absl::StrCat(cl.Get("spec"), ": ", chart.status().message()));
  }
  ASSIGN_OR_RETURN(const ChartReport report, RenderChart(*chart, cl.Get("out")));
  std::printf("wrote %s: %d x %d, %zu groups of %zu bars\n", cl.Get("out").c_str(), report.width,
              report.height, chart->groups.size(), chart->series.size());
  return absl::OkStatus();
}

absl::Status RunCurvesCommand(const std::vector<std::string>& args) {
  FlagSpec spec;
  spec.value_flags = {"log", "labels", "title", "out"};
  spec.required = {"log", "out"};
  ASSIGN_OR_RETURN(const CommandLine cl, ParseCommandLine(args, spec));
  const std::vector<std::string> paths = absl::StrSplit(cl.Get("log"), ',', absl::SkipEmpty());
  std::vector<std::string> labels;
  if (cl.Has("labels")) {
    labels = absl::StrSplit(cl.Get("labels"), ',');
    if (labels.size() != paths.size()) {
      return absl::InvalidArgumentError(absl::StrCat("--labels names ", labels.size(),
                                                     " runs but --log has ", paths.size()));
    }
  }
  std::vector<TrainLog> logs;
  for (size_t i = 0; i < paths.size(); ++i) {
    ASSIGN_OR_RETURN(TrainLog log, ReadTrainLog(paths[i]));
    logs.push_back(std::move(log));
    // Unlabelled: the model folder's name (MODELS_DIR/<name>/train_log.jsonl).
    if (!cl.Has("labels")) {
      const std::string folder = std::filesystem::path(paths[i]).parent_path().filename().string();
      labels.push_back(folder.empty() ? paths[i] : folder);
    }
  }
  if (logs.empty()) return absl::InvalidArgumentError("--log names no file");
  const std::string title = cl.Get("title", "learning curves");
  ASSIGN_OR_RETURN(const CurvesReport report,
                   RenderCurves(LearningCurvePanels(logs, labels), title, cl.Get("out")));
  std::printf("wrote %s: %d x %d, %d lines from %zu logs\n", cl.Get("out").c_str(), report.width,
              report.height, report.lines, logs.size());
  return absl::OkStatus();
}

}  // namespace retarget
