#include "model/core/conformed_skeleton.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/core/copy_retarget.h"
#include "model/core/rotation.h"
#include "model/core/status_macros.h"

namespace retarget {
namespace {

bool IsUniform(const glm::dvec3& s) {
  // Float glTF scales (0.01 stored as 0.00999999977) are uniform to 1e-4.
  return std::abs(s.x - s.y) <= 1e-4 * std::abs(s.x) && std::abs(s.x - s.z) <= 1e-4 * std::abs(s.x);
}

// One frame as it is (the identity conversion).
void CopyFrame(const Motion& in, int frame, Motion* out, int out_frame) {
  const size_t n = static_cast<size_t>(in.joint_count);
  std::copy_n(in.rotations.begin() + frame * n, n, out->rotations.begin() + out_frame * n);
  std::copy_n(in.translations.begin() + frame * n, n, out->translations.begin() + out_frame * n);
}

}  // namespace

absl::StatusOr<ConformedSkeleton> ConformedSkeleton::Create(const Skeleton& original,
                                                            const JointMap& map,
                                                            const ReferencePose& reference) {
  RETURN_IF_ERROR(ValidateJointMap(original, map, "conformed"));
  const int n = original.size();
  if (static_cast<int>(reference.local_rotations.size()) != n) {
    return absl::InvalidArgumentError(
        absl::StrFormat("reference pose has %d joints, the skeleton %d",
                        reference.local_rotations.size(), n));
  }
  ConformedSkeleton out;
  out.original_ = original;
  out.reference_ = reference;
  out.conformed_map_ = map;
  out.identity_ = reference.IsIdentity() && original.root_parent.rotation == glm::dquat(1, 0, 0, 0) &&
                  original.root_parent.scale == glm::dvec3(1.0);
  for (int j = 0; j < n; ++j) {
    const Joint& joint = original.joints[j];
    // The reference must be the zero pose itself (a zero pose turned upright
    // keeps the project's axes but not its rotations).
    out.identity_ = out.identity_ && joint.rest.rotation == glm::dquat(1, 0, 0, 0) &&
                    joint.rest.scale == glm::dvec3(1.0) &&
                    reference.local_rotations[j] == glm::dquat(1, 0, 0, 0);
  }
  if (out.identity_) {
    out.conformed_ = original;
    return out;
  }
  if (!IsUniform(original.root_parent.scale)) {
    return absl::InvalidArgumentError(
        "the skeleton's root space has a non-uniform scale; it cannot be conformed");
  }
  const glm::dquat up_turn = SmallestRotation(glm::normalize(reference.up), glm::dvec3(0, 1, 0));
  const glm::dvec3 facing = up_turn * reference.forward;
  const glm::dquat yaw =
      SmallestRotation(glm::normalize(glm::dvec3(facing.x, 0.0, facing.z)), glm::dvec3(0, 0, 1));
  const glm::dquat world_turn = yaw * up_turn;
  const double s = reference.centimetres_per_unit;

  // The reference pose's world rotations and scales.
  std::vector<glm::dquat> ref_world(n);
  std::vector<double> world_scale(n);
  out.parent_turn_.resize(n);
  out.own_turn_.resize(n);
  out.parent_turn_inverse_.resize(n);
  out.own_turn_inverse_.resize(n);
  out.translation_scale_.resize(n);
  const glm::dquat root_turn = glm::normalize(up_turn * original.root_parent.rotation);
  for (int j = 0; j < n; ++j) {
    const Joint& joint = original.joints[j];
    if (!IsUniform(joint.rest.scale)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "joint '%s' has a non-uniform rest scale; it cannot be conformed", joint.name));
    }
    const bool root = joint.parent < 0;
    const glm::dquat parent_world =
        root ? original.root_parent.rotation : ref_world[joint.parent];
    const double parent_scale = root ? original.root_parent.scale.x : world_scale[joint.parent];
    ref_world[j] = glm::normalize(parent_world * reference.local_rotations[j]);
    world_scale[j] = parent_scale * joint.rest.scale.x;
    out.own_turn_[j] = glm::normalize(world_turn * ref_world[j]);
    out.parent_turn_[j] = root ? root_turn : out.own_turn_[joint.parent];
    out.own_turn_inverse_[j] = glm::inverse(out.own_turn_[j]);
    out.parent_turn_inverse_[j] = glm::inverse(out.parent_turn_[j]);
    out.translation_scale_[j] = s * parent_scale;
  }

  Skeleton& c = out.conformed_;
  c.joints = original.joints;
  c.root_parent = Transform();
  c.root_parent.translation = s * (up_turn * original.root_parent.translation);
  for (int j = 0; j < n; ++j) {
    Joint& joint = c.joints[j];
    joint.rest.rotation = glm::dquat(1, 0, 0, 0);
    joint.rest.scale = glm::dvec3(1.0);
    joint.rest.translation =
        out.translation_scale_[j] * (out.parent_turn_[j] * original.joints[j].rest.translation);
    if (joint.end_site) {
      joint.end_site = s * world_scale[j] * (out.own_turn_[j] * *joint.end_site);
    }
  }
  for (CanonicalBinding& b : out.conformed_map_.bindings) {
    b.local_offset = s * world_scale[b.joint] * (out.own_turn_[b.joint] * b.local_offset);
  }
  // A frame's floor onto the reference pose's ground, where copy's root rule
  // takes it to be (a capture's zero pose need not stand on its floor): the
  // roots' translations in frames move by this, the rest does not.
  const double ground = RestGround(CanonicalRestTransforms(c, out.conformed_map_));
  out.floor_offset_ = glm::dvec3(0.0, ground - s * reference.floor, 0.0);
  return out;
}

