// glTF 2.0 / GLB reading and writing of skinned characters (tinygltf).
#pragma once

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/animation.h"

namespace retarget {

struct GltfReadOptions {
  // A skin and an animation chosen by name or, failing that, by decimal index;
  // empty = the first. NotFound listing the available ones when absent.
  std::string skin;
  std::string animation;
  // Frames per second to resample the animation's keyframes at, from the first
  // to the last key time over all channels of the animation.
  double fps = 30.0;
};

struct GltfWriteOptions {
  // Name of the animation written. WriteGltfOntoCharacter replaces a character
  // animation of the same name, so writing twice does not pile up copies.
  std::string animation_name = "retargeted";
  // WriteGltfOntoCharacter: keep the character's own animations beside the new
  // one (a viewer then offers all clips); false removes them.
  bool keep_existing_animations = true;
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

// Lists skins and animations of a .gltf/.glb (the kind is told by its content).
absl::StatusOr<GltfContents> ListGltf(const std::string& path);

// Reads a skin's joints and one animation resampled at options.fps.
//  - Joints are ordered parents first; names are the node names, or
//    "joint_<node>" for unnamed nodes (a repeated name gets "_<node>" appended).
//  - A joint's parent is its nearest ancestor node that is a joint of the skin;
//    non-joint nodes in between are folded into the child's rest and motion.
//  - Skeleton::root_parent is the world transform of the first root joint's
//    parent node (e.g. a Z-up armature node); other roots with a different
//    ancestor transform get the difference folded into their rest and motion.
//  - Rest = node TRS (or the decomposed matrix). Channels on joint nodes
//    (translation, rotation, scale; LINEAR, STEP, CUBICSPLINE) are sampled;
//    channels on other nodes and "weights" are ignored; joints without channels
//    keep their rest. Motion::scales is filled only when some joint's scale is
//    animated or its rest scale is not 1.
//  - A file without animations gives a one-frame rest motion.
// Errors: NotFound (file, skin, animation), InvalidArgument (malformed file,
// naming the node, skin, animation channel or accessor).
absl::StatusOr<Animation> ReadGltf(const std::string& path, const GltfReadOptions& options = {});

// Writes `animation` as a new animation (options.animation_name, LINEAR, one
// translation + rotation (+ scale when the motion has scales) channel per
// matched joint, keys at the motion's fps) onto the character in
// `character_path`, keeping its meshes, materials, skins and nodes. Joints are
// matched by node name (as ReadGltf names them); character joints not in the
// animation keep their rest. A root joint whose character node lies under
// other nodes gets its local transform re-expressed so that its world
// transform equals root_parent * local. out_path ending in .glb writes a GLB,
// .gltf a JSON file with all buffers embedded (external image files stay
// referenced by their relative URI).
absl::Status WriteGltfOntoCharacter(const Animation& animation, const std::string& character_path,
                                    const std::string& out_path,
                                    const GltfWriteOptions& options = {});

// Writes a skeleton-only glTF: one node per joint (under a "root_parent" node
// when Skeleton::root_parent is not identity), a skin over the joints, no mesh,
// and one animation. .glb or .gltf by extension as above.
absl::Status WriteGltfSkeleton(const Animation& animation, const std::string& out_path,
                               const GltfWriteOptions& options = {});

}  // namespace retarget
