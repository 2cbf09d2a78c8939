// BVH (Biovision Hierarchy) reading and writing.
//
// Reading: joints keep their OFFSET as rest translation (identity rest rotation,
// unit scale) and their CHANNELS layout; rotation channels compose in file order
// (R = R1 * R2 * R3 on column vectors, see euler.h); position channels set the
// named axes of the joint's local translation, which otherwise stays the OFFSET.
// Several ROOTs, any subset of the six channels on any joint, CRLF, tabs and a
// UTF-8 BOM are accepted.
#pragma once

#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/animation.h"

namespace retarget {

// Parses BVH text. `filename` only labels errors, which read
// "<filename>:<line>: <problem>" with code InvalidArgument.
absl::StatusOr<Animation> ParseBvh(std::string_view text, std::string_view filename);
// Reads a file (NotFound naming the path when it cannot be opened).
absl::StatusOr<Animation> ReadBvh(const std::string& path);

// BVH text for an animation. Joints keep their channel layouts; joints without
// one get "Xposition Yposition Zposition Zrotation Xrotation Yrotation" on roots
// and "Zrotation Xrotation Yrotation" elsewhere; incomplete layouts are completed
// and a joint whose translation leaves its rest value gets position channels.
// Rest rotations and root_parent (with a uniform scale) are baked in so that the
// written file gives the same world positions and its rest pose looks like the
// skeleton's. InvalidArgument for non-unit joint scales, non-uniform root_parent
// scale and names BVH cannot hold.
absl::StatusOr<std::string> FormatBvh(const Animation& animation);
absl::Status WriteBvh(const Animation& animation, const std::string& path);

}  // namespace retarget
