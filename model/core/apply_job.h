// One offline retargeting job: read a source clip and a target character,
// retarget, write the result. Shared by `retarget apply` and later the server's
// clip path, so every way in runs the same code.
#pragma once

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/animation.h"
#include "model/core/joint_map.h"
#include "model/core/motion_io.h"

namespace retarget {

enum class RetargetMethod { kCopy };

absl::StatusOr<RetargetMethod> ParseRetargetMethod(const std::string& name);

struct ApplyJob {
  RetargetMethod method = RetargetMethod::kCopy;
  std::string source_path;            // the motion to move (.bvh/.glb/.gltf)
  std::string target_path;            // any file of the target character: only its skeleton is used
  std::string out_path;               // result; glTF output onto a glTF target keeps its meshes
  std::string source_joint_map_path;  // optional JSON maps when names are not recognised
  std::string target_joint_map_path;
  MotionReadOptions source_options;
  MotionReadOptions target_options;

  // Checks the fields before any file is touched.
  absl::Status Validate() const;
  // Runs the job and returns the retargeted animation (already written to out_path).
  absl::StatusOr<Animation> Run() const;
};

// Maps a skeleton with an optional user map file (empty path = automatic only).
// Errors are prefixed with `label`; the mapping's advice to pass a map with
// "--joint-map" names `joint_map_flag` instead (apply has one per side).
absl::StatusOr<JointMap> MapSkeleton(const Skeleton& skeleton, const std::string& joint_map_path,
                                     const std::string& label,
                                     const std::string& joint_map_flag = "--joint-map");

}  // namespace retarget
