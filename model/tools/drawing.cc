#include "model/tools/drawing.h"

#include <algorithm>
#include <filesystem>

#include "absl/strings/str_cat.h"

namespace retarget {

absl::Status CheckPngPath(const std::string& path, absl::string_view tool) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  if (ext != ".png") {
    return absl::InvalidArgumentError(absl::StrCat(tool, " writes PNG: '", path, "' is not .png"));
  }
  return absl::OkStatus();
}

absl::Status WritePng(cairo_surface_t* surface, const std::string& path, absl::string_view tool) {
  cairo_surface_flush(surface);
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  std::error_code ec;
  if (!dir.empty()) std::filesystem::create_directories(dir, ec);
  if (cairo_surface_write_to_png(surface, path.c_str()) != CAIRO_STATUS_SUCCESS) {
    return absl::PermissionDeniedError(absl::StrCat(tool, ": cannot write '", path, "'"));
  }
  return absl::OkStatus();
}

}  // namespace retarget
