#include "model/tools/chart.h"

#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/tools/drawing.h"

namespace retarget {
absl::StatusOr<ChartSpec> ParseChartSpec(const std::string& json_text) {
  const nlohmann::json j = nlohmann::json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) {
    return absl::InvalidArgumentError("chart spec is not a JSON object");
  }
  ChartSpec spec;
  if (j.contains("title")) {
    if (!j["title"].is_string()) return absl::InvalidArgumentError("chart spec: 'title' is not a string");
    spec.title = j["title"].get<std::string>();
  }
  if (!j.contains("series") || !j["series"].is_array() || j["series"].empty()) {
    return absl::InvalidArgumentError("chart spec: 'series' must be a non-empty array of names");
  }
  for (const auto& s : j["series"]) {
    if (!s.is_string()) return absl::InvalidArgumentError("chart spec: a 'series' name is not a string");
    spec.series.push_back(s.get<std::string>());
  }
  if (!j.contains("groups") || !j["groups"].is_array() || j["groups"].empty()) {
    return absl::InvalidArgumentError("chart spec: 'groups' must be a non-empty array");
  }
  for (size_t g = 0; g < j["groups"].size(); ++g) {
    const auto& group = j["groups"][g];
    if (!group.is_object() || !group.contains("label") || !group["label"].is_string() ||
        !group.contains("values") || !group["values"].is_array() ||
        group["values"].size() != spec.series.size()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "chart spec: groups[%d] needs a 'label' and %d 'values' (one per series)", g,
          spec.series.size()));
    }
    ChartSpec::Group out;
    out.label = group["label"].get<std::string>();
    for (const auto& v : group["values"]) {
      if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < 0.0) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "chart spec: groups[%d] ('%s') has a value that is not a finite number >= 0", g,
            out.label));
      }
      out.values.push_back(v.get<double>());
    }
    spec.groups.push_back(std::move(out));
  }
  if (j.contains("reference")) {
    if (!j["reference"].is_number()) {
      return absl::InvalidArgumentError("chart spec: 'reference' is not a number");
    }
    spec.reference = j["reference"].get<double>();
    spec.has_reference = true;
  }
  if (j.contains("log_scale")) {
    if (!j["log_scale"].is_boolean()) {
      return absl::InvalidArgumentError("chart spec: 'log_scale' is not true or false");
    }
    spec.log_scale = j["log_scale"].get<bool>();
  }
  if (spec.log_scale) {
    for (const ChartSpec::Group& g : spec.groups) {
      for (double v : g.values) {
        if (!(v > 0.0)) {
          return absl::InvalidArgumentError(absl::StrFormat(
              "chart spec: group '%s' has a value of 0, which a log_scale chart cannot draw",
              g.label));
        }
      }
    }
    if (spec.has_reference && !(spec.reference > 0.0)) {
      return absl::InvalidArgumentError("chart spec: a log_scale 'reference' must be > 0");
    }
  }
  return spec;
}

std::vector<double> LinearTicks(double most) {
  if (!(most > 0.0) || !std::isfinite(most)) most = 1.0;
  // The smallest round step that covers `most` in at most 6 intervals.
  const double power = std::pow(10.0, std::floor(std::log10(most / 6.0)));
  double step = 10.0 * power;
  for (const double factor : {1.0, 2.0, 5.0}) {
    if (factor * power * 6.0 >= most) {
      step = factor * power;
      break;
    }
  }
  std::vector<double> ticks = {0.0};
  // Multiples by index (no accumulated rounding), up to the first >= most.
  for (int i = 1; ticks.back() < most * (1.0 - 1e-12); ++i) ticks.push_back(step * i);
  return ticks;
}

