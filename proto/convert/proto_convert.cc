#include "proto/convert/proto_convert.h"

#include <cmath>
#include <set>
#include <string>

#include "absl/strings/str_format.h"

namespace retarget {
namespace {

void ToProto(const glm::dvec3& v, v1::Vec3* out) {
  out->set_x(static_cast<float>(v.x));
  out->set_y(static_cast<float>(v.y));
  out->set_z(static_cast<float>(v.z));
}

void ToProto(const glm::dquat& q, v1::Quat* out) {
  out->set_w(static_cast<float>(q.w));
  out->set_x(static_cast<float>(q.x));
  out->set_y(static_cast<float>(q.y));
  out->set_z(static_cast<float>(q.z));
}

absl::Status Invalid(std::string_view field, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrFormat("%s: %s", field, what));
}

absl::StatusOr<glm::dvec3> FromProto(const v1::Vec3& v, FieldName field) {
  if (!std::isfinite(v.x()) || !std::isfinite(v.y()) || !std::isfinite(v.z())) {
    return Invalid(field(), "has a non-finite component");
  }
  return glm::dvec3(v.x(), v.y(), v.z());
}

// unit_tolerance < 0: any non-zero length is accepted and normalised.
absl::StatusOr<glm::dquat> FromProto(const v1::Quat& q, FieldName field,
                                     double unit_tolerance = -1.0) {
  if (!std::isfinite(q.w()) || !std::isfinite(q.x()) || !std::isfinite(q.y()) ||
      !std::isfinite(q.z())) {
    return Invalid(field(), "has a non-finite component");
  }
  const glm::dquat out(q.w(), q.x(), q.y(), q.z());
  const double length = glm::length(out);
  if (!(length > 1e-6)) return Invalid(field(), "is a zero-length quaternion");
  if (unit_tolerance >= 0.0 && std::abs(length - 1.0) > unit_tolerance) {
    return Invalid(field(), absl::StrFormat("is not a unit quaternion (|q| = %g)", length));
  }
  return out / length;
}

// Shared by Frame and RetargetedFrame.
template <typename FrameProto>
absl::Status AppendFrame(const FrameProto& proto, const Skeleton& skeleton, Motion* motion,
                         FieldName field, double unit_tolerance) {
  if (motion->joint_count == 0 && motion->rotations.empty()) {
    motion->joint_count = skeleton.size();
  }
  if (motion->joint_count != skeleton.size()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: the motion has %d joints per frame but the skeleton has %d", field(),
                        motion->joint_count, skeleton.size()));
  }
  if (proto.rotations_size() != skeleton.size()) {
    return Invalid(field(), absl::StrFormat("rotations: %d rotations for a skeleton of %d joints",
                                            proto.rotations_size(), skeleton.size()));
  }
  auto root = FromProto(proto.root_translation(),
                        [&] { return absl::StrFormat("%s.root_translation", field()); });
  if (!root.ok()) return root.status();
  // Appended in place (no per-frame scratch) and taken back on an error, so a
  // bad frame leaves `motion` as it was.
  const size_t before = motion->rotations.size();
  for (int j = 0; j < skeleton.size(); ++j) {
    auto q = FromProto(
        proto.rotations(j),
        [&] {
          return absl::StrFormat("%s.rotations[%d] (joint '%s')", field(), j,
                                 skeleton.joints[j].name);
        },
        unit_tolerance);
    if (!q.ok()) {
      motion->rotations.resize(before);
      return q.status();
    }
    motion->rotations.push_back(*q);
  }
  if (proto.joint_translations_size() >= skeleton.size() && proto.joint_translations_size() > 0) {
    motion->rotations.resize(before);
    return Invalid(field(), absl::StrFormat("joint_translations: %d entries for a skeleton of %d "
                                            "joints (at most one per joint but the root)",
                                            proto.joint_translations_size(), skeleton.size()));
  }
  const size_t first = motion->translations.size();
  for (int j = 0; j < skeleton.size(); ++j) {
    motion->translations.push_back(j == 0 ? *root : skeleton.joints[j].rest.translation);
  }
  for (int i = 0; i < proto.joint_translations_size(); ++i) {
    const auto& entry = proto.joint_translations(i);
    const int joint = entry.joint();
    // A bad entry takes the whole frame back, as a bad rotation does.
    auto refuse = [&](absl::Status status) {
      motion->rotations.resize(before);
      motion->translations.resize(first);
      return status;
    };
    if (joint <= 0 || joint >= skeleton.size()) {
      return refuse(Invalid(field(), absl::StrFormat("joint_translations[%d].joint: %d is not a "
                                                     "joint of the %d-joint skeleton other than "
                                                     "the root",
                                                     i, joint, skeleton.size())));
    }
    absl::StatusOr<glm::dvec3> t = FromProto(
        entry.translation(), [&] { return absl::StrFormat("%s.joint_translations[%d]", field(), i); });
    if (!t.ok()) return refuse(t.status());
    motion->translations[first + joint] = *t;
  }
  return absl::OkStatus();
}

