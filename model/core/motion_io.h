// Reading and writing motion files by extension (.bvh, .glb, .gltf).
#pragma once

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/animation.h"
#include "model/core/gltf.h"

namespace retarget {

enum class MotionFormat { kBvh, kGltf };

// The format a path's extension names (case-insensitive); InvalidArgument for
// any other extension.
absl::StatusOr<MotionFormat> FormatOfPath(const std::string& path);

struct MotionReadOptions {
  // Used for glTF input only (skin/animation choice and resampling rate).
  GltfReadOptions gltf;
};

absl::StatusOr<Animation> ReadMotionFile(const std::string& path,
                                         const MotionReadOptions& options = {});

// Writes `animation` to `out_path`. For glTF output, `character_path` (when it
// is a glTF file) supplies the meshes and skin the animation is written onto;
// otherwise a skeleton-only glTF is written.
absl::Status WriteMotionFile(const Animation& animation, const std::string& out_path,
                             const std::string& character_path = "");

}  // namespace retarget
