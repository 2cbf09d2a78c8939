// Checkpoints on disk: MODELS_DIR/<model-name>/<version>/{manifest.json, weights}.
// A version folder appears only complete: the writer fills
// MODELS_DIR/<name>/.tmp-<version>-<pid>-<random>/ and renames it into place
// (never over an existing version). Readers ignore anything that is not a
// numeric folder holding a manifest. No LibTorch here: the weights are an opaque
// file the nn layer writes and reads.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/checkpoint/manifest.h"

namespace retarget {

// Prefix of the writer's temporary folders.
inline constexpr char kTempVersionPrefix[] = ".tmp-";

// MODELS_DIR/<name>, after ValidateModelName.
absl::StatusOr<std::string> ModelDir(const std::string& models_dir, std::string_view name);

// Complete versions of a model, ascending. NotFound when the model folder does
// not exist (InvalidArgument for a bad name); an empty list when it has none.
absl::StatusOr<std::vector<int64_t>> ListVersions(const std::string& models_dir,
                                                  std::string_view name);

// Models with a valid name and at least one complete version, sorted.
// NotFound when models_dir does not exist.
absl::StatusOr<std::vector<std::string>> ListModels(const std::string& models_dir);

// The version folder for `path`: a version folder itself (it holds
// manifest.json) or a model folder, whose newest complete version is taken
// (numerically: 10 is newer than 9). NotFound when the path does not exist or
// the model has no complete version.
absl::StatusOr<std::string> ResolveModelPath(const std::string& path);

// MODELS_DIR/<name>/<version>, or the newest version when `version` is empty.
absl::StatusOr<std::string> ResolveModel(const std::string& models_dir, std::string_view name,
                                         std::optional<int64_t> version = std::nullopt);

struct LoadedCheckpoint {
  std::string dir;  // the version folder
  Manifest manifest;
  std::string weights_path;  // dir/manifest.weights_file, checksum verified
};

// Reads and validates a version folder:
//   NotFound            folder, manifest.json or weights file missing;
//   InvalidArgument     malformed manifest (names the file and the field), or a
//                       manifest whose version disagrees with a numeric folder name;
//   FailedPrecondition  unsupported manifest format_version;
//   DataLoss            weights size or SHA-256 differ from the manifest (truncated
//                       or corrupt).
absl::StatusOr<LoadedCheckpoint> ReadCheckpoint(const std::string& version_dir);

// Writes `bytes` to `path` (created or truncated) and fsyncs it. ResourceExhausted
// naming the path when the disk or quota is full (ENOSPC, EDQUOT, EFBIG); Internal
// for any other failure.
absl::Status WriteFileSynced(const std::filesystem::path& path, std::string_view bytes);

// Writes the weights into `weights_path` (a file that does not exist yet).
using WriteWeightsFn = std::function<absl::Status(const std::string& weights_path)>;

class CheckpointWriter {
 public:
  // Writes MODELS_DIR/<name>/<version>/ and returns its path. `version` empty
  // means the next one (newest + 1, or 1); a concurrent writer taking that
  // number makes this one retry with the next. An explicit version that exists
  // already gives AlreadyExists, and nothing is ever overwritten.
  // The writer fills in manifest.model_name, version, weights_sha256,
  // weights_size_bytes and (when empty) created_at; manifest.weights_file names
  // the file `write_weights` must create. On any failure the temporary folder
  // is removed.
  static absl::StatusOr<std::string> WriteVersion(const std::string& models_dir,
                                                  std::string_view name,
                                                  std::optional<int64_t> version, Manifest manifest,
                                                  const WriteWeightsFn& write_weights);
};

}  // namespace retarget