template <typename FrameProto>
void FillFrame(const Motion& motion, int frame, const Skeleton* skeleton, FrameProto* out) {
  if (motion.joint_count > 0)
    ToProto(motion.translation(frame, 0), out->mutable_root_translation());
  for (int j = 0; j < motion.joint_count; ++j)
    ToProto(motion.rotation(frame, j), out->add_rotations());
  out->mutable_joint_translations()->Clear();
  if (skeleton == nullptr || skeleton->size() != motion.joint_count) return;
  for (int j = 1; j < motion.joint_count; ++j) {
    const glm::dvec3& t = motion.translation(frame, j);
    if (t == skeleton->joints[j].rest.translation) continue;
    auto* entry = out->add_joint_translations();
    entry->set_joint(j);
    ToProto(t, entry->mutable_translation());
  }
}

}  // namespace

absl::StatusOr<v1::Skeleton> SkeletonToProto(const Skeleton& skeleton) {
  if (absl::Status status = skeleton.Validate(); !status.ok()) return status;
  const glm::dvec3& s = skeleton.root_parent.scale;
  if (std::abs(s.x - s.y) > 1e-9 * std::abs(s.x) || std::abs(s.x - s.z) > 1e-9 * std::abs(s.x)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "skeleton root_parent scale (%g, %g, %g) is not uniform; the wire format carries a "
        "uniform scale only",
        s.x, s.y, s.z));
  }
  v1::Skeleton out;
  for (const Joint& joint : skeleton.joints) {
    v1::Joint* j = out.add_joints();
    j->set_name(joint.name);
    j->set_parent(joint.parent);
    ToProto(joint.rest.translation, j->mutable_rest_translation());
    ToProto(joint.rest.rotation, j->mutable_rest_rotation());
    ToProto(joint.rest.scale, j->mutable_rest_scale());
  }
  ToProto(skeleton.root_parent.translation, out.mutable_root_parent_translation());
  ToProto(skeleton.root_parent.rotation, out.mutable_root_parent_rotation());
  out.set_root_parent_scale(static_cast<float>(s.x));
  return out;
}

