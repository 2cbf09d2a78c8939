// A paired Mixamo-style dataset of procedural humanoids, written to a fresh
// folder (<dir>/<preset>/<kind>.bvh and validation_motions.txt), for training
// tests that must run without the real data. Each motion kind is the same
// planned motion on every body (model/core/procedural.h), so the clips of one
// kind on two presets are a true pair.
#pragma once

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "model/core/bvh.h"
#include "model/core/procedural.h"
#include "tests/test_data.h"

namespace retarget::testing {

// Returns the folder, or "" after a test failure naming what could not be made.
inline std::string WriteProceduralDataset(const std::vector<std::string>& presets,
                                          const std::vector<std::string>& kinds, int frames,
                                          double fps,
                                          const std::vector<std::string>& validation_kinds) {
  const std::string root = MakeTempDir();
  for (const std::string& preset : presets) {
    std::filesystem::create_directories(root + "/" + preset);
    for (const std::string& kind : kinds) {
      absl::StatusOr<Animation> animation = MakeProceduralAnimation(preset, kind, frames, fps);
      if (!animation.ok()) {
        ADD_FAILURE() << preset << " " << kind << ": " << animation.status();
        return "";
      }
      const std::string path = root + "/" + preset + "/" + kind + ".bvh";
      if (absl::Status status = WriteBvh(*animation, path); !status.ok()) {
        ADD_FAILURE() << path << ": " << status;
        return "";
      }
    }
  }
  std::ofstream list(root + "/validation_motions.txt");
  for (const std::string& kind : validation_kinds) list << kind << "\n";
  return root;
}

}  // namespace retarget::testing