void ConformedSkeleton::ConformFrame(const Motion& in, int frame, Motion* out,
                                     int out_frame) const {
  if (identity_) return CopyFrame(in, frame, out, out_frame);
  const int n = original_.size();
  const glm::dquat identity(1, 0, 0, 0);
  for (int j = 0; j < n; ++j) {
    // A joint other than a root in its reference rotation or at its rest
    // offset maps onto the conformed rest exactly (not up to the turns'
    // rounding). A root's conformed rotation also carries the file's heading.
    const bool root = original_.joints[j].parent < 0;
    const glm::dquat& q = in.rotation(frame, j);
    out->rotation(out_frame, j) =
        !root && q == reference_.local_rotations[j]
            ? identity
            : glm::normalize(parent_turn_[j] * q * own_turn_inverse_[j]);
    const glm::dvec3& t = in.translation(frame, j);
    out->translation(out_frame, j) =
        !root && t == original_.joints[j].rest.translation
            ? conformed_.joints[j].rest.translation
            : translation_scale_[j] * (parent_turn_[j] * t) + (root ? floor_offset_ : glm::dvec3(0.0));
  }
}

void ConformedSkeleton::RestoreFrame(const Motion& in, int frame, Motion* out,
                                     int out_frame) const {
  if (identity_) return CopyFrame(in, frame, out, out_frame);
  const int n = original_.size();
  const glm::dquat identity(1, 0, 0, 0);
  for (int j = 0; j < n; ++j) {
    // The conformed rest of a joint other than a root comes back as its
    // reference rotation and rest offset exactly (a joint no method moves
    // keeps the file's values).
    const bool root = original_.joints[j].parent < 0;
    const glm::dquat& q = in.rotation(frame, j);
    out->rotation(out_frame, j) =
        !root && q == identity ? reference_.local_rotations[j]
                               : glm::normalize(parent_turn_inverse_[j] * q * own_turn_[j]);
    const glm::dvec3& t = in.translation(frame, j);
    out->translation(out_frame, j) =
        !root && t == conformed_.joints[j].rest.translation
            ? original_.joints[j].rest.translation
            : (parent_turn_inverse_[j] * (root ? t - floor_offset_ : t)) / translation_scale_[j];
  }
}

Motion ConformedSkeleton::Conform(const Motion& motion) const {
  if (identity_) return motion;
  Motion out = RestMotion(conformed_, motion.frame_count(), motion.fps);
  for (int f = 0; f < motion.frame_count(); ++f) ConformFrame(motion, f, &out, f);
  return out;
}

Motion ConformedSkeleton::Restore(const Motion& motion) const {
  if (identity_) return motion;
  Motion out = RestMotion(original_, motion.frame_count(), motion.fps);
  for (int f = 0; f < motion.frame_count(); ++f) RestoreFrame(motion, f, &out, f);
  out.scales.clear();
  return out;
}

absl::StatusOr<ConformedSkeleton> ConformSkeleton(const Skeleton& skeleton, const JointMap& map,
                                                  const Motion* motion,
                                                  const ReferenceOptions& options,
                                                  const std::string& label) {
  absl::StatusOr<ReferencePose> reference = FindReferencePose(skeleton, map, motion, options);
  absl::StatusOr<ConformedSkeleton> conformed =
      reference.ok() ? ConformedSkeleton::Create(skeleton, map, *reference)
                     : absl::StatusOr<ConformedSkeleton>(reference.status());
  if (!conformed.ok()) return Prefixed(conformed.status(), label);
  return conformed;
}

absl::StatusOr<ConformedPair> ConformPair(const Skeleton& source, const JointMap& source_map,
                                          const ReferencePose& source_reference,
                                          const Skeleton& target, const JointMap& target_map,
                                          const ReferencePose& target_reference) {
  ASSIGN_OR_RETURN(ConformedSkeleton source_side,
                   ConformedSkeleton::Create(source, source_map, source_reference));
  ASSIGN_OR_RETURN(ConformedSkeleton target_side,
                   ConformedSkeleton::Create(target, target_map, target_reference));
  if (source_side.identity() && target_side.identity()) {
    return ConformedPair{std::move(source_side), std::move(target_side)};
  }
  const auto straightened = [](const Skeleton& skeleton, const JointMap& map,
                                const ReferencePose& reference, const char* other) {
    return ConformedSkeleton::Create(
        skeleton, map,
        StraightenedReference(skeleton, map, reference,
                              absl::StrCat("to the canonical directions, as the ", other, "'s")));
  };
  if (!source_reference.straightened) {
    ASSIGN_OR_RETURN(source_side, straightened(source, source_map, source_reference, "target"));
  }
  if (!target_reference.straightened) {
    ASSIGN_OR_RETURN(target_side, straightened(target, target_map, target_reference, "source"));
  }
  return ConformedPair{std::move(source_side), std::move(target_side)};
}

}  // namespace retarget
