#include "model/core/copy_retarget.h"

#include <algorithm>
#include <optional>
#include <string_view>
#include <vector>

#include "absl/strings/str_format.h"
#include "model/core/canonical_pose.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/forward_kinematics.h"
#include "model/core/status_macros.h"

namespace retarget {
namespace {

absl::Status CheckMap(const Skeleton& skeleton, const JointMap& map, const char* which) {
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const int joint = map.bindings[c].joint;
    if (joint < 0 || joint >= skeleton.size()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s joint map binds %s to joint %d, but the %s skeleton has %d joints; map the skeleton "
          "with MapToCanonical first",
          which, std::string(kCanonicalNames[c]), joint, which, skeleton.size()));
    }
  }
  return absl::OkStatus();
}

// Lowest rest height of the feet and toes.
double Ground(const std::array<Transform, kCanonicalJointCount>& rest) {
  double ground = rest[kLeftFoot].translation.y;
  for (int c : {kLeftFoot, kLeftToeBase, kRightFoot, kRightToeBase}) {
    ground = std::min(ground, rest[c].translation.y);
  }
  return ground;
}

}  // namespace

absl::StatusOr<Motion> CopyRetarget(const Animation& source, const JointMap& source_map,
                                    const Skeleton& target, const JointMap& target_map) {
  RETURN_IF_ERROR(source.motion.Validate(source.skeleton));
  RETURN_IF_ERROR(CheckMap(source.skeleton, source_map, "source"));
  RETURN_IF_ERROR(CheckMap(target, target_map, "target"));

  const auto src_rest = CanonicalRestTransforms(source.skeleton, source_map);
  const auto tgt_rest = CanonicalRestTransforms(target, target_map);
  const double src_ground = Ground(src_rest);
  const double tgt_ground = Ground(tgt_rest);
  const double src_height = src_rest[kHips].translation.y - src_ground;
  const double tgt_height = tgt_rest[kHips].translation.y - tgt_ground;
  if (!(src_height > 0.0) || !(tgt_height > 0.0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "copy retargeting needs the hips above the feet in the rest pose (Y up): the %s hips "
        "are %g above its lowest foot/toe joint",
        src_height > 0.0 ? "target" : "source", src_height > 0.0 ? tgt_height : src_height));
  }
  const double ratio = tgt_height / src_height;

  ASSIGN_OR_RETURN(const TargetPoseWriter writer, TargetPoseWriter::Create(target, target_map));
  std::array<glm::dquat, kCanonicalJointCount> src_rest_inverse;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    src_rest_inverse[c] = glm::inverse(src_rest[c].rotation);
  }

  // Non-canonical target joints whose name (namespace stripped) the source also
  // has follow that joint's world rotation: folded joints that carry motion
  // (SAN's animated Hips between Pelvis and Spine, Mixamo's Pelvis) keep it.
  std::vector<bool> canonical(target.size(), false);
  for (const CanonicalBinding& b : target_map.bindings) canonical[b.joint] = true;
  std::vector<int> same_name(target.size(), -1);
  bool any_same_name = false;
  for (int j = 0; j < target.size(); ++j) {
    if (canonical[j]) continue;
    const std::string_view name = StripNamespace(target.joints[j].name);
    for (int s = 0; s < source.skeleton.size(); ++s) {
      if (StripNamespace(source.skeleton.joints[s].name) == name) {
        same_name[j] = s;
        any_same_name = true;
        break;
      }
    }
  }
  const std::vector<Transform> src_rest_world = RestWorld(source.skeleton);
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
    pose.hips_position = ratio * src[kHips].translation;
    pose.hips_position.y = tgt_ground + ratio * (src[kHips].translation.y - src_ground);
    if (any_same_name) {
      FrameWorld(source.skeleton, source.motion, f, &src_frame_world);
      for (int j = 0; j < target.size(); ++j) {
        if (const int s = same_name[j]; s >= 0) {
          other_deltas[j] = src_frame_world[s].rotation * glm::inverse(src_rest_world[s].rotation);
        }
      }
    }
    writer.Write(pose, any_same_name ? &other_deltas : nullptr, f, &out);
  }
  return out;
}

}  // namespace retarget
