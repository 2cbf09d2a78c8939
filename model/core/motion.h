// Frames of local joint transforms for one skeleton.
#pragma once

#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "absl/status/status.h"
#include "model/core/skeleton.h"

namespace retarget {

// Frame-major storage: value (frame f, joint j) sits at f * joint_count + j.
// Every joint has a local translation (normally its rest translation; BVH files
// with position channels on non-root joints animate it) and a local rotation.
struct Motion {
  double fps = 30.0;
  int joint_count = 0;
  std::vector<glm::dvec3> translations;
  std::vector<glm::dquat> rotations;
  // Local scales; empty means every joint keeps its rest scale on every frame.
  std::vector<glm::dvec3> scales;

  int frame_count() const {
    return joint_count == 0 ? 0 : static_cast<int>(rotations.size()) / joint_count;
  }
  const glm::dvec3& translation(int frame, int joint) const {
    return translations[static_cast<size_t>(frame) * joint_count + joint];
  }
  glm::dvec3& translation(int frame, int joint) {
    return translations[static_cast<size_t>(frame) * joint_count + joint];
  }
  const glm::dquat& rotation(int frame, int joint) const {
    return rotations[static_cast<size_t>(frame) * joint_count + joint];
  }
  glm::dquat& rotation(int frame, int joint) {
    return rotations[static_cast<size_t>(frame) * joint_count + joint];
  }
  // The local transform of `joint` at `frame` (scale from `scales` or the rest).
  Transform Local(const Skeleton& skeleton, int frame, int joint) const;

  // Checks sizes agree with the skeleton and values are finite.
  absl::Status Validate(const Skeleton& skeleton) const;
};

// Keeps the first `frame_count` frames (no-op when it has no more).
void TruncateFrames(Motion* motion, int frame_count);

// Appends `count` copies of frame `frame` (which must exist; count >= 0).
void RepeatFrame(Motion* motion, int frame, int count);

// A motion of `frame_count` frames holding the skeleton's rest pose.
Motion RestMotion(const Skeleton& skeleton, int frame_count, double fps);

}  // namespace retarget
