#include "model/core/motion_io.h"

#include <algorithm>
#include <cctype>
#include <filesystem>

#include "absl/strings/str_format.h"
#include "model/core/bvh.h"
#include "model/core/status_macros.h"

namespace retarget {

absl::StatusOr<MotionFormat> FormatOfPath(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".bvh") return MotionFormat::kBvh;
  if (ext == ".glb" || ext == ".gltf") return MotionFormat::kGltf;
  if (ext.empty()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: no file extension (expected .bvh, .glb or .gltf)", path));
  }
  return absl::InvalidArgumentError(absl::StrFormat(
      "%s: unsupported file extension '%s' (expected .bvh, .glb or .gltf)", path, ext));
}

absl::StatusOr<Animation> ReadMotionFile(const std::string& path,
                                         const MotionReadOptions& options) {
  ASSIGN_OR_RETURN(const MotionFormat format, FormatOfPath(path));
  if (format == MotionFormat::kBvh) return ReadBvh(path);
  return ReadGltf(path, options.gltf);
}

absl::Status WriteMotionFile(const Animation& animation, const std::string& out_path,
                             const std::string& character_path) {
  ASSIGN_OR_RETURN(const MotionFormat format, FormatOfPath(out_path));
  if (format == MotionFormat::kBvh) return WriteBvh(animation, out_path);
  if (!character_path.empty()) {
    auto character_format = FormatOfPath(character_path);
    if (character_format.ok() && *character_format == MotionFormat::kGltf) {
      return WriteGltfOntoCharacter(animation, character_path, out_path);
    }
  }
  return WriteGltfSkeleton(animation, out_path);
}

}  // namespace retarget
