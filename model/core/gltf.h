// glTF 2.0 / GLB reading and writing of skinned characters (tinygltf).
#pragma once

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/animation.h"

namespace retarget {

struct GltfReadOptions {
  // A skin and an animation chosen by name or by decimal index; empty = the first.
  std::string skin;
  std::string animation;
  // Frames per second to resample the animation's keyframes at.
  double fps = 30.0;
};

struct GltfAnimationInfo {
  std::string name;
  double duration_seconds = 0.0;
};
struct GltfSkinInfo {
  std::string name;
  int joint_count = 0;
};
struct GltfContents {
  std::vector<GltfSkinInfo> skins;
  std::vector<GltfAnimationInfo> animations;
};

// Lists skins and animations of a .gltf/.glb.
absl::StatusOr<GltfContents> ListGltf(const std::string& path);

// Reads a skin's joints (rest TRS from the nodes) and one animation resampled at
// options.fps. A file without animations gives a one-frame rest motion.
absl::StatusOr<Animation> ReadGltf(const std::string& path, const GltfReadOptions& options);

// Writes `animation` as a new animation onto the character in `character_path`
// (its meshes, materials and skin kept); joints are matched by name.
absl::Status WriteGltfOntoCharacter(const Animation& animation, const std::string& character_path,
                                    const std::string& out_path);
// Writes a skeleton-only glTF (nodes + one animation, no mesh).
absl::Status WriteGltfSkeleton(const Animation& animation, const std::string& out_path);

}  // namespace retarget
