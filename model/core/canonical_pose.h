// A pose of the 22 canonical joints free of any file's rest conventions, and
// the writer that puts such poses onto a target skeleton's full hierarchy.
// Every method (copy, the learned model) produces CanonicalPoses; this is the
// one place they become a target file's joint rotations.
#pragma once

#include <array>
#include <optional>
#include <vector>

#include <glm/gtc/quaternion.hpp>

#include "absl/status/statusor.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/joint_map.h"
#include "model/core/motion.h"
#include "model/core/skeleton.h"

namespace retarget {

struct CanonicalPose {
  // World position of the canonical Hips.
  glm::dvec3 hips_position{0.0};
  // Each canonical joint's world rotation relative to its rest world rotation
  // (identity everywhere = the rest pose).
  std::array<glm::dquat, kCanonicalJointCount> world_delta;

  CanonicalPose() { world_delta.fill(glm::dquat(1.0, 0.0, 0.0, 0.0)); }
};

class TargetPoseWriter {
 public:
  // InvalidArgument when the map does not fit the skeleton.
  static absl::StatusOr<TargetPoseWriter> Create(const Skeleton& target, const JointMap& map);

  // Writes `pose` as frame `frame` of `out` (a motion on the target skeleton).
  // Canonical joints take the pose's world delta; a non-canonical joint j takes
  // (*other_deltas)[j] when given and set, and otherwise keeps its rest local
  // rotation. Only the Hips joint's translation changes (solved through its
  // ancestors at their rest); other joints keep their rest translations.
  void Write(const CanonicalPose& pose, const std::vector<std::optional<glm::dquat>>* other_deltas,
             int frame, Motion* out) const;

  const Skeleton& target() const { return *target_; }

 private:
  TargetPoseWriter() = default;

  const Skeleton* target_ = nullptr;
  std::vector<int> driver_;  // canonical joint driving each target joint, or -1
  std::vector<Transform> rest_world_;
  int hips_ = -1;
  mutable std::vector<Transform> world_;  // scratch, one frame
};

}  // namespace retarget
