// Shared fixtures of the RetargetModel / RetargetStream tests: a tiny random
// network (hidden 16) with normalisation from procedural clips, saved as a
// checkpoint in a temporary MODELS_DIR.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "model/core/animation.h"
#include "model/core/joint_map.h"

namespace retarget::testing {

// A procedural clip (MakeHumanoid(preset) + MakeProceduralMotion(kind)).
Animation ProceduralClip(const std::string& preset, const std::string& kind, int frames,
                         double fps = 30.0);
JointMap MapOrDie(const Skeleton& skeleton);

// Saves a tiny perturbed random network (hidden 16, 2 layers) with
// normalisation computed from procedural clips as MODELS_DIR/<name>/1 and
// returns the version folder (MODELS_DIR/<name>/<version>).
absl::StatusOr<std::string> SaveTinyModel(const std::string& models_dir, const std::string& name,
                                          unsigned seed = 7, int64_t version = 1);

// A tiny "residual" network whose output heads are exactly zero (its GRUs
// random): it must retarget exactly like copy. Saved like SaveTinyModel, with
// manifest data fps 30.
absl::StatusOr<std::string> SaveZeroHeadResidualModel(const std::string& models_dir,
                                                      const std::string& name);

}  // namespace retarget::testing
