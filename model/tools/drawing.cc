#include "model/tools/drawing.h"

#include <filesystem>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace retarget {

void ClearPage(cairo_t* cr) {
  cairo_set_source_rgb(cr, 1.0, 1.0, 1.0);
  cairo_paint(cr);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
}

bool HasExtension(const std::string& path, absl::string_view extension) {
  return absl::EqualsIgnoreCase(std::filesystem::path(path).extension().string(), extension);
}

absl::Status CheckPngPath(const std::string& path, absl::string_view tool) {
  if (!HasExtension(path, ".png")) {
    return absl::InvalidArgumentError(absl::StrCat(tool, " writes PNG: '", path, "' is not .png"));
  }
  return absl::OkStatus();
}

void CreateParentFolder(const std::string& path) {
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  std::error_code ignored;
  if (!dir.empty()) std::filesystem::create_directories(dir, ignored);
}

absl::Status WritePng(cairo_surface_t* surface, const std::string& path, absl::string_view tool) {
  cairo_surface_flush(surface);
  CreateParentFolder(path);
  if (cairo_surface_write_to_png(surface, path.c_str()) != CAIRO_STATUS_SUCCESS) {
    return absl::PermissionDeniedError(absl::StrCat(tool, ": cannot write '", path, "'"));
  }
  return absl::OkStatus();
}

Canvas TitledCanvas(int width, int height, const std::string& title, double title_x) {
  Canvas canvas;
  canvas.surface.reset(cairo_image_surface_create(CAIRO_FORMAT_RGB24, width, height));
  canvas.context.reset(cairo_create(canvas.surface.get()));
  cairo_t* cr = canvas.cr();
  ClearPage(cr);
  cairo_set_font_size(cr, 13.0);
  cairo_move_to(cr, title_x, 20.0);
  cairo_show_text(cr, title.c_str());
  return canvas;
}

}  // namespace retarget
