#include "model/core/euler.h"

#include <cmath>

#include <glm/gtc/matrix_access.hpp>
#include <glm/mat3x3.hpp>

namespace retarget {
namespace {

constexpr double kDegrees = 180.0 / 3.14159265358979323846;

glm::dvec3 Axis(int axis) {
  glm::dvec3 v(0.0);
  v[axis] = 1.0;
  return v;
}

}  // namespace

glm::dquat EulerToQuat(const glm::dvec3& degrees, const EulerOrder& axes) {
  glm::dquat q(1.0, 0.0, 0.0, 0.0);
  for (int i = 0; i < 3; ++i) q = q * glm::angleAxis(degrees[i] / kDegrees, Axis(axes[i]));
  return q;
}

glm::dvec3 QuatToEuler(const glm::dquat& q_in, const EulerOrder& axes) {
  const double norm = glm::length(q_in);
  const glm::dquat q = norm > 0.0 ? q_in / norm : glm::dquat(1.0, 0.0, 0.0, 0.0);
  const glm::dmat3 m = glm::mat3_cast(q);
  // glm is column-major; M(r, c) reads row r, column c.
  auto M = [&m](int r, int c) { return m[c][r]; };
  const int i = axes[0], j = axes[1], k = axes[2];
  // +1 when (i, j, k) is a cyclic order of (X, Y, Z), -1 otherwise; the odd
  // orders flip the signs of the off-diagonal terms.
  const double s = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0;

  // R = Ri(a) Rj(b) Rk(c) gives M(i,k) = s sin b, hypot(M(i,i), M(i,j)) = cos b >= 0.
  const double cos_b = std::hypot(M(i, i), M(i, j));
  const double b = std::atan2(s * M(i, k), cos_b);
  // a from the last column; at gimbal lock that column degenerates (both terms
  // ~0), so a is pinned to 0 and c, solved from Ri(-a) R, absorbs the rest. Solving
  // c from a (not independently) keeps the product exact near the lock too.
  const double ya = -s * M(j, k), xa = M(k, k);
  const double a = std::hypot(ya, xa) < 1e-12 ? 0.0 : std::atan2(ya, xa);
  const double sa = std::sin(a), ca = std::cos(a);
  const double c =
      std::atan2(s * (ca * M(j, i) + s * sa * M(k, i)), ca * M(j, j) + s * sa * M(k, j));
  return glm::dvec3(a, b, c) * kDegrees;
}

}  // namespace retarget
