// Window cutting for dataset.h, in its own file so that users of the window
// rules alone do not pull in the BVH reader and joint mapping.
#include "model/core/dataset.h"

namespace retarget {

std::vector<WindowRange> TrainingWindowRanges(int frame_count, int window, int stride) {
  std::vector<WindowRange> ranges;
  if (window <= 0 || stride <= 0 || frame_count < window) return ranges;
  int start = 0;
  for (; start + window <= frame_count; start += stride) ranges.push_back({start, window});
  if (ranges.back().start + window < frame_count) {
    ranges.push_back({frame_count - window, window});
  }
  return ranges;
}

std::vector<WindowRange> TestWindowRanges(int frame_count, int window) {
  std::vector<WindowRange> ranges;
  if (frame_count <= 0 || window <= 0) return ranges;
  if (frame_count <= window) return {{0, frame_count}};
  int start = 0;
  for (; start + window <= frame_count; start += window) ranges.push_back({start, window});
  if (start < frame_count) ranges.push_back({frame_count - window, window});
  return ranges;
}

std::vector<ClipWindow> TrainingWindows(const Dataset& dataset) {
  std::vector<ClipWindow> windows;
  for (size_t i = 0; i < dataset.clips.size(); ++i) {
    for (const WindowRange& r : TrainingWindowRanges(
             dataset.clips[i].frame_count, dataset.spec.train_window, dataset.spec.train_stride)) {
      windows.push_back({static_cast<int>(i), r});
    }
  }
  return windows;
}

std::vector<ClipWindow> TestWindows(const Dataset& dataset) {
  std::vector<ClipWindow> windows;
  for (size_t i = 0; i < dataset.clips.size(); ++i) {
    for (const WindowRange& r :
         TestWindowRanges(dataset.clips[i].frame_count, dataset.spec.test_window)) {
      windows.push_back({static_cast<int>(i), r});
    }
  }
  return windows;
}

}  // namespace retarget
