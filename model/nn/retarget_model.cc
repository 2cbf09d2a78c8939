#include "model/nn/retarget_model.h"

#include <utility>

#include <torch/torch.h>

#include "model/core/status_macros.h"
#include "model/nn/checkpoint_io.h"

namespace retarget {

absl::StatusOr<std::shared_ptr<const RetargetModel>> RetargetModel::Load(const std::string& path,
                                                                         torch::Device device) {
  ASSIGN_OR_RETURN(LoadedNetwork loaded, LoadNetworkCheckpoint(path, device));
  if (loaded.network == nullptr) {
    return absl::InternalError("checkpoint loader returned no network for '" + path + "'");
  }
  loaded.network->eval();
  return std::shared_ptr<const RetargetModel>(
      new RetargetModel(std::move(loaded.network), std::move(loaded.checkpoint.manifest),
                        std::move(loaded.checkpoint.dir), device));
}

absl::StatusOr<std::shared_ptr<const RetargetModel>> RetargetModel::FromNetwork(
    std::shared_ptr<NknNetwork> network, Manifest manifest, std::string dir) {
  if (network == nullptr) return absl::FailedPreconditionError("RetargetModel: null network");
  network->eval();
  torch::Device device = torch::kCPU;
  const auto params = network->parameters();
  if (!params.empty()) device = params.front().device();
  return std::shared_ptr<const RetargetModel>(
      new RetargetModel(std::move(network), std::move(manifest), std::move(dir), device));
}

StepResult RetargetModel::Step(const torch::Tensor& x_t, const torch::Tensor& s_target,
                               const RecurrentState& state) const {
  torch::NoGradGuard no_grad;
  return network_->Step(x_t, s_target, state);
}

}  // namespace retarget
