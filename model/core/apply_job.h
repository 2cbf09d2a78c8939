// One offline retargeting job: read a source clip and a target character,
// retarget, write the result. Shared by `retarget apply` and later the server's
// clip path, so every way in runs the same code.
#pragma once

#include <functional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/animation.h"
#include "model/core/foot_planting.h"
#include "model/core/joint_map.h"
#include "model/core/motion.h"
#include "model/core/motion_io.h"
#include "model/core/skeleton.h"

namespace retarget {

// kCopy: the copy baseline (copy_retarget.h). kModel: a learned model, which
// lives outside this LibTorch-free library and is plugged in as a
// ClipRetargeter (model/nn/model_retargeter.h makes one).
enum class RetargetMethod { kCopy, kModel };

absl::StatusOr<RetargetMethod> ParseRetargetMethod(const std::string& name);

// Retargets a whole clip onto `target`: the same contract as CopyRetarget (a
// motion on the target's full hierarchy with the source's frame count and fps).
using ClipRetargeter =
    std::function<absl::StatusOr<Motion>(const Animation& source, const JointMap& source_map,
                                         const Skeleton& target, const JointMap& target_map)>;

struct ApplyJob {
  RetargetMethod method = RetargetMethod::kCopy;
  std::string source_path;            // the motion to move (.bvh/.glb/.gltf)
  std::string target_path;            // any file of the target character: only its skeleton is used
  std::string out_path;               // result; glTF output onto a glTF target keeps its meshes
  std::string source_joint_map_path;  // optional JSON maps when names are not recognised
  std::string target_joint_map_path;
  MotionReadOptions source_options;
  MotionReadOptions target_options;
  // The frame of each file to take its reference pose from (-1: found,
  // reference_pose.h).
  int source_reference_frame = -1;
  int target_reference_frame = -1;
  // Or a file holding the reference pose: its first frame, on a skeleton with
  // the same joints as the side's file (a calibration take of the same rig);
  // empty: none. Not with the side's reference frame.
  std::string source_reference_pose_path;
  std::string target_reference_pose_path;
  // Receives one line per side whose conventions are not the project's (how
  // its reference pose, axes and unit were found; "DOUBTFUL" when no standing
  // pose was found). May be empty.
  std::function<void(const std::string&)> note;
  // Used for RetargetMethod::kModel (required then).
  ClipRetargeter model_retargeter;
  // Foot planting on the result (foot_planting.h), for every method; off
  // leaves the method's output exactly as it was.
  bool plant_feet = kPlantFeetByDefault;
  FootPlantingOptions planting;

  // Checks the fields before any file is touched.
  absl::Status Validate() const;
  // Runs the job and returns the retargeted animation (already written to out_path).
  absl::StatusOr<Animation> Run() const;
};

// The first frame of the file at `path` as a one-frame motion on `skeleton`,
// for its reference pose; InvalidArgument naming the file when its skeleton's
// joints are not `skeleton`'s (names in order) or it has no frame.
absl::StatusOr<Motion> ReferencePoseFromFile(const Skeleton& skeleton, const std::string& path,
                                             const MotionReadOptions& options);

// Maps an animation's skeleton with an optional user map file (empty path =
// automatic only; its motion shows the shape where neither names nor the rest
// pose do). Errors are prefixed with `label`; the mapping's advice to pass a
// map with "--joint-map" names `joint_map_flag` instead (apply has one per side).
absl::StatusOr<JointMap> MapSkeleton(const Animation& animation, const std::string& joint_map_path,
                                     const std::string& label,
                                     const std::string& joint_map_flag = "--joint-map");

}  // namespace retarget
