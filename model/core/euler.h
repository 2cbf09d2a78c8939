// Euler angles (degrees) <-> quaternions for BVH rotation channel orders.
#pragma once

#include <array>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

namespace retarget {

// Rotation axes (0 = X, 1 = Y, 2 = Z) in the order the channels appear in a BVH
// file; {2, 0, 1} is "Zrotation Xrotation Yrotation". The three axes must differ.
using EulerOrder = std::array<int, 3>;

// R = R(axes[0], angles[0]) * R(axes[1], angles[1]) * R(axes[2], angles[2]) for
// column vectors: the BVH convention (intrinsic rotations in file order).
// `degrees[i]` is the angle of the i-th channel in file order.
glm::dquat EulerToQuat(const glm::dvec3& degrees, const EulerOrder& axes);

// The inverse: angles in file order with the middle angle in [-90, 90] and the
// others in [-180, 180]. At gimbal lock (middle angle +-90) the first angle is 0
// and the last carries the whole remaining twist. `q` need not be normalized.
glm::dvec3 QuatToEuler(const glm::dquat& q, const EulerOrder& axes);

}  // namespace retarget
