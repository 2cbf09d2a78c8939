// BVH (Biovision Hierarchy) reading and writing.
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
// Reads a file (NotFound when it cannot be opened).
absl::StatusOr<Animation> ReadBvh(const std::string& path);

// BVH text for an animation; joints keep their channel layouts (joints without
// one get 6 channels on roots, 3 ZXY... rotation channels elsewhere).
absl::StatusOr<std::string> FormatBvh(const Animation& animation);
absl::Status WriteBvh(const Animation& animation, const std::string& path);

}  // namespace retarget
