#include "model/core/dataset.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <system_error>

#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"
#include "model/core/bvh.h"
#include "model/core/joint_map.h"
#include "model/core/resample.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;

// Prefixes a status message with `path` unless it already names it.
absl::Status WithPath(const absl::Status& status, const std::string& path) {
  if (status.message().find(path) != absl::string_view::npos) return status;
  return absl::Status(status.code(), absl::StrFormat("%s: %s", path, status.message()));
}

absl::StatusOr<Clip> LoadClip(const DatasetSpec& spec, const std::string& character,
                              const std::string& motion, const std::string& path) {
  auto animation = ReadBvh(path);
  if (!animation.ok()) return WithPath(animation.status(), path);
  Motion frames = std::move(animation->motion);
  if (spec.fps > 0.0 && frames.fps != spec.fps) {
    auto resampled = ResampleMotion(frames, spec.fps);
    if (!resampled.ok()) return WithPath(resampled.status(), path);
    frames = std::move(*resampled);
  }
  auto map = MapToCanonical(animation->skeleton);
  if (!map.ok()) return WithPath(map.status(), path);

  Clip clip;
  clip.character = character;
  clip.motion = motion;
  clip.path = path;
  clip.fps = frames.fps;
  clip.frame_count = frames.frame_count();
  clip.canonical_world = CanonicalWorldTransforms(animation->skeleton, *map, frames);
  clip.canonical_rest = CanonicalRestTransforms(animation->skeleton, *map);
  FeatureOptions options;
  options.fps = clip.fps;
  options.facing_time_constant_s = spec.facing_time_constant_s;
  auto features = ExtractClipFeatures(clip.canonical_world, clip.canonical_rest, options);
  if (!features.ok()) return WithPath(features.status(), path);
  clip.features = std::move(*features);
  return clip;
}

}  // namespace

int Dataset::Find(const std::string& character, const std::string& motion) const {
  for (size_t i = 0; i < clips.size(); ++i) {
    if (clips[i].character == character && clips[i].motion == motion) return static_cast<int>(i);
  }
  return -1;
}

absl::StatusOr<std::vector<std::string>> ListMotions(const std::string& root,
                                                     const std::string& character) {
  const fs::path folder = fs::path(root) / character;
  std::error_code error;
  if (!fs::is_directory(folder, error)) {
    return absl::NotFoundError(absl::StrFormat("%s: character folder not found", folder.string()));
  }
  std::vector<std::string> motions;
  for (fs::directory_iterator it(folder, error), end; !error && it != end; it.increment(error)) {
    const fs::path& p = it->path();
    if (p.extension() == ".bvh" && it->is_regular_file(error)) motions.push_back(p.stem().string());
  }
  if (error) {
    return absl::PermissionDeniedError(
        absl::StrFormat("%s: cannot list: %s", folder.string(), error.message()));
  }
  std::sort(motions.begin(), motions.end());
  return motions;
}

absl::StatusOr<std::vector<std::string>> ReadMotionList(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrFormat("%s: cannot open motion list", path));
  std::vector<std::string> motions;
  std::string line;
  while (std::getline(in, line)) {
    absl::string_view name = absl::StripAsciiWhitespace(line);
    if (name.empty() || name.front() == '#') continue;
    absl::ConsumeSuffix(&name, ".bvh");
    motions.emplace_back(name.data(), name.size());
  }
  return motions;
}

absl::StatusOr<std::vector<std::string>> ReadValidationMotions(const std::string& root) {
  return ReadMotionList((fs::path(root) / "validation_motions.txt").string());
}

absl::StatusOr<Dataset> LoadDataset(const DatasetSpec& spec) {
  if (spec.characters.empty()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("dataset %s: no characters requested", spec.root));
  }
  if (spec.train_window <= 0 || spec.train_stride <= 0 || spec.test_window <= 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("dataset %s: windows must be positive (train_window %d, train_stride %d, "
                        "test_window %d)",
                        spec.root, spec.train_window, spec.train_stride, spec.test_window));
  }
  if (spec.fps < 0.0) {
    return absl::InvalidArgumentError(absl::StrFormat("dataset %s: fps %g", spec.root, spec.fps));
  }
  std::error_code error;
  if (!fs::is_directory(spec.root, error)) {
    return absl::NotFoundError(absl::StrFormat("%s: dataset root folder not found", spec.root));
  }
  const std::set<std::string> excluded(spec.exclude_motions.begin(), spec.exclude_motions.end());

  Dataset dataset;
  dataset.spec = spec;
  for (const std::string& character : spec.characters) {
    auto available = ListMotions(spec.root, character);
    if (!available.ok()) return available.status();
    std::vector<std::string> motions;
    if (spec.motions.empty()) {
      motions = *available;
    } else {
      const std::set<std::string> have(available->begin(), available->end());
      for (const std::string& motion : spec.motions) {
        if (!have.count(motion)) {
          return absl::NotFoundError(
              absl::StrFormat("%s: requested motion not found",
                              (fs::path(spec.root) / character / (motion + ".bvh")).string()));
        }
      }
      motions = spec.motions;
      std::sort(motions.begin(), motions.end());
      motions.erase(std::unique(motions.begin(), motions.end()), motions.end());
    }
    motions.erase(std::remove_if(motions.begin(), motions.end(),
                                 [&](const std::string& m) { return excluded.count(m) > 0; }),
                  motions.end());
    if (motions.empty()) {
      return absl::NotFoundError(absl::StrFormat("%s: no clips found (after motion filters)",
                                                 (fs::path(spec.root) / character).string()));
    }
    for (const std::string& motion : motions) {
      const std::string path = (fs::path(spec.root) / character / (motion + ".bvh")).string();
      auto clip = LoadClip(spec, character, motion, path);
      if (!clip.ok()) return clip.status();
      dataset.clips.push_back(std::move(*clip));
    }
  }

  // Pairs: the same motion name on two characters, equal frame counts.
  std::map<std::string, std::vector<int>> by_motion;
  for (size_t i = 0; i < dataset.clips.size(); ++i) {
    by_motion[dataset.clips[i].motion].push_back(static_cast<int>(i));
  }
  for (const auto& [motion, indices] : by_motion) {
    for (size_t i = 0; i < indices.size(); ++i) {
      for (size_t j = i + 1; j < indices.size(); ++j) {
        const Clip& a = dataset.clips[indices[i]];
        const Clip& b = dataset.clips[indices[j]];
        if (a.frame_count != b.frame_count) {
          dataset.warnings.push_back(
              absl::StrFormat("skipping pair '%s' %s/%s: frame counts differ (%d vs %d)", motion,
                              a.character, b.character, a.frame_count, b.frame_count));
          continue;
        }
        dataset.pairs.push_back({indices[i], indices[j]});
      }
    }
  }
  return dataset;
}

}  // namespace retarget
