// An animated WebP written frame by frame from Cairo surfaces (libwebp's
// WebPAnimEncoder, lossy at quality 80). Used by `retarget preview --out CLIP.webp`.
#pragma once

#include <cairo.h>

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace retarget {

class WebpAnimation {
 public:
  // Frames of width x height pixels; InvalidArgument when not positive.
  static absl::StatusOr<std::unique_ptr<WebpAnimation>> Create(int width, int height);
  ~WebpAnimation();

  // Adds `surface` (an RGB24 image of the animation's size) shown from
  // `timestamp_ms` until the next frame's.
  absl::Status Add(cairo_surface_t* surface, int timestamp_ms);
  // Assembles the frames (the last one shown until `end_ms`) and writes them
  // to `path`; PermissionDenied naming the path when it cannot be written.
  absl::Status Write(int end_ms, const std::string& path);

  int frames() const { return frames_; }

 private:
  WebpAnimation() = default;
  struct Encoder;
  std::unique_ptr<Encoder> encoder_;
  int width_ = 0, height_ = 0, frames_ = 0;
};

}  // namespace retarget
