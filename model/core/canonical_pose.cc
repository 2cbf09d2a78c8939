#include "model/core/canonical_pose.h"

#include "absl/strings/str_format.h"
#include "model/core/forward_kinematics.h"
#include "model/core/status_macros.h"

namespace retarget {

absl::StatusOr<TargetPoseWriter> TargetPoseWriter::Create(const Skeleton& target,
                                                          const JointMap& map) {
  TargetPoseWriter writer;
  writer.target_ = &target;
  writer.driver_.assign(target.size(), -1);
  RETURN_IF_ERROR(ValidateJointMap(target, map, "target"));
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    if (!map.bindings[c].synthesized) writer.driver_[map.bindings[c].joint] = c;
  }
  writer.rest_world_ = RestWorld(target);
  writer.hips_ = map.bindings[kHips].joint;
  return writer;
}

void TargetPoseWriter::Write(const CanonicalPose& pose,
                             const std::vector<std::optional<glm::dquat>>* other_deltas, int frame,
                             Motion* out) const {
  const Skeleton& target = *target_;
  world_.resize(target.size());
  for (int j = 0; j < target.size(); ++j) {
    const Joint& joint = target.joints[j];
    const Transform& parent = joint.parent < 0 ? target.root_parent : world_[joint.parent];
    Transform local = joint.rest;
    std::optional<glm::dquat> delta;
    if (const int c = driver_[j]; c >= 0) {
      delta = pose.world_delta[c];
    } else if (other_deltas != nullptr) {
      delta = (*other_deltas)[j];
    }
    if (delta) {
      local.rotation =
          glm::normalize(glm::inverse(parent.rotation) * *delta * rest_world_[j].rotation);
    }
    if (j == hips_) {
      local.translation =
          (glm::inverse(parent.rotation) * (pose.hips_position - parent.translation)) /
          parent.scale;
    }
    out->rotation(frame, j) = local.rotation;
    out->translation(frame, j) = local.translation;
    world_[j] = Compose(parent, local);
  }
}

}  // namespace retarget
