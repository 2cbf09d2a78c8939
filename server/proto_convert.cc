#include "server/proto_convert.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace retarget {
namespace {

bool Finite(const v1::Vec3& v) {
  return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z());
}
bool Finite(const v1::Quat& q) {
  return std::isfinite(q.w()) && std::isfinite(q.x()) && std::isfinite(q.y()) &&
         std::isfinite(q.z());
}
glm::dvec3 ToVec(const v1::Vec3& v) { return glm::dvec3(v.x(), v.y(), v.z()); }

// A unit quaternion from the wire; `unset_identity` maps an all-zero (unset)
// message to the identity.
absl::StatusOr<glm::dquat> ToQuat(const v1::Quat& q, const std::string& field,
                                  bool unset_identity) {
  if (!Finite(q)) return absl::InvalidArgumentError(absl::StrCat(field, ": not finite"));
  const glm::dquat value(q.w(), q.x(), q.y(), q.z());
  const double length = glm::length(value);
  if (unset_identity && length == 0.0) return glm::dquat(1.0, 0.0, 0.0, 0.0);
  if (std::abs(length - 1.0) > kUnitQuaternionTolerance) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: not a unit quaternion (|q| = %g)", field, length));
  }
  return value / length;
}

void SetVec(const glm::dvec3& v, v1::Vec3* out) {
  out->set_x(static_cast<float>(v.x));
  out->set_y(static_cast<float>(v.y));
  out->set_z(static_cast<float>(v.z));
}
void SetQuat(const glm::dquat& q, v1::Quat* out) {
  out->set_w(static_cast<float>(q.w));
  out->set_x(static_cast<float>(q.x));
  out->set_y(static_cast<float>(q.y));
  out->set_z(static_cast<float>(q.z));
}

}  // namespace

absl::StatusOr<Skeleton> SkeletonFromProto(const v1::Skeleton& proto, const std::string& field) {
  if (proto.joints_size() == 0) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".joints: empty skeleton"));
  }
  Skeleton skeleton;
  skeleton.joints.reserve(proto.joints_size());
  for (int j = 0; j < proto.joints_size(); ++j) {
    const v1::Joint& in = proto.joints(j);
    const std::string name = absl::StrCat(field, ".joints[", j, "]");
    if (in.parent() < -1 || in.parent() >= j) {
      return absl::InvalidArgumentError(absl::StrCat(
          name, ".parent: ", in.parent(), " does not precede the joint (parents come first)"));
    }
    if (!Finite(in.rest_translation()) || !Finite(in.rest_scale())) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": rest transform not finite"));
    }
    Joint joint;
    joint.name = in.name();
    joint.parent = in.parent();
    joint.rest.translation = ToVec(in.rest_translation());
    absl::StatusOr<glm::dquat> rotation =
        ToQuat(in.rest_rotation(), absl::StrCat(name, ".rest_rotation"), true);
    if (!rotation.ok()) return rotation.status();
    joint.rest.rotation = *rotation;
    joint.rest.scale = in.has_rest_scale() ? ToVec(in.rest_scale()) : glm::dvec3(1.0);
    skeleton.joints.push_back(std::move(joint));
  }
  if (!Finite(proto.root_parent_translation()) || !std::isfinite(proto.root_parent_scale())) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".root_parent: not finite"));
  }
  skeleton.root_parent.translation = ToVec(proto.root_parent_translation());
  absl::StatusOr<glm::dquat> root_rotation =
      ToQuat(proto.root_parent_rotation(), absl::StrCat(field, ".root_parent_rotation"), true);
  if (!root_rotation.ok()) return root_rotation.status();
  skeleton.root_parent.rotation = *root_rotation;
  const double scale = proto.root_parent_scale() == 0.0f ? 1.0 : proto.root_parent_scale();
  skeleton.root_parent.scale = glm::dvec3(scale);
  if (absl::Status status = skeleton.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": ", status.message()));
  }
  return skeleton;
}

v1::Skeleton SkeletonToProto(const Skeleton& skeleton) {
  v1::Skeleton out;
  for (const Joint& joint : skeleton.joints) {
    v1::Joint* j = out.add_joints();
    j->set_name(joint.name);
    j->set_parent(joint.parent);
    SetVec(joint.rest.translation, j->mutable_rest_translation());
    SetQuat(joint.rest.rotation, j->mutable_rest_rotation());
    SetVec(joint.rest.scale, j->mutable_rest_scale());
  }
  SetVec(skeleton.root_parent.translation, out.mutable_root_parent_translation());
  SetQuat(skeleton.root_parent.rotation, out.mutable_root_parent_rotation());
  out.set_root_parent_scale(static_cast<float>(skeleton.root_parent.scale.x));
  return out;
}

absl::Status FrameFromProto(const v1::Frame& proto, const Skeleton& skeleton,
                            const std::string& field, Motion* motion, int frame) {
  if (proto.rotations_size() != skeleton.size()) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".rotations: ", proto.rotations_size(),
                                                   " rotations, the source skeleton has ",
                                                   skeleton.size(), " joints"));
  }
  if (!Finite(proto.root_translation())) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".root_translation: not finite"));
  }
  for (int j = 0; j < skeleton.size(); ++j) {
    absl::StatusOr<glm::dquat> q =
        ToQuat(proto.rotations(j), absl::StrCat(field, ".rotations[", j, "]"), false);
    if (!q.ok()) return q.status();
    motion->rotation(frame, j) = *q;
    motion->translation(frame, j) = skeleton.joints[j].rest.translation;
  }
  motion->translation(frame, 0) = ToVec(proto.root_translation());
  return absl::OkStatus();
}

void FrameToProto(const Motion& motion, int frame, v1::RetargetedFrame* out) {
  SetVec(motion.translation(frame, 0), out->mutable_root_translation());
  out->mutable_rotations()->Reserve(motion.joint_count);
  for (int j = 0; j < motion.joint_count; ++j) {
    SetQuat(motion.rotation(frame, j), out->add_rotations());
  }
}

}  // namespace retarget
