#include "model/core/copy_prior.h"

#include <glm/gtc/quaternion.hpp>

#include "absl/strings/str_format.h"

namespace retarget {

std::array<float, kCopyRotationSize> CopyLocalRotations(
    const Transform* canonical_world, const std::array<Transform, kCanonicalJointCount>& rest,
    double facing) {
  std::array<glm::dquat, kCanonicalJointCount> delta;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    delta[c] = canonical_world[c].rotation * glm::inverse(rest[c].rotation);
  }
  const glm::dquat unface = glm::angleAxis(-facing, glm::dvec3(0.0, 1.0, 0.0));
  std::array<float, kCopyRotationSize> out;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const int parent = kCanonicalParents[c];
    glm::dquat q = glm::normalize(parent < 0 ? unface * delta[c] : glm::inverse(delta[parent]) * delta[c]);
    if (q.w < 0.0) q = -q;
    out[4 * c + 0] = static_cast<float>(q.w);
    out[4 * c + 1] = static_cast<float>(q.x);
    out[4 * c + 2] = static_cast<float>(q.y);
    out[4 * c + 3] = static_cast<float>(q.z);
  }
  return out;
}

absl::StatusOr<std::vector<float>> ClipCopyRotations(
    const std::vector<Transform>& canonical_world,
    const std::array<Transform, kCanonicalJointCount>& rest, const std::vector<double>& facing) {
  if (canonical_world.size() != facing.size() * kCanonicalJointCount) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "ClipCopyRotations: %d canonical transforms for %d frames (need 22 per frame)",
        canonical_world.size(), facing.size()));
  }
  std::vector<float> out(facing.size() * kCopyRotationSize);
  for (size_t f = 0; f < facing.size(); ++f) {
    const std::array<float, kCopyRotationSize> frame =
        CopyLocalRotations(canonical_world.data() + f * kCanonicalJointCount, rest, facing[f]);
    std::copy(frame.begin(), frame.end(), out.begin() + f * kCopyRotationSize);
  }
  return out;
}

}  // namespace retarget
