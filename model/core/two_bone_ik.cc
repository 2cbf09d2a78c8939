#include "model/core/two_bone_ik.h"

#include <algorithm>
#include <cmath>

#include <glm/geometric.hpp>

namespace retarget {
namespace {

// `v` without its component along unit `u`.
glm::dvec3 Perpendicular(const glm::dvec3& v, const glm::dvec3& u) { return v - u * glm::dot(v, u); }

}  // namespace

glm::dquat RotationBetween(const glm::dvec3& from, const glm::dvec3& to) {
  const double from_length = glm::length(from);
  const double to_length = glm::length(to);
  if (!(from_length > 0.0) || !(to_length > 0.0)) return glm::dquat(1.0, 0.0, 0.0, 0.0);
  const glm::dvec3 a = from / from_length;
  const glm::dvec3 b = to / to_length;
  const double cos_angle = glm::dot(a, b);
  if (cos_angle < -1.0 + 1e-12) {
    // Opposite: half a turn about any axis perpendicular to `a`.
    glm::dvec3 axis = glm::cross(glm::dvec3(1.0, 0.0, 0.0), a);
    if (glm::dot(axis, axis) < 1e-12) axis = glm::cross(glm::dvec3(0.0, 1.0, 0.0), a);
    return glm::angleAxis(M_PI, glm::normalize(axis));
  }
  // Half-angle form: q = (1 + cos, a x b) normalised, stable down to tiny angles.
  const glm::dvec3 axis = glm::cross(a, b);
  return glm::normalize(glm::dquat(1.0 + cos_angle, axis.x, axis.y, axis.z));
}

TwoBoneIkResult SolveTwoBoneIk(const glm::dvec3& hip, const glm::dvec3& knee,
                               const glm::dvec3& ankle, const glm::dvec3& target,
                               const glm::dvec3& bend_hint) {
  TwoBoneIkResult out;
  out.knee = knee;
  out.ankle = ankle;
  const double thigh = glm::length(knee - hip);
  const double shin = glm::length(ankle - knee);
  const double reach = thigh + shin;
  if (!(thigh > 0.0) || !(shin > 0.0)) return out;

  const glm::dvec3 to_target = target - hip;
  double distance = glm::length(to_target);
  glm::dvec3 along;  // unit, hip -> target
  if (distance > 1e-12 * reach) {
    along = to_target / distance;
  } else {
    // A target on the hip has no direction: keep the current hip -> ankle one.
    const glm::dvec3 current = ankle - hip;
    const double current_length = glm::length(current);
    along = current_length > 0.0 ? current / current_length : glm::dvec3(0.0, -1.0, 0.0);
  }
  const double shortest = std::abs(thigh - shin);
  out.reached = distance <= reach && distance >= shortest;
  // Keep the triangle strictly non-degenerate so the angles below stay defined.
  distance = std::clamp(distance, shortest + 1e-9 * reach, reach);

  // The bend direction (a pole): where the current knee points away from the
  // current hip -> ankle line, made perpendicular to the new line. Measured on
  // the current line, not the new one, so a target moved past the knee does
  // not turn the bend around.
  glm::dvec3 bend(0.0);
  const glm::dvec3 current = ankle - hip;
  if (glm::length(current) > 0.0) {
    const glm::dvec3 pole = Perpendicular(knee - hip, glm::normalize(current));
    if (glm::length(pole) >= 1e-6 * thigh) bend = Perpendicular(pole, along);
  }
  if (glm::length(bend) < 1e-6 * thigh) bend = Perpendicular(bend_hint, along);
  if (glm::length(bend) < 1e-12) {
    bend = Perpendicular(glm::dvec3(0.0, 0.0, 1.0), along);
    if (glm::length(bend) < 1e-6) bend = Perpendicular(glm::dvec3(1.0, 0.0, 0.0), along);
  }
  bend = glm::normalize(bend);

  // Law of cosines: the angle at the hip between hip -> target and hip -> knee.
  const double cos_hip = std::clamp(
      (thigh * thigh + distance * distance - shin * shin) / (2.0 * thigh * distance), -1.0, 1.0);
  const double sin_hip = std::sqrt(std::max(0.0, 1.0 - cos_hip * cos_hip));
  out.knee = hip + thigh * (cos_hip * along + sin_hip * bend);
  out.ankle = hip + distance * along;

  out.thigh_swing = RotationBetween(knee - hip, out.knee - hip);
  const glm::dvec3 swung_shin = out.thigh_swing * (ankle - knee);
  out.shin_swing = RotationBetween(swung_shin, out.ankle - out.knee);
  return out;
}

}  // namespace retarget
