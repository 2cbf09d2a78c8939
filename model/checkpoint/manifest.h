// manifest.json of one checkpoint version (MODELS_DIR/<name>/<version>/): what
// the weights are, what they were trained on and how to feed them.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "absl/status/statusor.h"
#include "model/core/joint_map.h"
#include "model/core/normalization.h"
#include "model/core/skeleton.h"

namespace retarget {

// The manifest format this code writes and the newest it reads.
inline constexpr int kManifestFormatVersion = 1;
inline constexpr char kManifestFileName[] = "manifest.json";

// A source or target skeleton of a checkpoint: either "any" (a model
// conditioned on the skeleton it is given) or one fixed skeleton with its map
// onto the canonical joints.
struct SkeletonSpec {
  bool any = true;
  std::string name;  // optional label, e.g. the character
  // Names, parents and rest transforms only (no BVH channels or End Sites).
  Skeleton skeleton;
  // Canonical joint name -> joint name in `skeleton`.
  std::map<std::string, std::string> joint_map;

  static SkeletonSpec Any() { return SkeletonSpec{}; }
  static SkeletonSpec Fixed(std::string name, const Skeleton& skeleton, const JointMap& map);
};

// Canonical name -> the joint each canonical joint is bound to (a synthesized
// joint names the joint it hangs off).
std::map<std::string, std::string> JointMapNames(const Skeleton& skeleton, const JointMap& map);

struct Manifest {
  int format_version = kManifestFormatVersion;
  std::string model_name;
  int64_t version = 0;
  std::string variant;  // e.g. "nkn"
  // The network's own config; opaque here, validated by model/nn.
  nlohmann::json network_config = nlohmann::json::object();
  SkeletonSpec source;
  SkeletonSpec target;
  Normalization normalization;
  int64_t training_step = 0;
  // Characters, held-out motions, fps, ... (free-form object).
  nlohmann::json data = nlohmann::json::object();
  // Metric name -> value (free-form object).
  nlohmann::json validation_scores = nlohmann::json::object();
  // A plain file name inside the version folder.
  std::string weights_file = "weights.pt";
  std::string weights_sha256;  // 64 lowercase hex digits
  int64_t weights_size_bytes = 0;
  std::string created_at;  // UTC, ISO 8601 ("2024-05-01T12:00:00Z")
};

nlohmann::json ManifestToJson(const Manifest& manifest);
// `source` (usually the file path) labels errors: "<source>: field 'x': ...".
// InvalidArgument for a missing or ill-typed field; FailedPrecondition for a
// format_version this code does not read.
absl::StatusOr<Manifest> ManifestFromJson(const nlohmann::json& json, std::string_view source);
// Parses the text first; malformed JSON is InvalidArgument.
absl::StatusOr<Manifest> ManifestFromText(std::string_view text, std::string_view source);

}  // namespace retarget
