// Rotations between directions, shared by the reference pose and the
// conformed skeleton.
#pragma once

#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

namespace retarget {

// The smallest rotation taking unit vector `from` onto unit vector `to`; for
// opposite vectors a half turn about cross(from, +X) (cross(from, +Z) when
// `from` is along X), so turning one horizontal axis onto its opposite is a
// turn about Y.
inline glm::dquat SmallestRotation(const glm::dvec3& from, const glm::dvec3& to) {
  const double d = glm::dot(from, to);
  if (d < -1.0 + 1e-12) {
    glm::dvec3 axis = glm::cross(from, glm::dvec3(1, 0, 0));
    if (glm::length(axis) < 1e-6) axis = glm::cross(from, glm::dvec3(0, 0, 1));
    return glm::angleAxis(3.14159265358979323846, glm::normalize(axis));
  }
  if (d > 1.0 - 1e-15) return glm::dquat(1, 0, 0, 0);
  const glm::dvec3 c = glm::cross(from, to);
  return glm::normalize(glm::dquat(1.0 + d, c.x, c.y, c.z));
}

}  // namespace retarget
