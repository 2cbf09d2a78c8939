// `retarget preview`: clips drawn as stick figures into one PNG (Cairo), so a
// retarget can be checked without a DCC. One row per clip (source, result,
// truth), one column per chosen frame, each cell a front view (X right, Y up)
// and a side view (Z right, Y up) centred on the root, the floor drawn and the
// foot joints in contact (foot_contacts.h, on each clip) marked. With a truth,
// a bottom panel adds the result's per-joint global MSE as bars and its error
// over time as a strip (metrics.h's alignment: the first frame's roots).
// An out path ending in .webp writes an animation instead (built with libwebp):
// every frame of the shortest clip (every k-th beyond 600), each clip's row in
// front and side view, played at the first clip's frame rate.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/core/motion_io.h"

namespace retarget {

struct PreviewClip {
  std::string label;  // "source", "result", "truth"
  std::string path;
  MotionReadOptions options;
};

struct PreviewJob {
  std::vector<PreviewClip> clips;  // drawn top to bottom
  int truth = -1;                  // index into clips of the ground truth, or -1
  int result = -1;                 // the clip scored against the truth (with truth)
  std::vector<int> frames;         // explicit frames; empty = `frame_count` evenly spaced
  int frame_count = 6;
  std::string out_path;            // .png, or .webp for an animation

  absl::Status Validate() const;
};

// Where one figure landed, for tests and callers that annotate the image.
struct PreviewFigure {
  int row = 0;
  int frame = 0;
  bool side = false;  // side view (else front)
  double min_x = 0, max_x = 0, min_y = 0, max_y = 0;  // image pixels, y down
  double head_y = 0;                                  // the Head joint
  double lowest_foot_y = 0;                           // the lowest foot joint (largest y)
};

struct PreviewReport {
  bool animation = false;  // a .webp of every frame, not one PNG
  int width = 0;
  int height = 0;
  std::vector<int> frames;  // the frames drawn
  std::vector<PreviewFigure> figures;
};

// Reads the clips (mapped like `apply`), draws and writes the PNG. Errors name
// the clip; InvalidArgument for a frame outside a clip, NotFound for a file.
absl::StatusOr<PreviewReport> RenderPreview(const PreviewJob& job);

}  // namespace retarget
