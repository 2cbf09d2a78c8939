// One loaded, immutable version of a retargeting model: the network in eval
// mode on one device, its manifest and the version folder it came from. Shared
// (std::shared_ptr<const RetargetModel>) by every stream and clip that uses the
// version, so a repository can swap in a newer version while old streams finish
// on the one they started with.
#pragma once

#include <memory>
#include <string>

#include <torch/types.h>

#include "absl/status/statusor.h"
#include "model/checkpoint/manifest.h"
#include "model/nn/nkn_network.h"

namespace retarget {

class RetargetModel {
 public:
  // `path` is MODELS_DIR/<name> (its newest complete version) or
  // MODELS_DIR/<name>/<version>. The checkpoint loader's errors are passed on
  // (LoadNetworkCheckpoint: NotFound for a missing folder/manifest/weights,
  // InvalidArgument for a malformed manifest or network_config,
  // FailedPrecondition for another variant or weights that do not fit the
  // config, DataLoss for a corrupt file); a model whose manifest targets a
  // fixed source or target skeleton is accepted (the caller chooses the
  // skeletons). The network runs in eval mode on `device`, its GRUs in
  // `precision` (model/nn/precision.h); for bf16, batches of `bf16_from_batch`
  // or more (NknNetwork::SetRecurrentPrecision: by default measured here).
  static absl::StatusOr<std::shared_ptr<const RetargetModel>> Load(
      const std::string& path, torch::Device device, Precision precision = Precision::kFloat32,
      int64_t bf16_from_batch = NknNetwork::kMeasureBf16FromBatch);

  // Wraps a network already in memory (tests, the trainer's live evaluation).
  // FailedPrecondition when the network is null. The network is put in eval
  // mode and must not be changed afterwards.
  static absl::StatusOr<std::shared_ptr<const RetargetModel>> FromNetwork(
      std::shared_ptr<NknNetwork> network, Manifest manifest, std::string dir);

  // One batched network step (no autograd). Thread-safe: the module is only
  // read. Inputs on device(): x_t (B, 70), s_target (B, 66), state batched;
  // the residual variant also s_source (B, 66) and copy_rotations (B, 22, 4).
  StepResult Step(const torch::Tensor& x_t, const torch::Tensor& s_target,
                  const RecurrentState& state, const torch::Tensor& s_source = torch::Tensor(),
                  const torch::Tensor& copy_rotations = torch::Tensor()) const;
  // The same with the streams' conditioning (Condition, StackConditionings).
  StepResult Step(const torch::Tensor& x_t, const Conditioning& cond, const RecurrentState& state,
                  const torch::Tensor& copy_rotations = torch::Tensor()) const;
  // The fixed terms of a stream from its skeleton vectors (1, 66) on device().
  Conditioning Condition(const torch::Tensor& s_source, const torch::Tensor& s_target) const;
  // Zero state for `batch` streams on device().
  RecurrentState InitialState(int64_t batch) const { return network_->InitialState(batch); }

  const Manifest& manifest() const { return manifest_; }
  // The version folder (empty for FromNetwork without one).
  const std::string& dir() const { return dir_; }
  torch::Device device() const { return device_; }
  Precision precision() const { return network_->recurrent_precision(); }
  // The smallest batch whose GRUs run in bf16 (NknNetwork::kBf16Never: none).
  int64_t bf16_from_batch() const { return network_->bf16_from_batch(); }
  bool bf16_through_kernel() const { return network_->bf16_through_kernel(); }
  const NetworkConfig& config() const { return network_->config(); }
  // The frame rate the model was trained at (manifest data.fps), or 0 when the
  // manifest does not say.
  double fps() const;
  // The causal facing filter's time constant the training features used
  // (manifest data.facing_time_constant_s), or -1 when the manifest does not say.
  double facing_time_constant_s() const;

 private:
  RetargetModel(std::shared_ptr<NknNetwork> network, Manifest manifest, std::string dir,
                torch::Device device)
      : network_(std::move(network)),
        manifest_(std::move(manifest)),
        dir_(std::move(dir)),
        device_(device) {}

  std::shared_ptr<NknNetwork> network_;  // eval mode; never mutated after construction
  Manifest manifest_;
  std::string dir_;
  torch::Device device_;
};

}  // namespace retarget
