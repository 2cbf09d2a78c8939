// `retarget chart`: grouped bars from a small JSON spec into a PNG (Cairo), so
// the docs' tables get pictures made by the project's own tools:
//   {"title": "...", "series": ["skate on/off", "local MSE on/off"],
//    "groups": [{"label": "Aj -> Kaya", "values": [0.52, 1.21]}, ...],
//    "reference": 1.0}
// One bar per series in each group; "reference" (optional) draws a dashed line
// (e.g. 1 = no change); "log_scale": true (optional) draws the values on a
// logarithmic axis of whole decades (latencies from 1 ms to seconds), where
// every value must be > 0.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace retarget {

struct ChartSpec {
  std::string title;
  std::vector<std::string> series;
  struct Group {
    std::string label;
    std::vector<double> values;  // one per series
  };
  std::vector<Group> groups;
  double reference = 0.0;
  bool has_reference = false;
  bool log_scale = false;
};

// Parses the JSON above; InvalidArgument naming the field that is wrong.
absl::StatusOr<ChartSpec> ParseChartSpec(const std::string& json_text);

struct ChartReport {
  int width = 0;
  int height = 0;
};

// The linear axis's ticks for values up to `most` (> 0): 0 and multiples of a
// round step (1, 2 or 5 times a power of ten) up to the first at or above
// `most`, 3 to 6 intervals, so the labels read 0, 2, 4, 6 and not quarters of
// the largest value.
std::vector<double> LinearTicks(double most);

// Draws and writes `out_path` (.png).
absl::StatusOr<ChartReport> RenderChart(const ChartSpec& spec, const std::string& out_path);

}  // namespace retarget
