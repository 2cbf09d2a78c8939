#include "model/core/euler.h"

#include <random>

#include <gtest/gtest.h>
#include <glm/gtc/quaternion.hpp>

namespace retarget {
namespace {

const EulerOrder kOrders[] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};

glm::dquat AxisAngle(double degrees, int axis) {
  glm::dvec3 v(0.0);
  v[axis] = 1.0;
  return glm::angleAxis(glm::radians(degrees), v);
}

// Tolerances (double precision, eps = 2.2e-16):
// - RotationDistance = 1 - |a.b| of two unit quaternions a few eps apart in
//   each component is O(eps^2) for the angle but O(eps) from rounding of the
//   dot product itself (four products and a sum of terms <= 1: <= 4 eps), and
//   normalising adds a few eps: 1e-15 for three composed axis rotations,
//   1e-14 where the angles themselves were read back (their rounding enters
//   the rotation: a few eps of each angle in radians). A wrong order or sign
//   is O(0.1).
// - Angles read back (degrees): QuatToEuler takes the middle angle as
//   atan2(sine, cosine) with the cosine a hypot of two matrix entries (no asin,
//   so no sqrt(eps) loss at the lock), the outer ones from atan2 of entries of
//   size cos(middle): each off by ~4 eps / cos(middle) rad, <= 57 x 4 eps at 89
//   degrees = 5e-14 rad = 3e-12 degrees; 1e-10 with margin (it was 1e-7;
//   measured 1.05e-12 over the 12,000 round trips). At the exact lock and for
//   an unnormalised input, a few eps rad (measured 0 and 7e-15 degrees): 1e-10
//   too (they were 1e-6 and 1e-9).
// - A vector rotated by the read-back and the original rotation: components a
//   few eps apart (measured 7.9e-16 for |v| = 0.8); 1e-12 is that with margin.

// Same rotation: q and -q are equal rotations.
double RotationDistance(const glm::dquat& a, const glm::dquat& b) {
  return 1.0 - std::abs(glm::dot(glm::normalize(a), glm::normalize(b)));
}

TEST(EulerTest, ComposesInFileOrderForColumnVectors) {
  for (const EulerOrder& order : kOrders) {
    const glm::dvec3 angles(30.0, -50.0, 70.0);
    const glm::dquat expected = AxisAngle(angles[0], order[0]) * AxisAngle(angles[1], order[1]) *
                                AxisAngle(angles[2], order[2]);
    EXPECT_LT(RotationDistance(EulerToQuat(angles, order), expected), 1e-15);
  }
}

TEST(EulerTest, ZxyTurnsXAxisAsBvhExpects) {
  // "Zrotation Xrotation Yrotation" = Rz * Rx * Ry: Ry acts first on the vector.
  const glm::dquat q = EulerToQuat({90.0, 0.0, 90.0}, {2, 0, 1});
  // Ry(90) maps +X to -Z; Rz(90) leaves -Z alone (to a few eps: cos(pi/4) and
  // sin(pi/4) of the half angles are rounded).
  const glm::dvec3 v = q * glm::dvec3(1, 0, 0);
  EXPECT_NEAR(v.z, -1.0, 1e-12);
}

TEST(EulerTest, RoundTripsAnglesAwayFromGimbalLockForAllOrders) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> outer(-179.0, 179.0), middle(-89.0, 89.0);
  for (const EulerOrder& order : kOrders) {
    for (int n = 0; n < 2000; ++n) {
      const glm::dvec3 angles(outer(rng), middle(rng), outer(rng));
      const glm::dvec3 back = QuatToEuler(EulerToQuat(angles, order), order);
      EXPECT_NEAR(back.x, angles.x, 1e-10);
      EXPECT_NEAR(back.y, angles.y, 1e-10);
      EXPECT_NEAR(back.z, angles.z, 1e-10);
    }
  }
}

TEST(EulerTest, RoundTripsRotationsForAllOrders) {
  std::mt19937 rng(11);
  std::normal_distribution<double> normal;
  for (const EulerOrder& order : kOrders) {
    for (int n = 0; n < 2000; ++n) {
      const glm::dquat q =
          glm::normalize(glm::dquat(normal(rng), normal(rng), normal(rng), normal(rng)));
      const glm::dvec3 angles = QuatToEuler(q, order);
      EXPECT_LE(std::abs(angles.y), 90.0);
      EXPECT_LT(RotationDistance(EulerToQuat(angles, order), q), 1e-14);
    }
  }
}

TEST(EulerTest, GimbalLockKeepsTheRotation) {
  for (const EulerOrder& order : kOrders) {
    for (double middle : {90.0, -90.0, 90.0 - 1e-7, -90.0 + 1e-7, 89.9999, 90.0 + 1e-9}) {
      for (double outer : {0.0, 25.0, -140.0, 179.9}) {
        const glm::dquat q = EulerToQuat({outer, middle, -outer * 0.5 + 10.0}, order);
        const glm::dvec3 angles = QuatToEuler(q, order);
        EXPECT_TRUE(std::isfinite(angles.x) && std::isfinite(angles.y) && std::isfinite(angles.z));
        EXPECT_LT(RotationDistance(EulerToQuat(angles, order), q), 1e-14)
            << "order " << order[0] << order[1] << order[2] << " middle " << middle;
        // The world effect on any vector matches too.
        const glm::dvec3 v(0.3, -0.7, 0.2);
        const glm::dvec3 d = EulerToQuat(angles, order) * v - q * v;
        EXPECT_LT(glm::length(d), 1e-12);
      }
    }
  }
}

TEST(EulerTest, ExactLockPinsTheFirstAngle) {
  const glm::dquat q = EulerToQuat({40.0, 90.0, 10.0}, {2, 0, 1});
  const glm::dvec3 angles = QuatToEuler(q, {2, 0, 1});
  EXPECT_NEAR(angles.y, 90.0, 1e-10);
  EXPECT_LT(RotationDistance(EulerToQuat(angles, {2, 0, 1}), q), 1e-14);
}

TEST(EulerTest, IdentityAndUnnormalizedInputs) {
  for (const EulerOrder& order : kOrders) {
    const glm::dvec3 zero = QuatToEuler(glm::dquat(1, 0, 0, 0), order);
    EXPECT_EQ(zero, glm::dvec3(0.0));
    const glm::dquat q = EulerToQuat({10, 20, 30}, order);
    const glm::dvec3 scaled = QuatToEuler(q * 3.0, order);
    EXPECT_NEAR(scaled.z, 30.0, 1e-10);
    const glm::dvec3 none = QuatToEuler(glm::dquat(0, 0, 0, 0), order);
    EXPECT_EQ(none, glm::dvec3(0.0));
  }
}

}  // namespace
}  // namespace retarget
