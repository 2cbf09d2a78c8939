// How faithfully a result carries its source's pose, without ground truth: a
// score a user can run on their own capture (`retarget eval --source S
// --pred P`).
//   limb direction error: the angle between each of 12 body segments' world
//     directions in the source and in the result (thigh, shin and foot of
//     each leg, upper arm and forearm of each arm, hips to neck, neck to
//     head), after the one constant rotation that best maps the source's
//     world frame onto the result's (the two files may use other axes);
//     mean and 95th percentile over every segment of every frame;
//   upright: the share of frames whose head is above the hips along each
//     file's up axis (reference_pose.h), for the source and the result;
//   feet on the floor: of the frames where a source foot is on its floor (the
//     lowest foot or toe within 10 % of the leg length of the clip's 5th
//     percentile), the share where the result's is on its own floor
//     (ReferencePose::floor: its reference or first standing frame's) by the
//     same rule;
//   contact slide: over the frames where a source foot is planted (on its
//     floor and moving along it under half a leg length per second), the
//     mean speed along the floor of the same foot in the source and in the
//     result, in leg lengths per second.
#pragma once

#include <array>

#include "absl/status/statusor.h"
#include "model/core/animation.h"
#include "model/core/joint_map.h"

namespace retarget {

// The 12 body segments the limb direction error compares, by name.
inline constexpr int kFidelitySegmentCount = 12;
extern const std::array<const char*, kFidelitySegmentCount> kFidelitySegmentNames;

struct PoseFidelity {
  int frames = 0;
  double limb_error_mean_deg = 0.0;
  double limb_error_p95_deg = 0.0;
  // The mean per segment (kFidelitySegmentNames): which limb is off.
  std::array<double, kFidelitySegmentCount> segment_error_mean_deg{};
  double source_upright = 0.0;  // share of frames, 0..1
  double result_upright = 0.0;
  double feet_on_floor = 1.0;  // share of the source's floor frames (1 when it has none)
  double source_contact_slide = 0.0;  // leg lengths per second
  double result_contact_slide = 0.0;
};

// InvalidArgument when the frame counts differ, a map does not fit, or a
// skeleton has no reference pose (FindReferencePose).
absl::StatusOr<PoseFidelity> ScorePoseFidelity(const Animation& source, const JointMap& source_map,
                                               const Animation& result,
                                               const JointMap& result_map);

}  // namespace retarget
