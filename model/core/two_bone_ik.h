// Analytic two-bone IK for a leg (hip -> knee -> ankle), as foot planting
// (foot_planting.h) re-solves a leg so its ankle reaches a held position.
#pragma once

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

namespace retarget {

struct TwoBoneIkResult {
  // World rotations to apply on the left: the thigh's new world rotation is
  // thigh_swing * old; the shin's is shin_swing * thigh_swing * old.
  glm::dquat thigh_swing{1.0, 0.0, 0.0, 0.0};
  glm::dquat shin_swing{1.0, 0.0, 0.0, 0.0};
  glm::dvec3 knee{0.0};   // where the knee ends up
  glm::dvec3 ankle{0.0};  // where the ankle ends up: the target when reached
  bool reached = false;   // the target lies within the leg's reach
};

// Moves the ankle to `target` keeping both bone lengths. The knee bends the way
// the current knee does (its offset from the current hip -> ankle line is the
// pole), so it never flips; when the current leg is straight (no bend), it
// bends towards `bend_hint` (e.g. the foot's forward direction). A target
// beyond reach straightens the leg towards it; one closer than |thigh - shin|
// folds it as far as it goes. Never NaN for finite input; a zero-length bone
// gives the identity (no change).
TwoBoneIkResult SolveTwoBoneIk(const glm::dvec3& hip, const glm::dvec3& knee,
                               const glm::dvec3& ankle, const glm::dvec3& target,
                               const glm::dvec3& bend_hint);

// The shortest rotation turning direction `from` onto `to` (any lengths);
// identity when either is zero.
glm::dquat RotationBetween(const glm::dvec3& from, const glm::dvec3& to);

}  // namespace retarget
