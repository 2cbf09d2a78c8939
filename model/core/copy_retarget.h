// The "Copy" baseline (method.md): every canonical joint of the target takes
// the source joint's world rotation relative to its rest pose, and the root
// follows the source's root scaled by the ratio of hip heights above the feet.
#pragma once

#include <array>
#include <optional>
#include <vector>

#include <glm/gtc/quaternion.hpp>

#include "absl/status/statusor.h"
#include "model/core/animation.h"
#include "model/core/joint_map.h"
#include "model/core/motion.h"
#include "model/core/skeleton.h"
#include "model/core/transform.h"

namespace retarget {

// How the source's root placement scales onto the target (copy's rule, also
// used by the learned model to place the target's root): ground = the lowest
// rest height (Y) of the feet and toes; ratio = (rest hips height above ground,
// target) / (the same, source).
// The lowest height along `up` of the feet and toes among 22 canonical
// transforms (one frame of CanonicalWorldTransforms, or a rest).
double LowestFoot(const Transform* canonical, const glm::dvec3& up);
// The lowest rest height (Y) of the feet and toes: the rest pose's ground.
double RestGround(const std::array<Transform, kCanonicalJointCount>& rest);

struct RootScale {
  double ratio = 1.0;
  double source_ground = 0.0;
  double target_ground = 0.0;
};
// InvalidArgument when either skeleton has no hip height above its feet.
absl::StatusOr<RootScale> ComputeRootScale(
    const std::array<Transform, kCanonicalJointCount>& source_rest,
    const std::array<Transform, kCanonicalJointCount>& target_rest);

// Non-canonical target joints whose name (namespace stripped) the source also
// has follow that source joint's world rotation relative to its rest: folded
// joints that carry motion (SAN's animated Hips between Pelvis and Spine,
// Mixamo's Pelvis) keep it. Shared by copy and the learned model.
class SameNameJoints {
 public:
  SameNameJoints(const Skeleton& source, const Skeleton& target, const JointMap& target_map);

  // Whether any target joint follows a source joint.
  bool any() const { return any_; }
  // `source_world`: one frame of the source's world transforms (FrameWorld).
  // Sets (*deltas)[j] (resized to the target's joint count) for every
  // following joint j; leaves the others unset.
  void Deltas(const std::vector<Transform>& source_world,
              std::vector<std::optional<glm::dquat>>* deltas) const;

 private:
  std::vector<int> same_name_;  // source joint per target joint, or -1
  std::vector<glm::dquat> source_rest_inverse_;
  bool any_ = false;
};

// A motion on `target` (all its joints) with the source's frame count and fps.
// For each non-synthesized canonical joint c of the target:
//   world rotation(t) = W_src_c(t).rotation * inverse(W_src_c(rest).rotation)
//                       * W_tgt_c(rest).rotation;
// a non-canonical target joint whose name (namespace stripped) the source also
// has copies that joint's world rotation relative to rest the same way (folded
// joints that carry motion, e.g. SAN's Hips under Pelvis, keep it); all other
// target joints keep their rest local rotation, and every joint but the
// target's Hips keeps its rest translation. The Hips world position is
//   ground_tgt + ratio * (P_src(t) - ground_src),
// ground = the lowest rest height (Y) of the feet and toes, applied to Y only;
// ratio = (rest hips height above ground, target) / (the same, source).
// InvalidArgument when a map does not fit its skeleton or the source has no
// hip height above its feet.
absl::StatusOr<Motion> CopyRetarget(const Animation& source, const JointMap& source_map,
                                    const Skeleton& target, const JointMap& target_map);

}  // namespace retarget