absl::StatusOr<ChartReport> RenderChart(const ChartSpec& spec, const std::string& out_path) {
  if (absl::Status s = CheckPngPath(out_path, "chart"); !s.ok()) return s;
  const double bar = 14.0, gap = 18.0, left = 60.0, top = 50.0, plot_height = 220.0, bottom = 110.0;
  const double group_width = bar * spec.series.size() + gap;
  ChartReport report;
  // Wide enough for the bars and for the legend (about 6 px a character at 10 pt).
  double legend = left;
  for (const std::string& name : spec.series) legend += 30.0 + 6.0 * name.size();
  report.width = static_cast<int>(
      std::max({480.0, left + group_width * spec.groups.size() + 20.0, legend + 10.0}));
  report.height = static_cast<int>(top + plot_height + bottom);
  double most = spec.has_reference ? spec.reference : 0.0;
  double least = spec.has_reference ? spec.reference : std::numeric_limits<double>::infinity();
  for (const ChartSpec::Group& g : spec.groups) {
    for (double v : g.values) {
      most = std::max(most, v);
      least = std::min(least, v);
    }
  }
  if (!(most > 0.0)) most = 1.0;
  // Log scale: whole decades around the values; linear: 0 to the round tick at
  // or above the largest.
  const double low_decade = spec.log_scale ? std::floor(std::log10(least)) : 0.0;
  const double high_decade =
      spec.log_scale ? std::max(low_decade + 1.0, std::ceil(std::log10(most))) : 0.0;
  std::vector<double> tick_values;
  if (spec.log_scale) {
    for (double d = low_decade; d <= high_decade; d += 1.0) {
      tick_values.push_back(std::pow(10.0, d));
    }
  } else {
    tick_values = LinearTicks(most);
    most = tick_values.back();
  }
  const Canvas canvas = TitledCanvas(report.width, report.height, spec.title, left);
  cairo_t* cr = canvas.cr();
  // Legend.
  double lx = left;
  cairo_set_font_size(cr, 10.0);
  for (size_t s = 0; s < spec.series.size(); ++s) {
    const double* c = kPalette[s % kPaletteSize];
    cairo_set_source_rgb(cr, c[0], c[1], c[2]);
    cairo_rectangle(cr, lx, 30.0, 10.0, 10.0);
    cairo_fill(cr);
    cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
    cairo_move_to(cr, lx + 14.0, 39.0);
    cairo_show_text(cr, spec.series[s].c_str());
    cairo_text_extents_t extents;
    cairo_text_extents(cr, spec.series[s].c_str(), &extents);
    lx += 30.0 + extents.x_advance;
  }
  const double base = top + plot_height;
  auto y_of = [&](double v) {
    if (!spec.log_scale) return base - v / most * plot_height;
    return base - (std::log10(v) - low_decade) / (high_decade - low_decade) * plot_height;
  };
  // Axis with a few ticks.
  cairo_set_source_rgb(cr, 0.3, 0.3, 0.3);
  cairo_set_line_width(cr, 1.0);
  cairo_move_to(cr, left - 4.0, base);
  cairo_line_to(cr, report.width - 10.0, base);
  cairo_stroke(cr);
  for (const double v : tick_values) {
    cairo_move_to(cr, 8.0, y_of(v) + 4.0);
    cairo_show_text(cr, absl::StrFormat("%.3g", v).c_str());
    cairo_move_to(cr, left - 4.0, y_of(v));
    cairo_line_to(cr, left, y_of(v));
    cairo_stroke(cr);
  }
  for (size_t g = 0; g < spec.groups.size(); ++g) {
    const double x0 = left + g * group_width + gap / 2.0;
    for (size_t s = 0; s < spec.series.size(); ++s) {
      const double* c = kPalette[s % kPaletteSize];
      cairo_set_source_rgb(cr, c[0], c[1], c[2]);
      const double v = spec.groups[g].values[s];
      cairo_rectangle(cr, x0 + s * bar, y_of(v), bar - 2.0, base - y_of(v));
      cairo_fill(cr);
    }
    cairo_save(cr);
    cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
    cairo_move_to(cr, x0 + 2.0, base + 10.0);
    cairo_rotate(cr, M_PI / 4.0);
    cairo_set_font_size(cr, 9.0);
    cairo_show_text(cr, spec.groups[g].label.c_str());
    cairo_restore(cr);
  }
  if (spec.has_reference) {
    const double dashes[] = {5.0, 4.0};
    cairo_set_dash(cr, dashes, 2, 0.0);
    cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
    cairo_move_to(cr, left, y_of(spec.reference));
    cairo_line_to(cr, report.width - 10.0, y_of(spec.reference));
    cairo_stroke(cr);
  }
  if (absl::Status s = WritePng(canvas.surface.get(), out_path, "chart"); !s.ok()) return s;
  return report;
}

}  // namespace retarget
