// A skeleton re-expressed in the project's conventions: Y up, its reference
// pose (reference_pose.h) as its zero pose facing +Z, centimetres. Copy, the
// features, the learned model, foot planting and the body ratios all assume
// those conventions; conforming a skeleton at the way in and restoring the
// result at the way out lets every one of them take any capture file.
//
// The conversion is exact and per joint: with G_j = A * Wref_j (A: the file's
// world onto the project's, turning its up onto +Y and the reference's facing
// onto +Z; Wref_j: joint j's world rotation in the reference pose) and, for the
// root's parent, G_root_parent = U * root_parent.rotation (U: up onto +Y only,
// so the file's heading is kept: a motion comes back in its own world, never
// turned about the vertical),
//   conformed local rotation    = G_parent * local rotation * inverse(G_j)
//   conformed local translation = s * scale_parent * G_parent * local translation
// (s: centimetres per file unit, scale_parent: the parent's accumulated world
// scale). World positions are the file's times s, turned by U; the conformed
// zero pose is the reference pose; in frames the roots also move vertically so
// the file's floor (ReferencePose::floor) lies at the conformed rest's ground.
// Restoring inverts it exactly, so a result
// is written in the target file's own rest, axes, units and channel layout.
// A skeleton already in the conventions (Mixamo's) is left as it is, bit for
// bit.
#pragma once

#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>

#include "absl/status/statusor.h"
#include "model/core/joint_map.h"
#include "model/core/motion.h"
#include "model/core/reference_pose.h"
#include "model/core/skeleton.h"

namespace retarget {

class ConformedSkeleton {
 public:
  // InvalidArgument when the map or the reference does not fit the skeleton,
  // or a joint has a non-uniform scale (no rigid conversion exists then).
  static absl::StatusOr<ConformedSkeleton> Create(const Skeleton& original, const JointMap& map,
                                                  const ReferencePose& reference);

  const Skeleton& original() const { return original_; }
  // The skeleton in the project's conventions (same joints, names, parents and
  // channel layouts) and its joint map.
  const Skeleton& skeleton() const { return conformed_; }
  const JointMap& map() const { return conformed_map_; }
  const ReferencePose& reference() const { return reference_; }
  // True when nothing is converted (conformed == original).
  bool identity() const { return identity_; }

  // Frame `frame` of `in` (a motion on the original skeleton) as frame
  // `out_frame` of `out` (a motion on the conformed one, sized by the caller).
  void ConformFrame(const Motion& in, int frame, Motion* out, int out_frame) const;
  // The inverse: a conformed frame back onto the original skeleton.
  void RestoreFrame(const Motion& in, int frame, Motion* out, int out_frame) const;
  // Whole motions (fps kept; scales dropped: the rest scales are in the
  // conformed translations, and restored as the rest's).
  Motion Conform(const Motion& motion) const;
  Motion Restore(const Motion& motion) const;

 private:
  ConformedSkeleton() = default;

  Skeleton original_;
  Skeleton conformed_;
  JointMap conformed_map_;
  ReferencePose reference_;
  bool identity_ = true;
  // Per joint: G of its parent (G_root_parent for a root) and its own, their
  // inverses, and s * the parent's world scale.
  std::vector<glm::dquat> parent_turn_, own_turn_, parent_turn_inverse_, own_turn_inverse_;
  std::vector<double> translation_scale_;
  // Added to a root's conformed translation in frames (not the rest): moves
  // the reference's floor onto the conformed rest's ground.
  glm::dvec3 floor_offset_{0.0};
};

// The two sides of a retarget, conformed so that their references agree. Two
// skeletons already in the project's conventions (identity: Mixamo
// characters, whose bind poses are the convention the paired ground truth
// follows) keep their zero poses bit for bit. Otherwise a side whose
// reference was taken as it is (a zero pose, a T-pose frame) is straightened
// to the exact canonical directions as a derived one is: a creature's
// bent-knee bind pose beside a capture's straightened stance would otherwise
// bend the knees of every frame by the difference.
struct ConformedPair {
  ConformedSkeleton source;
  ConformedSkeleton target;
};
absl::StatusOr<ConformedPair> ConformPair(const Skeleton& source, const JointMap& source_map,
                                          const ReferencePose& source_reference,
                                          const Skeleton& target, const JointMap& target_map,
                                          const ReferencePose& target_reference);

// FindReferencePose + Create; errors are prefixed with `label` ("source file
// 'walk.bvh'").
absl::StatusOr<ConformedSkeleton> ConformSkeleton(const Skeleton& skeleton, const JointMap& map,
                                                  const Motion* motion,
                                                  const ReferenceOptions& options,
                                                  const std::string& label);

}  // namespace retarget
