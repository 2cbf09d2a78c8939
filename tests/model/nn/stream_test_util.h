// Shared fixtures of the RetargetModel / RetargetStream tests (and bench/): a
// random network (tiny for the tests) with normalisation from procedural
// clips, saved as a checkpoint in a temporary MODELS_DIR.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "model/core/animation.h"
#include "model/core/joint_map.h"
#include "model/nn/network_config.h"

namespace retarget::testing {

// A procedural clip (MakeHumanoid(preset) + MakeProceduralMotion(kind)).
Animation ProceduralClip(const std::string& preset, const std::string& kind, int frames,
                         double fps = 30.0);
JointMap MapOrDie(const Skeleton& skeleton);

// Saves a perturbed random network (hidden_size x layers GRU; every weight
// plus Gaussian noise of std `weight_noise`) with normalisation computed from
// procedural clips as MODELS_DIR/<name>/<version> (through CheckpointWriter: the
// folder appears complete, atomically) and returns the version folder. The
// benchmarks use it at the paper's size. At the default noise the tiny network
// is chaotic: its output feedback amplifies the rounding difference between a
// stream and `retarget apply` (2e-7 at frame 0) to 1e-3 by frame 21 (seed 7)
// and to O(1) by frame 28 (seed 11); at 0.05 it stays near 2e-6 over 40
// frames (measured), as a trained network's would: tests that hold a stream to
// another path over many frames use that.
absl::StatusOr<std::string> SaveRandomModel(const std::string& models_dir, const std::string& name,
                                            int hidden_size, int layers, unsigned seed,
                                            int64_t version, double weight_noise = 0.3);

// SaveRandomModel at hidden 16, 2 layers: fast enough for every test.
absl::StatusOr<std::string> SaveTinyModel(const std::string& models_dir, const std::string& name,
                                          unsigned seed = 7, int64_t version = 1,
                                          double weight_noise = 0.3);
// Weight noise that keeps a tiny random network contractive: a rounding
// difference between two paths (batched and single-row GEMMs) stays at its
// own size over a stream (2e-6 over 40 frames, measured), where at the
// default 0.3 the recurrence is chaotic and grows it to O(1) within 30 frames,
// so no tolerance could tell a bug from another CPU's summation order.
inline constexpr double kCalmWeightNoise = 0.05;

// A tiny "residual" network whose output heads are exactly zero (its GRUs
// random): it must retarget exactly like copy. Saved like SaveTinyModel, with
// manifest data fps 30.
absl::StatusOr<std::string> SaveZeroHeadResidualModel(const std::string& models_dir,
                                                      const std::string& name);

// A tiny "residual" network with `config`'s options (variant and size set
// here), every weight perturbed (with zero_heads, the heads stay zero), saved
// like SaveZeroHeadResidualModel.
absl::StatusOr<std::string> SaveResidualModel(const std::string& models_dir,
                                              const std::string& name, NetworkConfig config,
                                              bool zero_heads = false);

}  // namespace retarget::testing
