// A body's proportions as a few dimensionless numbers, and how far a body lies
// outside the bodies a model was trained on.
//
// Copy (model/core/copy_retarget.h) is exact between bodies that differ only in
// size: it scales the root by the hip-height ratio and copies rotations. What a
// learned correction can add depends on how the proportions differ, so the
// learned model sees a body through these ratios, each over the rest hip height
// above the lowest foot/toe joint (copy's own scale), from the skeleton vector s
// (model/core/features.h, rest offsets per canonical joint):
//   leg        thigh + shin length (LeftUpLeg->LeftLeg->LeftFoot, mean of both sides)
//   thigh      thigh / (thigh + shin)
//   ankle      rest height of the ankles above the ground (mean of both sides)
//   foot       horizontal ankle -> toe length (mean of both sides)
//   spine      Hips -> Neck length along the chain
//   arm        upper arm + forearm (LeftArm->LeftForeArm->LeftHand, mean of both sides)
//   hip_width  LeftUpLeg <-> RightUpLeg distance
// "thigh" is already dimensionless (its own ratio, not over the hip height).
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace retarget {

inline constexpr int kBodyRatioCount = 7;
inline constexpr std::array<std::string_view, kBodyRatioCount> kBodyRatioNames = {
    "leg", "thigh", "ankle", "foot", "spine", "arm", "hip_width"};

using BodyRatios = std::array<double, kBodyRatioCount>;

// From a skeleton vector (66 values). InvalidArgument when its hips are not
// above its feet (copy's rule has no scale then) or a value is not finite.
absl::StatusOr<BodyRatios> BodyRatiosFromSkeletonVector(const float* s);

// Euclidean distance between two bodies' ratios (0 for bodies of the same
// proportions at any size).
double BodyRatioDistance(const BodyRatios& a, const BodyRatios& b);

// The range of each ratio over a model's training bodies.
struct BodySpan {
  BodyRatios min{};
  BodyRatios max{};
};
// InvalidArgument when `bodies` is empty.
absl::StatusOr<BodySpan> SpanOf(const std::vector<BodyRatios>& bodies);

// How far `body` lies outside `span`: the largest, over the ratios, distance
// outside [min, max] as a fraction of the span's mid value (0 inside; 0.1 = one
// ratio is 10 % of its size beyond the training range).
double OutsideSpan(const BodySpan& span, const BodyRatios& body);

// The trust region's rule: 1 for `outside` <= inside, 0 for >= beyond, a
// smoothstep between (continuous, with zero slope at both ends).
double TrustFromOutside(double outside, double inside, double beyond);

// A learned model's trust region: the span of its training bodies and the rule
// above. A correction is scaled by the trust of the pair (the smaller of the
// source's and the target's), so far outside the span the model is copy.
struct TrustRegion {
  BodySpan span;
  double inside = 0.0;
  double beyond = 0.1;
  double Trust(const BodyRatios& body) const {
    return TrustFromOutside(OutsideSpan(span, body), inside, beyond);
  }
};

// "leg 0.93 [0.88, 0.97], ankle 0.31 [0.10, 0.17] ..." for the ratios of
// `body` outside `span` (empty when none is): what a message names.
std::string DescribeOutside(const BodySpan& span, const BodyRatios& body);

}  // namespace retarget
