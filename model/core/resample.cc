#include "model/core/resample.h"

#include <cmath>

#include <glm/gtc/quaternion.hpp>

#include "absl/strings/str_format.h"

namespace retarget {

absl::StatusOr<Motion> ResampleMotion(const Motion& motion, double fps) {
  if (!(std::isfinite(fps) && fps > 0.0)) {
    return absl::InvalidArgumentError(absl::StrFormat("ResampleMotion: target fps %g", fps));
  }
  if (!(std::isfinite(motion.fps) && motion.fps > 0.0)) {
    return absl::InvalidArgumentError(absl::StrFormat("ResampleMotion: source fps %g", motion.fps));
  }
  const int n = motion.frame_count();
  const int joints = motion.joint_count;
  Motion out;
  out.fps = fps;
  out.joint_count = joints;
  if (n == 0) return out;
  double ratio = motion.fps / fps;  // source frames per output frame
  // BVH frame times are written rounded (0.016667 s -> 59.9988 fps): a ratio
  // within 1e-4 of a whole number is taken as that number, so 60 -> 30 fps
  // picks every second frame exactly instead of drifting.
  const double whole = std::round(ratio);
  if (whole >= 1.0 && std::abs(ratio - whole) < 1e-4 * whole) ratio = whole;
  const int count = static_cast<int>(std::floor((n - 1) / ratio + 1e-9)) + 1;
  const bool has_scales = !motion.scales.empty();
  out.translations.reserve(static_cast<size_t>(count) * joints);
  out.rotations.reserve(static_cast<size_t>(count) * joints);
  if (has_scales) out.scales.reserve(static_cast<size_t>(count) * joints);
  for (int k = 0; k < count; ++k) {
    const double t = k * ratio;
    int i0 = static_cast<int>(std::floor(t + 1e-9));
    double a = t - i0;
    if (a < 1e-9) a = 0.0;
    if (i0 >= n - 1) {
      i0 = n - 1;
      a = 0.0;
    }
    const size_t b0 = static_cast<size_t>(i0) * joints;
    const size_t b1 = a == 0.0 ? b0 : b0 + joints;
    for (int j = 0; j < joints; ++j) {
      if (a == 0.0) {
        out.translations.push_back(motion.translations[b0 + j]);
        out.rotations.push_back(motion.rotations[b0 + j]);
        if (has_scales) out.scales.push_back(motion.scales[b0 + j]);
      } else {
        out.translations.push_back(
            glm::mix(motion.translations[b0 + j], motion.translations[b1 + j], a));
        out.rotations.push_back(glm::slerp(motion.rotations[b0 + j], motion.rotations[b1 + j], a));
        if (has_scales) {
          out.scales.push_back(glm::mix(motion.scales[b0 + j], motion.scales[b1 + j], a));
        }
      }
    }
  }
  return out;
}

}  // namespace retarget
