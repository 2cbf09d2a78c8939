// `retarget curves`: learning curves of training runs into a PNG (Cairo), from
// the trainer's MODELS_DIR/<name>/train_log.jsonl (model/train/trainer.h):
//   retarget curves --log A/train_log.jsonl[,B/train_log.jsonl...]
//                   [--labels a,b] [--title T] --out OUT.png
// Two panels, log-scale y against the training step: the loss terms (one log:
// every term that is ever non-zero; several logs: each log's total) and the
// validation position MSE at each checkpoint (one line per log).
#pragma once

#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"

namespace retarget {

// (step, value) points of one quantity.
using CurvePoints = std::vector<std::pair<double, double>>;

struct TrainLog {
  std::map<std::string, CurvePoints> terms;  // loss term -> per log interval means
  CurvePoints validation_position_mse;        // at each checkpoint
};

// Parses train_log.jsonl text; `source` labels errors. InvalidArgument naming
// the line for a line that is not a JSON object with a numeric "step". Keys that
// are not loss terms (time, elapsed_s, steps_per_s, discriminator_updated,
// same_fraction, fake_score) are left out of `terms`.
absl::StatusOr<TrainLog> ParseTrainLog(const std::string& text, const std::string& source);
// Reads the file; NotFound naming it when it cannot be opened.
absl::StatusOr<TrainLog> ReadTrainLog(const std::string& path);

struct CurveSeries {
  std::string label;
  CurvePoints points;
};
struct CurvePanel {
  std::string title;
  std::vector<CurveSeries> series;
};

// The panels of `logs` (labels[i] names logs[i]) as the header describes.
std::vector<CurvePanel> LearningCurvePanels(const std::vector<TrainLog>& logs,
                                            const std::vector<std::string>& labels);

struct CurvesReport {
  int width = 0;
  int height = 0;
  int lines = 0;  // series drawn (with at least one positive point)
};

// Draws the panels one above the other and writes `out_path` (.png).
// Non-positive values cannot be drawn on a log scale and are skipped.
// InvalidArgument when no panel has a positive point.
absl::StatusOr<CurvesReport> RenderCurves(const std::vector<CurvePanel>& panels,
                                          const std::string& title, const std::string& out_path);

}  // namespace retarget
