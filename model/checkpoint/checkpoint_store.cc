#include "model/checkpoint/checkpoint_store.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/checkpoint/model_name.h"
#include "model/checkpoint/sha256.h"
#include "model/core/status_macros.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;

std::string ErrnoText(int error) { return std::strerror(error); }

// A full disk or quota (ENOSPC, EDQUOT, EFBIG) is ResourceExhausted, so a caller can
// tell "make room" from a bug; anything else is Internal.
absl::Status WriteError(const fs::path& path, const char* what, int error) {
  const std::string message = absl::StrCat(path.string(), ": ", what, ": ", ErrnoText(error));
  if (error == ENOSPC || error == EDQUOT || error == EFBIG) {
    return absl::ResourceExhaustedError(absl::StrCat(message, " (the disk or quota is full)"));
  }
  return absl::InternalError(message);
}

bool IsDir(const fs::path& path) {
  std::error_code ec;
  return fs::is_directory(path, ec);
}

bool IsRegularFile(const fs::path& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec);
}

// Complete versions directly under a model folder, ascending.
absl::StatusOr<std::vector<int64_t>> VersionsIn(const fs::path& model_dir) {
  std::error_code ec;
  if (!fs::is_directory(model_dir, ec)) {
    return absl::NotFoundError(absl::StrCat(model_dir.string(), ": no such model folder"));
  }
  std::vector<int64_t> versions;
  // Stepped with an error code: a range-for's ++ throws when the folder
  // changes under it, and this runs on the server's loader thread.
  for (fs::directory_iterator it(model_dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::optional<int64_t> version = ParseVersionName(it->path().filename().string());
    if (!version.has_value()) continue;  // temp folders, stray files, "007"
    if (!IsDir(it->path()) || !IsRegularFile(it->path() / kManifestFileName)) continue;
    versions.push_back(*version);
  }
  if (ec) {
    return absl::UnavailableError(
        absl::StrCat(model_dir.string(), ": cannot list: ", ec.message()));
  }
  std::sort(versions.begin(), versions.end());
  return versions;
}

absl::Status SyncPath(const fs::path& path, bool directory) {
  const int fd = ::open(path.c_str(), (directory ? O_DIRECTORY : 0) | O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    return absl::InternalError(absl::StrCat(path.string(), ": open for fsync: ", ErrnoText(errno)));
  }
  const int rc = ::fsync(fd);
  const int error = errno;
  ::close(fd);
  if (rc != 0) {
    return absl::InternalError(absl::StrCat(path.string(), ": fsync: ", ErrnoText(error)));
  }
  return absl::OkStatus();
}

// rename(2) that fails with EEXIST/ENOTEMPTY instead of replacing `to`.
int RenameNoReplace(const fs::path& from, const fs::path& to) {
#ifdef RENAME_NOREPLACE
  if (::renameat2(AT_FDCWD, from.c_str(), AT_FDCWD, to.c_str(), RENAME_NOREPLACE) == 0) return 0;
  if (errno != EINVAL && errno != ENOSYS) return -1;
#endif
  // Filesystems without RENAME_NOREPLACE: rename(2) never replaces a non-empty
  // folder, and a version folder is never empty; refuse any existing path first.
  struct stat st;
  if (::lstat(to.c_str(), &st) == 0) {
    errno = EEXIST;
    return -1;
  }
  return ::rename(from.c_str(), to.c_str());
}

std::string UtcNow() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  ::gmtime_r(&now, &tm);
  char buffer[32];
  std::strftime(buffer, sizeof(buffer), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buffer;
}

std::string RandomSuffix() {
  static thread_local std::mt19937_64 rng(std::random_device{}() ^
                                          (static_cast<uint64_t>(::getpid()) << 32));
  return absl::StrFormat("%016x", rng());
}

// Removes the temporary folder unless Release()d.
class TempDirGuard {
 public:
  explicit TempDirGuard(fs::path path) : path_(std::move(path)) {}
  ~TempDirGuard() {
    if (!path_.empty()) {
      std::error_code ec;
      fs::remove_all(path_, ec);
    }
  }
  void Release() { path_.clear(); }

 private:
  fs::path path_;
};

}  // namespace

absl::StatusOr<std::string> ModelDir(const std::string& models_dir, std::string_view name) {
  RETURN_IF_ERROR(ValidateModelName(name));
  return (fs::path(models_dir) / std::string(name)).string();
}

absl::StatusOr<std::vector<int64_t>> ListVersions(const std::string& models_dir,
                                                  std::string_view name) {
  ASSIGN_OR_RETURN(std::string model_dir, ModelDir(models_dir, name));
  return VersionsIn(model_dir);
}

