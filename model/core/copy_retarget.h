// The "Copy" baseline (method.md): every canonical joint of the target takes
// the source joint's world rotation relative to its rest pose, and the root
// follows the source's root scaled by the ratio of hip heights above the feet.
#pragma once

#include "absl/status/statusor.h"
#include "model/core/animation.h"
#include "model/core/joint_map.h"
#include "model/core/motion.h"
#include "model/core/skeleton.h"

namespace retarget {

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
