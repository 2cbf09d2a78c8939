#include "model/tools/curves.h"

#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <memory>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/tools/drawing.h"

namespace retarget {
namespace {

// Log fields that are not loss terms.
const std::set<std::string>& NotTerms() {
  static const std::set<std::string> keys = {"step",        "time",        "elapsed_s",
                                             "steps_per_s", "validation",  "checkpoint",
                                             "fake_score",  "same_fraction",
                                             "discriminator_updated", "learning_rate"};
  return keys;
}

bool AnyPositive(const CurvePoints& points) {
  return std::any_of(points.begin(), points.end(), [](const auto& p) { return p.second > 0.0; });
}

}  // namespace

absl::StatusOr<TrainLog> ParseTrainLog(const std::string& text, const std::string& source) {
  TrainLog log;
  std::istringstream in(text);
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const nlohmann::json j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded() || !j.is_object() || !j.contains("step") || !j["step"].is_number()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s:%d: not a training log line (a JSON object with a numeric \"step\")", source,
          number));
    }
    const double step = j["step"].get<double>();
    if (j.contains("validation")) {
      const nlohmann::json& v = j["validation"];
      if (v.is_object() && v.contains("position_mse") && v["position_mse"].is_number()) {
        log.validation_position_mse.emplace_back(step, v["position_mse"].get<double>());
      }
      continue;
    }
    for (auto it = j.begin(); it != j.end(); ++it) {
      if (NotTerms().count(it.key()) || !it.value().is_number()) continue;
      log.terms[it.key()].emplace_back(step, it.value().get<double>());
    }
  }
  return log;
}

absl::StatusOr<TrainLog> ReadTrainLog(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("training log '", path, "' cannot be read"));
  std::ostringstream text;
  text << in.rdbuf();
  return ParseTrainLog(text.str(), path);
}

std::vector<CurvePanel> LearningCurvePanels(const std::vector<TrainLog>& logs,
                                            const std::vector<std::string>& labels) {
  CurvePanel losses{"training loss (unweighted terms, mean per log interval)", {}};
  CurvePanel validation{"validation position MSE (raw units)", {}};
  for (size_t i = 0; i < logs.size(); ++i) {
    const std::string& label = labels[i];
    if (logs.size() == 1) {
      for (const auto& [name, points] : logs[i].terms) {
        if (AnyPositive(points)) losses.series.push_back({name, points});
      }
    } else {
      losses.title = "training loss (total, mean per log interval)";
      auto total = logs[i].terms.find("total");
      if (total != logs[i].terms.end()) losses.series.push_back({label, total->second});
    }
    validation.series.push_back({label, logs[i].validation_position_mse});
  }
  return {losses, validation};
}