absl::StatusOr<Skeleton> SkeletonFromProto(const v1::Skeleton& proto, std::string_view field) {
  if (proto.joints_size() == 0) return Invalid(field, "joints is empty");
  Skeleton skeleton;
  std::set<std::string> names;
  for (int i = 0; i < proto.joints_size(); ++i) {
    const v1::Joint& in = proto.joints(i);
    const std::string where = absl::StrFormat("%s.joints[%d]", field, i);
    if (in.name().empty()) return Invalid(where + ".name", "is empty");
    if (!names.insert(in.name()).second) {
      return Invalid(where + ".name",
                     absl::StrFormat("'%s' is used by an earlier joint", in.name()));
    }
    if (in.parent() < -1 || in.parent() >= i) {
      return Invalid(where + ".parent",
                     absl::StrFormat("%d is not -1 or the index of an earlier joint (joint '%s')",
                                     in.parent(), in.name()));
    }
    Joint joint;
    joint.name = in.name();
    joint.parent = in.parent();
    auto translation = FromProto(in.rest_translation(), [&] { return where + ".rest_translation"; });
    if (!translation.ok()) return translation.status();
    joint.rest.translation = *translation;
    if (in.has_rest_rotation()) {
      auto rotation = FromProto(in.rest_rotation(), [&] { return where + ".rest_rotation"; });
      if (!rotation.ok()) return rotation.status();
      joint.rest.rotation = *rotation;
    }
    if (in.has_rest_scale()) {
      auto scale = FromProto(in.rest_scale(), [&] { return where + ".rest_scale"; });
      if (!scale.ok()) return scale.status();
      if (!(scale->x > 0.0 && scale->y > 0.0 && scale->z > 0.0)) {
        return Invalid(where + ".rest_scale", absl::StrFormat("(%g, %g, %g) is not positive",
                                                              scale->x, scale->y, scale->z));
      }
      joint.rest.scale = *scale;
    }
    skeleton.joints.push_back(std::move(joint));
  }
  auto root_translation = FromProto(proto.root_parent_translation(), [&] {
    return std::string(field) + ".root_parent_translation";
  });
  if (!root_translation.ok()) return root_translation.status();
  skeleton.root_parent.translation = *root_translation;
  if (proto.has_root_parent_rotation()) {
    auto rotation = FromProto(proto.root_parent_rotation(),
                              [&] { return std::string(field) + ".root_parent_rotation"; });
    if (!rotation.ok()) return rotation.status();
    skeleton.root_parent.rotation = *rotation;
  }
  const float scale = proto.root_parent_scale();
  if (!std::isfinite(scale) || scale < 0.0f) {
    return Invalid(std::string(field) + ".root_parent_scale",
                   absl::StrFormat("%g is not positive (0 = unset = 1)", scale));
  }
  skeleton.root_parent.scale = glm::dvec3(scale == 0.0f ? 1.0 : static_cast<double>(scale));
  if (absl::Status status = skeleton.Validate(); !status.ok()) {
    return Invalid(field, std::string(status.message()));
  }
  return skeleton;
}

v1::Frame FrameToProto(const Motion& motion, int frame, int64_t index, int64_t capture_time_us,
                       const Skeleton* skeleton) {
  v1::Frame out;
  out.set_index(index);
  out.set_capture_time_us(capture_time_us);
  FillFrame(motion, frame, skeleton, &out);
  return out;
}

v1::RetargetedFrame RetargetedFrameToProto(const Motion& motion, int frame, int64_t input_index,
                                           int64_t capture_time_us, const Skeleton* skeleton) {
  v1::RetargetedFrame out;
  RetargetedFrameToProto(motion, frame, input_index, capture_time_us, &out, skeleton);
  return out;
}

void RetargetedFrameToProto(const Motion& motion, int frame, int64_t input_index,
                            int64_t capture_time_us, v1::RetargetedFrame* out,
                            const Skeleton* skeleton) {
  // Field by field rather than out->Clear(), which frees the root translation's
  // message (a singular message off an arena) and so costs an allocation an
  // answer; the rotations' messages are kept for add_rotations either way.
  out->set_input_index(input_index);
  out->set_capture_time_us(capture_time_us);
  out->clear_server_latency_us();
  out->clear_skipped_input_indices();
  out->mutable_rotations()->Clear();
  if (motion.joint_count == 0) out->clear_root_translation();
  FillFrame(motion, frame, skeleton, out);
}

absl::Status FrameFromProto(const v1::Frame& proto, const Skeleton& skeleton, Motion* motion,
                            FieldName field, double unit_tolerance) {
  return AppendFrame(proto, skeleton, motion, field, unit_tolerance);
}

absl::Status FrameFromProto(const v1::Frame& proto, const Skeleton& skeleton, Motion* motion,
                            std::string_view field, double unit_tolerance) {
  return AppendFrame(
      proto, skeleton, motion, [field] { return std::string(field); }, unit_tolerance);
}

absl::Status FrameFromProto(const v1::RetargetedFrame& proto, const Skeleton& skeleton,
                            Motion* motion, std::string_view field) {
  return AppendFrame(
      proto, skeleton, motion, [field] { return std::string(field); }, /*unit_tolerance=*/-1.0);
}

}  // namespace retarget
