// Resampling a Motion to another frame rate.
#pragma once

#include "absl/status/statusor.h"
#include "model/core/motion.h"

namespace retarget {

// The motion at `fps`: output frame k samples source time k / fps, for every k
// with k / fps <= (n - 1) / motion.fps, so the clip keeps its first frame and
// never extrapolates past its last; n frames at 60 fps become
// floor((n - 1) / 2) + 1 at 30 fps (every second frame, copied exactly).
// Translations and scales are interpolated linearly, rotations by slerp along
// the shorter arc; sample times that land on a source frame copy it exactly.
// A rate ratio within 1e-4 (relative) of a whole number is snapped to it, since
// BVH stores rounded frame times (Mixamo's 0.016667 s is 59.9988 fps).
// InvalidArgument for a non-positive or non-finite fps (either side).
absl::StatusOr<Motion> ResampleMotion(const Motion& motion, double fps);

}  // namespace retarget