absl::StatusOr<CurvesReport> RenderCurves(const std::vector<CurvePanel>& panels,
                                          const std::string& title, const std::string& out_path) {
  if (absl::Status s = CheckPngPath(out_path, "curves"); !s.ok()) return s;
  // The legend column fits the longest label (about 6 px a character at 9 pt).
  size_t longest = 0;
  for (const CurvePanel& panel : panels) {
    for (const CurveSeries& s : panel.series) longest = std::max(longest, s.label.size());
  }
  const double left = 70.0, right = std::max(170.0, 50.0 + 6.0 * longest), top = 40.0,
               panel_height = 220.0, panel_gap = 60.0;
  const double plot_width = 520.0;
  CurvesReport report;
  report.width = static_cast<int>(left + plot_width + right);
  report.height = static_cast<int>(top + panels.size() * (panel_height + panel_gap));
  // Step range over every panel: the panels share the x axis.
  double x_min = INFINITY, x_max = -INFINITY;
  bool any = false;
  for (const CurvePanel& panel : panels) {
    for (const CurveSeries& s : panel.series) {
      for (const auto& [x, y] : s.points) {
        if (!(y > 0.0) || !std::isfinite(y)) continue;
        x_min = std::min(x_min, x);
        x_max = std::max(x_max, x);
        any = true;
      }
    }
  }
  if (!any) return absl::InvalidArgumentError("curves: nothing to draw (no positive value)");
  if (x_max <= x_min) x_max = x_min + 1.0;
  const Canvas canvas = TitledCanvas(report.width, report.height, title, left);
  cairo_t* cr = canvas.cr();
  auto x_of = [&](double x) { return left + (x - x_min) / (x_max - x_min) * plot_width; };
  for (size_t p = 0; p < panels.size(); ++p) {
    const CurvePanel& panel = panels[p];
    const double panel_top = top + p * (panel_height + panel_gap) + 20.0;
    const double base = panel_top + panel_height;
    double lo = INFINITY, hi = -INFINITY;
    for (const CurveSeries& s : panel.series) {
      for (const auto& [x, y] : s.points) {
        if (y > 0.0 && std::isfinite(y)) {
          lo = std::min(lo, y);
          hi = std::max(hi, y);
        }
      }
    }
    cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
    cairo_set_font_size(cr, 11.0);
    cairo_move_to(cr, left, panel_top - 8.0);
    cairo_show_text(cr, panel.title.c_str());
    cairo_set_source_rgb(cr, 0.3, 0.3, 0.3);
    cairo_set_line_width(cr, 1.0);
    cairo_rectangle(cr, left, panel_top, plot_width, panel_height);
    cairo_stroke(cr);
    if (!(lo <= hi)) continue;  // an empty panel keeps its frame
    // Whole decades around the data.
    const double d_lo = std::floor(std::log10(lo)), d_hi = std::max(d_lo + 1, std::ceil(std::log10(hi)));
    auto y_of = [&](double y) {
      return base - (std::log10(y) - d_lo) / (d_hi - d_lo) * panel_height;
    };
    cairo_set_font_size(cr, 9.0);
    const int decade_step = std::max(1, static_cast<int>((d_hi - d_lo) / 6));
    for (double d = d_lo; d <= d_hi; d += decade_step) {
      cairo_set_source_rgb(cr, 0.85, 0.85, 0.85);
      cairo_move_to(cr, left, y_of(std::pow(10.0, d)));
      cairo_line_to(cr, left + plot_width, y_of(std::pow(10.0, d)));
      cairo_stroke(cr);
      cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
      cairo_move_to(cr, 10.0, y_of(std::pow(10.0, d)) + 3.0);
      cairo_show_text(cr, absl::StrFormat("%g", std::pow(10.0, d)).c_str());
    }
    for (int t = 0; t <= 4; ++t) {
      const double x = x_min + (x_max - x_min) * t / 4.0;
      cairo_move_to(cr, x_of(x) - 10.0, base + 14.0);
      cairo_show_text(cr, absl::StrFormat("%.0f", x).c_str());
    }
    cairo_move_to(cr, left + plot_width - 30.0, base + 28.0);
    cairo_show_text(cr, "step");
    double legend_y = panel_top + 10.0;
    for (size_t s = 0; s < panel.series.size(); ++s) {
      const CurveSeries& series = panel.series[s];
      if (!AnyPositive(series.points)) continue;
      const double* c = kPalette[s % kPaletteSize];
      // Past the palette, dashes tell the series apart.
      const double dashes[] = {6.0, 3.0};
      cairo_set_dash(cr, dashes, s >= static_cast<size_t>(kPaletteSize) ? 2 : 0, 0.0);
      cairo_set_source_rgb(cr, c[0], c[1], c[2]);
      cairo_set_line_width(cr, 1.5);
      bool pen_down = false;
      for (const auto& [x, y] : series.points) {
        if (!(y > 0.0) || !std::isfinite(y)) {
          pen_down = false;
          continue;
        }
        if (pen_down) {
          cairo_line_to(cr, x_of(x), y_of(y));
        } else {
          cairo_move_to(cr, x_of(x), y_of(y));
          pen_down = true;
        }
      }
      if (series.points.size() == 1) {
        cairo_arc(cr, x_of(series.points[0].first), y_of(series.points[0].second), 2.5, 0,
                  2 * M_PI);
        cairo_fill(cr);
      }
      cairo_stroke(cr);
      cairo_move_to(cr, left + plot_width + 10.0, legend_y);
      cairo_line_to(cr, left + plot_width + 30.0, legend_y);
      cairo_stroke(cr);
      cairo_set_dash(cr, nullptr, 0, 0.0);
      cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
      cairo_move_to(cr, left + plot_width + 35.0, legend_y + 3.0);
      cairo_show_text(cr, series.label.c_str());
      legend_y += 14.0;
      ++report.lines;
    }
  }
  if (absl::Status s = WritePng(canvas.surface.get(), out_path, "curves"); !s.ok()) return s;
  return report;
}

}  // namespace retarget