absl::StatusOr<std::vector<std::string>> ListModels(const std::string& models_dir) {
  std::error_code ec;
  if (!fs::is_directory(models_dir, ec)) {
    return absl::NotFoundError(absl::StrCat(models_dir, ": no such models folder"));
  }
  std::vector<std::string> names;
  for (fs::directory_iterator it(models_dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (!ValidateModelName(name).ok() || !IsDir(it->path())) continue;
    absl::StatusOr<std::vector<int64_t>> versions = VersionsIn(it->path());
    if (versions.ok() && !versions->empty()) names.push_back(name);
  }
  if (ec) return absl::UnavailableError(absl::StrCat(models_dir, ": cannot list: ", ec.message()));
  std::sort(names.begin(), names.end());
  return names;
}

absl::StatusOr<std::string> ResolveModelPath(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return absl::NotFoundError(absl::StrCat(path, ": no such model"));
  if (!fs::is_directory(path, ec)) {
    return absl::NotFoundError(
        absl::StrCat(path, ": not a model folder (expected MODELS_DIR/<name>[/<version>])"));
  }
  if (fs::exists(fs::path(path) / kManifestFileName, ec)) return path;
  ASSIGN_OR_RETURN(std::vector<int64_t> versions, VersionsIn(path));
  if (versions.empty()) {
    return absl::NotFoundError(
        absl::StrCat(path, ": no complete checkpoint version (expected numeric folders holding ",
                     kManifestFileName, ")"));
  }
  return (fs::path(path) / std::to_string(versions.back())).string();
}

absl::StatusOr<std::string> ResolveModel(const std::string& models_dir, std::string_view name,
                                         std::optional<int64_t> version) {
  ASSIGN_OR_RETURN(std::string model_dir, ModelDir(models_dir, name));
  if (!version.has_value()) return ResolveModelPath(model_dir);
  if (*version < 1) return absl::InvalidArgumentError(absl::StrCat("bad version ", *version));
  const fs::path dir = fs::path(model_dir) / std::to_string(*version);
  if (!IsDir(dir)) return absl::NotFoundError(absl::StrCat(dir.string(), ": no such version"));
  return dir.string();
}

absl::StatusOr<LoadedCheckpoint> ReadCheckpoint(const std::string& version_dir) {
  const fs::path dir(version_dir);
  if (!IsDir(dir)) {
    return absl::NotFoundError(absl::StrCat(version_dir, ": no such checkpoint folder"));
  }
  const fs::path manifest_path = dir / kManifestFileName;
  if (!IsRegularFile(manifest_path)) {
    return absl::NotFoundError(absl::StrCat(
        manifest_path.string(), ": missing (not a checkpoint folder, or an incomplete one)"));
  }
  std::ifstream in(manifest_path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(
        absl::StrCat(manifest_path.string(), ": cannot open: ", ErrnoText(errno)));
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  LoadedCheckpoint loaded;
  loaded.dir = version_dir;
  ASSIGN_OR_RETURN(loaded.manifest, ManifestFromText(buffer.str(), manifest_path.string()));
  const Manifest& m = loaded.manifest;
  const std::optional<int64_t> folder_version = ParseVersionName(dir.filename().string());
  if (folder_version.has_value() && *folder_version != m.version) {
    return absl::InvalidArgumentError(
        absl::StrCat(manifest_path.string(), ": field 'version': ", m.version,
                     " does not match the folder name '", dir.filename().string(), "'"));
  }
  const fs::path weights = dir / m.weights_file;
  if (!IsRegularFile(weights)) {
    return absl::NotFoundError(absl::StrCat(weights.string(), ": weights file missing (named by ",
                                            kManifestFileName, ")"));
  }
  ASSIGN_OR_RETURN(FileDigest digest, Sha256File(weights.string()));
  if (digest.size_bytes != m.weights_size_bytes) {
    return absl::DataLossError(absl::StrCat(weights.string(), ": ", digest.size_bytes,
                                            " bytes, but the manifest says ", m.weights_size_bytes,
                                            " (truncated or replaced)"));
  }
  if (digest.sha256 != m.weights_sha256) {
    return absl::DataLossError(absl::StrCat(weights.string(), ": SHA-256 ", digest.sha256,
                                            " does not match the manifest's ", m.weights_sha256,
                                            " (corrupt)"));
  }
  loaded.weights_path = weights.string();
  return loaded;
}

absl::StatusOr<std::string> CheckpointWriter::WriteVersion(const std::string& models_dir,
                                                           std::string_view name,
                                                           std::optional<int64_t> version,
                                                           Manifest manifest,
                                                           const WriteWeightsFn& write_weights) {
  ASSIGN_OR_RETURN(const std::string model_dir_string, ModelDir(models_dir, name));
  const fs::path model_dir(model_dir_string);
  if (version.has_value() && *version < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("checkpoint version must be >= 1, got ", *version));
  }
  if (manifest.weights_file.empty() || manifest.weights_file == kManifestFileName ||
      !ValidateModelName(manifest.weights_file).ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("weights_file '", manifest.weights_file, "' must be a plain file name"));
  }
  std::error_code ec;
  if (!IsDir(models_dir)) {
    return absl::NotFoundError(absl::StrCat(models_dir, ": no such models folder"));
  }
  fs::create_directories(model_dir, ec);
  if (ec) {
    return absl::InternalError(absl::StrCat(model_dir.string(), ": cannot create: ", ec.message()));
  }

  int64_t target = 0;
  if (version.has_value()) {
    target = *version;
    if (fs::exists(model_dir / std::to_string(target), ec)) {
      return absl::AlreadyExistsError(
          absl::StrCat((model_dir / std::to_string(target)).string(), ": version exists already"));
    }
  } else {
    ASSIGN_OR_RETURN(std::vector<int64_t> versions, VersionsIn(model_dir));
    target = versions.empty() ? 1 : versions.back() + 1;
  }

  const fs::path temp =
      model_dir / absl::StrCat(kTempVersionPrefix, target, "-", ::getpid(), "-", RandomSuffix());
  if (::mkdir(temp.c_str(), 0755) != 0) {
    return absl::InternalError(absl::StrCat(temp.string(), ": cannot create: ", ErrnoText(errno)));
  }
  TempDirGuard guard(temp);

  const fs::path weights = temp / manifest.weights_file;
  RETURN_IF_ERROR(write_weights(weights.string()));
  if (!IsRegularFile(weights)) {
    return absl::InternalError(
        absl::StrCat(weights.string(), ": the weights writer did not create the file"));
  }
  RETURN_IF_ERROR(SyncPath(weights, /*directory=*/false));
  ASSIGN_OR_RETURN(FileDigest digest, Sha256File(weights.string()));
  manifest.model_name = std::string(name);
  manifest.weights_sha256 = digest.sha256;
  manifest.weights_size_bytes = digest.size_bytes;
  if (manifest.created_at.empty()) manifest.created_at = UtcNow();

  constexpr int kMaxAttempts = 64;
  for (int attempt = 0; attempt < kMaxAttempts; ++attempt) {
    manifest.version = target;
    const nlohmann::json json = ManifestToJson(manifest);
    // The writer must never produce what the reader refuses.
    RETURN_IF_ERROR(ManifestFromJson(json, (temp / kManifestFileName).string()).status());
    RETURN_IF_ERROR(WriteFileSynced(temp / kManifestFileName, json.dump(2) + "\n"));
    RETURN_IF_ERROR(SyncPath(temp, /*directory=*/true));
    const fs::path final_dir = model_dir / std::to_string(target);
    if (RenameNoReplace(temp, final_dir) == 0) {
      guard.Release();
      RETURN_IF_ERROR(SyncPath(model_dir, /*directory=*/true));
      return final_dir.string();
    }
    const int error = errno;
    if (error != EEXIST && error != ENOTEMPTY) {
      return absl::InternalError(absl::StrCat("rename ", temp.string(), " -> ", final_dir.string(),
                                              ": ", ErrnoText(error)));
    }
    if (version.has_value()) {
      return absl::AlreadyExistsError(absl::StrCat(final_dir.string(), ": version exists already"));
    }
    ASSIGN_OR_RETURN(std::vector<int64_t> versions, VersionsIn(model_dir));
    target = std::max(target + 1, versions.empty() ? int64_t{1} : versions.back() + 1);
  }
  return absl::AbortedError(absl::StrCat(
      model_dir.string(), ": gave up finding a free version after ", kMaxAttempts, " attempts"));
}

absl::Status WriteFileSynced(const std::filesystem::path& path, std::string_view text) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return WriteError(path, "cannot create", errno);
  size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int error = errno;
      ::close(fd);
      return WriteError(path, "write", error);
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const int error = errno;
    ::close(fd);
    return WriteError(path, "fsync", error);
  }
  if (::close(fd) != 0) {
    return WriteError(path, "close", errno);
  }
  return absl::OkStatus();
}

}  // namespace retarget
