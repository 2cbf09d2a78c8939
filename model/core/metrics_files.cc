// ScoreAnimations: the file-level entry point of the metrics. Kept apart from
// metrics.cc so code using only the core metrics does not need the joint
// mapping to link.
#include "absl/strings/str_cat.h"
#include "model/core/joint_map.h"
#include "model/core/metrics.h"
#include "model/core/status_macros.h"

namespace retarget {
namespace {

absl::StatusOr<CanonicalClip> ToCanonical(const Animation& animation, const char* role) {
  absl::StatusOr<JointMap> map = MapToCanonical(animation.skeleton);
  if (!map.ok()) {
    return absl::Status(map.status().code(),
                        absl::StrCat(role, " '", animation.source, "': ", map.status().message()));
  }
  CanonicalClip clip;
  clip.world = CanonicalWorldTransforms(animation.skeleton, *map, animation.motion);
  clip.rest = CanonicalRestTransforms(animation.skeleton, *map);
  return clip;
}

}  // namespace

absl::StatusOr<std::vector<WindowScores>> ScoreAnimations(const Animation& pred,
                                                          const Animation& truth) {
  if (pred.motion.frame_count() != truth.motion.frame_count()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "prediction '", pred.source, "' has ", pred.motion.frame_count(),
        " frames but the ground truth '", truth.source, "' has ", truth.motion.frame_count()));
  }
  ASSIGN_OR_RETURN(CanonicalClip pred_clip, ToCanonical(pred, "prediction"));
  ASSIGN_OR_RETURN(CanonicalClip truth_clip, ToCanonical(truth, "ground truth"));
  ASSIGN_OR_RETURN(ClipScores scores, ScoreClip(pred_clip, truth_clip));
  return std::move(scores.windows);
}

}  // namespace retarget
