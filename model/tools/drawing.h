// What the Cairo tools (`retarget preview`, `retarget chart`) share: one
// palette, and how a PNG path is checked and written.
#pragma once

#include <cairo.h>

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace retarget {

// Blue, orange, green, purple, grey (RGB, 0-1).
inline constexpr double kPalette[][3] = {{0.15, 0.35, 0.75}, {0.90, 0.45, 0.10},
                                         {0.15, 0.60, 0.25}, {0.55, 0.25, 0.65},
                                         {0.60, 0.60, 0.60}};
inline constexpr int kPaletteSize = 5;

// A white RGB24 image with `title` in 13 pt sans-serif at (title_x, 20), the
// pen left at its colour and face: how `chart` and `curves` begin.
struct Canvas {
  std::unique_ptr<cairo_surface_t, void (*)(cairo_surface_t*)> surface{nullptr,
                                                                       cairo_surface_destroy};
  std::unique_ptr<cairo_t, void (*)(cairo_t*)> context{nullptr, cairo_destroy};
  cairo_t* cr() const { return context.get(); }
};
Canvas TitledCanvas(int width, int height, const std::string& title, double title_x);

// White, the text face chosen (sans-serif) and the pen dark: how a page starts.
void ClearPage(cairo_t* cr);

// Whether `path`'s extension is `extension` (".png"), in any case.
bool HasExtension(const std::string& path, absl::string_view extension);

// InvalidArgument unless `path` ends in .png (any case); `tool` names the caller.
absl::Status CheckPngPath(const std::string& path, absl::string_view tool);

// Creates the folder `path` is to be written into, when it has one and it is
// missing (errors show when the file is written).
void CreateParentFolder(const std::string& path);

// Writes `surface` to `path` (creating its folder); PermissionDenied naming the
// path when it cannot.
absl::Status WritePng(cairo_surface_t* surface, const std::string& path, absl::string_view tool);

}  // namespace retarget
