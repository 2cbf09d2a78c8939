#include "model/core/copy_retarget.h"

#include <algorithm>
#include <optional>
#include <string_view>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_format.h"
#include "model/core/canonical_pose.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/forward_kinematics.h"
#include "model/core/status_macros.h"

namespace retarget {
double LowestFoot(const Transform* canonical, const glm::dvec3& up) {
  double ground = glm::dot(canonical[kLeftFoot].translation, up);
  for (int c : {kLeftToeBase, kRightFoot, kRightToeBase}) {
    ground = std::min(ground, glm::dot(canonical[c].translation, up));
  }
  return ground;
}

double RestGround(const std::array<Transform, kCanonicalJointCount>& rest) {
  return LowestFoot(rest.data(), glm::dvec3(0.0, 1.0, 0.0));
}

absl::StatusOr<RootScale> ComputeRootScale(
    const std::array<Transform, kCanonicalJointCount>& source_rest,
    const std::array<Transform, kCanonicalJointCount>& target_rest) {
  RootScale scale;
  scale.source_ground = RestGround(source_rest);
  scale.target_ground = RestGround(target_rest);
  const double src_height = source_rest[kHips].translation.y - scale.source_ground;
  const double tgt_height = target_rest[kHips].translation.y - scale.target_ground;
  if (!(src_height > 0.0) || !(tgt_height > 0.0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "retargeting needs the hips above the feet in the rest pose (Y up): the %s hips "
        "are %g above its lowest foot/toe joint",
        src_height > 0.0 ? "target" : "source", src_height > 0.0 ? tgt_height : src_height));
  }
  scale.ratio = tgt_height / src_height;
  return scale;
}

SameNameJoints::SameNameJoints(const Skeleton& source, const Skeleton& target,
                               const JointMap& target_map)
    : same_name_(target.size(), -1) {
  std::vector<bool> canonical(target.size(), false);
  for (const CanonicalBinding& b : target_map.bindings) {
    if (b.joint >= 0 && b.joint < target.size()) canonical[b.joint] = true;
  }
  // The first source joint of each name (without namespace), looked up once
  // per target joint instead of comparing every pair.
  absl::flat_hash_map<std::string_view, int> source_joint;
  source_joint.reserve(source.joints.size());
  for (int s = 0; s < source.size(); ++s) {
    source_joint.try_emplace(StripNamespace(source.joints[s].name), s);
  }
  for (int j = 0; j < target.size(); ++j) {
    if (canonical[j]) continue;
    const auto found = source_joint.find(StripNamespace(target.joints[j].name));
    if (found != source_joint.end()) {
      same_name_[j] = found->second;
      any_ = true;
    }
  }
  if (any_) {
    const std::vector<Transform> rest_world = RestWorld(source);
    source_rest_inverse_.resize(source.size());
    for (int s = 0; s < source.size(); ++s) {
      source_rest_inverse_[s] = glm::inverse(rest_world[s].rotation);
    }
  }
}

void SameNameJoints::Deltas(const std::vector<Transform>& source_world,
                            std::vector<std::optional<glm::dquat>>* deltas) const {
  deltas->resize(same_name_.size());
  for (size_t j = 0; j < same_name_.size(); ++j) {
    if (const int s = same_name_[j]; s >= 0) {
      (*deltas)[j] = source_world[s].rotation * source_rest_inverse_[s];
    }
  }
}

absl::StatusOr<Motion> CopyRetarget(const Animation& source, const JointMap& source_map,
                                    const Skeleton& target, const JointMap& target_map) {
  RETURN_IF_ERROR(source.motion.Validate(source.skeleton));
  RETURN_IF_ERROR(ValidateJointMap(source.skeleton, source_map, "source"));
  RETURN_IF_ERROR(ValidateJointMap(target, target_map, "target"));

  const auto src_rest = CanonicalRestTransforms(source.skeleton, source_map);
  const auto tgt_rest = CanonicalRestTransforms(target, target_map);
  ASSIGN_OR_RETURN(const RootScale scale, ComputeRootScale(src_rest, tgt_rest));

  ASSIGN_OR_RETURN(const TargetPoseWriter writer, TargetPoseWriter::Create(target, target_map));
  std::array<glm::dquat, kCanonicalJointCount> src_rest_inverse;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    src_rest_inverse[c] = glm::inverse(src_rest[c].rotation);
  }
  const SameNameJoints same_name(source.skeleton, target, target_map);
  std::vector<Transform> src_frame_world;
  std::vector<std::optional<glm::dquat>> other_deltas(target.size());

  const std::vector<Transform> src_world =
      CanonicalWorldTransforms(source.skeleton, source_map, source.motion);
  const int frames = source.motion.frame_count();
  Motion out = RestMotion(target, frames, source.motion.fps);
  CanonicalPose pose;
  for (int f = 0; f < frames; ++f) {
    const Transform* src = &src_world[static_cast<size_t>(f) * kCanonicalJointCount];
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      pose.world_delta[c] = src[c].rotation * src_rest_inverse[c];
    }
    pose.hips_position = scale.ratio * src[kHips].translation;
    pose.hips_position.y =
        scale.target_ground + scale.ratio * (src[kHips].translation.y - scale.source_ground);
    if (same_name.any()) {
      FrameWorld(source.skeleton, source.motion, f, &src_frame_world);
      same_name.Deltas(src_frame_world, &other_deltas);
    }
    writer.Write(pose, same_name.any() ? &other_deltas : nullptr, f, &out);
  }
  return out;
}

}  // namespace retarget
