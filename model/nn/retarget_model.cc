#include "model/nn/retarget_model.h"

#include <utility>

#include <torch/torch.h>

#include "model/core/status_macros.h"
#include "model/nn/checkpoint_io.h"

namespace retarget {

absl::StatusOr<std::shared_ptr<const RetargetModel>> RetargetModel::Load(const std::string& path,
                                                                         torch::Device device,
                                                                         Precision precision,
                                                                         int64_t bf16_from_batch) {
  ASSIGN_OR_RETURN(LoadedNetwork loaded, LoadNetworkCheckpoint(path, device));
  if (loaded.network == nullptr) {
    return absl::InternalError("checkpoint loader returned no network for '" + path + "'");
  }
  loaded.network->eval();
  loaded.network->SetRecurrentPrecision(precision, bf16_from_batch);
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

namespace {

double DataNumber(const Manifest& manifest, const char* key, double absent) {
  if (!manifest.data.is_object()) return absent;
  const auto it = manifest.data.find(key);
  if (it == manifest.data.end() || !it->is_number()) return absent;
  return it->get<double>();
}

}  // namespace

double RetargetModel::fps() const {
  const double fps = DataNumber(manifest_, "fps", 0.0);
  return fps > 0.0 ? fps : 0.0;
}

double RetargetModel::facing_time_constant_s() const {
  const double tau = DataNumber(manifest_, "facing_time_constant_s", -1.0);
  return tau >= 0.0 ? tau : -1.0;
}

StepResult RetargetModel::Step(const torch::Tensor& x_t, const torch::Tensor& s_target,
                               const RecurrentState& state, const torch::Tensor& s_source,
                               const torch::Tensor& copy_rotations) const {
  torch::NoGradGuard no_grad;
  return network_->Step(x_t, s_target, state, s_source, copy_rotations);
}

StepResult RetargetModel::Step(const torch::Tensor& x_t, const Conditioning& cond,
                               const RecurrentState& state,
                               const torch::Tensor& copy_rotations) const {
  torch::NoGradGuard no_grad;
  return network_->Step(x_t, cond, state, copy_rotations);
}

Conditioning RetargetModel::Condition(const torch::Tensor& s_source,
                                      const torch::Tensor& s_target) const {
  torch::NoGradGuard no_grad;
  return network_->Condition(s_source, s_target);
}

}  // namespace retarget
