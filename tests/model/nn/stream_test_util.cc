#include "tests/model/nn/stream_test_util.h"

#include <cstdlib>
#include <vector>

#include <torch/torch.h>

#include "model/core/features.h"
#include "model/core/normalization.h"
#include "model/core/procedural.h"
#include "model/core/status_macros.h"
#include "model/nn/checkpoint_io.h"
#include "model/nn/network_config.h"
#include "model/nn/nkn_network.h"

namespace retarget::testing {

Animation ProceduralClip(const std::string& preset, const std::string& kind, int frames,
                         double fps) {
  Animation clip;
  absl::StatusOr<HumanoidProportions> proportions = HumanoidPreset(preset);
  if (!proportions.ok()) std::abort();
  clip.skeleton = MakeHumanoid(*proportions);
  absl::StatusOr<Motion> motion = MakeProceduralMotion(clip.skeleton, kind, frames, fps);
  if (!motion.ok()) std::abort();
  clip.motion = *std::move(motion);
  clip.source = preset + "/" + kind;
  return clip;
}

JointMap MapOrDie(const Skeleton& skeleton) {
  absl::StatusOr<JointMap> map = MapToCanonical(skeleton);
  if (!map.ok()) std::abort();
  return *std::move(map);
}

namespace {

absl::StatusOr<Normalization> ProceduralNormalization() {
  std::vector<ClipFeatures> clips;
  for (const char* preset : {"average", "tall", "child"}) {
    for (const char* kind : {"walk", "turn", "jump"}) {
      const Animation clip = ProceduralClip(preset, kind, 40);
      const JointMap map = MapOrDie(clip.skeleton);
      ASSIGN_OR_RETURN(
          ClipFeatures features,
          ExtractClipFeatures(CanonicalWorldTransforms(clip.skeleton, map, clip.motion),
                              CanonicalRestTransforms(clip.skeleton, map), FeatureOptions{30.0}));
      clips.push_back(std::move(features));
    }
  }
  return ComputeNormalization(clips);
}

}  // namespace

absl::StatusOr<std::string> SaveRandomModel(const std::string& models_dir, const std::string& name,
                                            int hidden_size, int layers, unsigned seed,
                                            int64_t version, double weight_noise) {
  ASSIGN_OR_RETURN(const Normalization normalization, ProceduralNormalization());
  NetworkConfig config;
  config.hidden_size = hidden_size;
  config.layers = layers;
  torch::manual_seed(seed);
  NknNetwork network(config, normalization);
  {
    // Heads start near zero; perturb everything so the outputs move.
    torch::NoGradGuard no_grad;
    for (auto& p : network.parameters()) p.add_(torch::randn_like(p) * weight_noise);
  }
  network.eval();
  Manifest manifest;
  manifest.training_step = 1;
  manifest.data = {{"fps", 30}};
  return SaveNetworkCheckpoint(models_dir, name, version, network, manifest);
}

absl::StatusOr<std::string> SaveTinyModel(const std::string& models_dir, const std::string& name,
                                          unsigned seed, int64_t version, double weight_noise) {
  return SaveRandomModel(models_dir, name, /*hidden_size=*/16, /*layers=*/2, seed, version,
                         weight_noise);
}

absl::StatusOr<std::string> SaveZeroHeadResidualModel(const std::string& models_dir,
                                                      const std::string& name) {
  NetworkConfig config;
  config.head_init_std = 0.0;
  return SaveResidualModel(models_dir, name, config, /*zero_heads=*/true);
}

absl::StatusOr<std::string> SaveResidualModel(const std::string& models_dir,
                                              const std::string& name, NetworkConfig config,
                                              bool zero_heads) {
  ASSIGN_OR_RETURN(const Normalization normalization, ProceduralNormalization());
  config.variant = kResidualVariant;
  config.hidden_size = 16;
  config.layers = 2;
  if (zero_heads) config.head_init_std = 0.0;
  torch::manual_seed(11);
  NknNetwork network(config, normalization);
  {
    torch::NoGradGuard no_grad;
    // head_init_std 0: zero head weights, identity/zero biases; then only the GRUs move.
    for (auto& item : network.named_parameters()) {
      if (!zero_heads || item.key().find("head") == std::string::npos) {
        item.value().add_(torch::randn_like(item.value()) * 0.3);
      }
    }
  }
  network.eval();
  Manifest manifest;
  manifest.training_step = 1;
  manifest.data = {{"fps", 30}};
  return SaveNetworkCheckpoint(models_dir, name, 1, network, manifest);
}

}  // namespace retarget::testing
