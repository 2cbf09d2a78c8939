#include "model/core/body_ratios.h"

#include <algorithm>
#include <cmath>

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/core/canonical_skeleton.h"

namespace retarget {
namespace {

constexpr int kJ = kCanonicalJointCount;

glm::dvec3 Offset(const float* s, int c) { return {s[3 * c], s[3 * c + 1], s[3 * c + 2]}; }

// One side's joints.
struct Side {
  int up_leg, leg, foot, toe, arm, fore_arm, hand;
};
constexpr Side kSides[2] = {
    {kLeftUpLeg, kLeftLeg, kLeftFoot, kLeftToeBase, kLeftArm, kLeftForeArm, kLeftHand},
    {kRightUpLeg, kRightLeg, kRightFoot, kRightToeBase, kRightArm, kRightForeArm, kRightHand}};

}  // namespace

absl::StatusOr<BodyRatios> BodyRatiosFromSkeletonVector(const float* s) {
  for (int i = 0; i < 3 * kJ; ++i) {
    if (!std::isfinite(s[i])) {
      return absl::InvalidArgumentError(
          absl::StrFormat("body ratios: skeleton vector value %d (joint '%s') is not finite", i,
                          kCanonicalNames[i / 3]));
    }
  }
  // Rest world positions: offsets summed along the chain (parents come first).
  std::array<glm::dvec3, kJ> p;
  for (int c = 0; c < kJ; ++c) {
    const int parent = kCanonicalParents[c];
    p[c] = parent < 0 ? Offset(s, c) : p[parent] + Offset(s, c);
  }
  double ground = p[kLeftFoot].y;
  for (int c : {kLeftFoot, kLeftToeBase, kRightFoot, kRightToeBase}) {
    ground = std::min(ground, p[c].y);
  }
  const double hips = p[kHips].y - ground;
  if (!(hips > 0.0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "body ratios: the hips are %g above the lowest foot/toe joint in the rest pose (Y up); "
        "they must be above it",
        hips));
  }
  double thigh = 0, shin = 0, ankle = 0, foot = 0, arm = 0;
  for (const Side& side : kSides) {  // sums of both sides; halved below
    thigh += glm::length(p[side.leg] - p[side.up_leg]);
    shin += glm::length(p[side.foot] - p[side.leg]);
    ankle += p[side.foot].y - ground;
    const glm::dvec3 toe = p[side.toe] - p[side.foot];
    foot += std::hypot(toe.x, toe.z);
    arm += glm::length(p[side.fore_arm] - p[side.arm]) + glm::length(p[side.hand] - p[side.fore_arm]);
  }
  double spine = 0;
  for (int c = kNeck; c != kHips; c = kCanonicalParents[c]) spine += glm::length(Offset(s, c));
  const double leg = 0.5 * (thigh + shin);
  BodyRatios r;
  r[0] = leg / hips;
  r[1] = thigh + shin > 0.0 ? thigh / (thigh + shin) : 0.5;
  r[2] = 0.5 * ankle / hips;
  r[3] = 0.5 * foot / hips;
  r[4] = spine / hips;
  r[5] = 0.5 * arm / hips;
  r[6] = glm::length(p[kLeftUpLeg] - p[kRightUpLeg]) / hips;
  return r;
}

double BodyRatioDistance(const BodyRatios& a, const BodyRatios& b) {
  double sum = 0.0;
  for (int i = 0; i < kBodyRatioCount; ++i) sum += (a[i] - b[i]) * (a[i] - b[i]);
  return std::sqrt(sum);
}

absl::StatusOr<BodySpan> SpanOf(const std::vector<BodyRatios>& bodies) {
  if (bodies.empty()) return absl::InvalidArgumentError("body span: no training bodies");
  BodySpan span{bodies[0], bodies[0]};
  for (const BodyRatios& b : bodies) {
    for (int i = 0; i < kBodyRatioCount; ++i) {
      span.min[i] = std::min(span.min[i], b[i]);
      span.max[i] = std::max(span.max[i], b[i]);
    }
  }
  return span;
}

namespace {
// Ratio i's distance outside the span as a fraction of the span's mid value.
double OutsideFraction(const BodySpan& span, const BodyRatios& body, int i) {
  const double mid = std::max(0.5 * (span.min[i] + span.max[i]), 1e-9);
  return std::max({0.0, span.min[i] - body[i], body[i] - span.max[i]}) / mid;
}
}  // namespace

double OutsideSpan(const BodySpan& span, const BodyRatios& body) {
  double outside = 0.0;
  for (int i = 0; i < kBodyRatioCount; ++i) {
    outside = std::max(outside, OutsideFraction(span, body, i));
  }
  return outside;
}

double TrustFromOutside(double outside, double inside, double beyond) {
  if (!(outside > inside)) return 1.0;
  if (!(outside < beyond)) return 0.0;
  const double x = (outside - inside) / (beyond - inside);
  return 1.0 - x * x * (3.0 - 2.0 * x);
}

std::string DescribeOutside(const BodySpan& span, const BodyRatios& body) {
  std::string out;
  for (int i = 0; i < kBodyRatioCount; ++i) {
    if (OutsideFraction(span, body, i) <= 0.0) continue;
    absl::StrAppend(&out, out.empty() ? "" : ", ",
                    absl::StrFormat("%s %.3f [%.3f, %.3f]", kBodyRatioNames[i], body[i],
                                    span.min[i], span.max[i]));
  }
  return out;
}

}  // namespace retarget
