#include "model/nn/checkpoint_io.h"

#include <cmath>
#include <map>
#include <sstream>
#include <utility>
#include <vector>

#include <torch/serialize.h>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "model/core/status_macros.h"
#include "model/nn/network_config.h"

namespace retarget {
namespace {

struct TensorSpec {
  std::vector<int64_t> sizes;
  torch::Dtype dtype;
};

std::map<std::string, TensorSpec> Specs(const torch::nn::Module& module) {
  std::map<std::string, TensorSpec> specs;
  for (const auto& p : module.named_parameters(/*recurse=*/true)) {
    specs[p.key()] = {p.value().sizes().vec(), p.value().scalar_type()};
  }
  for (const auto& b : module.named_buffers(/*recurse=*/true)) {
    specs[b.key()] = {b.value().sizes().vec(), b.value().scalar_type()};
  }
  return specs;
}

std::string Shape(const std::vector<int64_t>& sizes) {
  return absl::StrCat("[", absl::StrJoin(sizes, ", "), "]");
}

bool Close(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!(std::abs(a[i] - b[i]) <= 1e-6 * std::abs(b[i]) + 1e-9)) return false;
  }
  return true;
}

}  // namespace

absl::Status SaveArchive(torch::serialize::OutputArchive& archive, const std::string& path,
                         const char* what) {
  std::ostringstream bytes;
  try {
    archive.save_to(bytes);
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat(path, ": serialising ", what, " failed: ", e.what_without_backtrace()));
  }
  return WriteFileSynced(path, bytes.str());
}

absl::StatusOr<std::string> SaveNetworkCheckpoint(const std::string& models_dir,
                                                  std::string_view name,
                                                  std::optional<int64_t> version,
                                                  const NknNetwork& network, Manifest manifest) {
  manifest.variant = network.config().variant;
  manifest.network_config = NetworkConfigToJson(network.config());
  manifest.normalization = network.normalization();
  return CheckpointWriter::WriteVersion(
      models_dir, name, version, std::move(manifest),
      [&network](const std::string& weights_path) -> absl::Status {
        torch::serialize::OutputArchive archive;
        network.save(archive);
        return SaveArchive(archive, weights_path, "the network");
      });
}

absl::StatusOr<LoadedNetwork> LoadNetworkCheckpoint(const std::string& path, torch::Device device) {
  ASSIGN_OR_RETURN(std::string version_dir, ResolveModelPath(path));
  LoadedNetwork loaded;
  ASSIGN_OR_RETURN(loaded.checkpoint, ReadCheckpoint(version_dir));
  const Manifest& manifest = loaded.checkpoint.manifest;
  const std::string manifest_path = absl::StrCat(version_dir, "/", kManifestFileName);
  if (manifest.variant != kNknVariant && manifest.variant != kResidualVariant) {
    return absl::FailedPreconditionError(absl::StrCat(
        manifest_path, ": variant '", manifest.variant, "' is not one this build knows ('",
        kNknVariant, "', '", kResidualVariant, "'): incompatible model"));
  }
  absl::StatusOr<NetworkConfig> config = NetworkConfigFromJson(manifest.network_config);
  if (!config.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(
        manifest_path, ": field 'network_config': ", std::string(config.status().message())));
  }
  if (config->variant != manifest.variant) {
    return absl::FailedPreconditionError(
        absl::StrCat(manifest_path, ": variant '", manifest.variant,
                     "' but network_config.variant '", config->variant, "'"));
  }
  try {
    auto network = std::make_shared<NknNetwork>(*config, manifest.normalization);
    const std::map<std::string, TensorSpec> expected = Specs(*network);
    torch::serialize::InputArchive archive;
    archive.load_from(loaded.checkpoint.weights_path, torch::Device(torch::kCPU));
    network->load(archive);
    const std::map<std::string, TensorSpec> got = Specs(*network);
    for (const auto& [key, spec] : expected) {
      auto it = got.find(key);
      if (it == got.end() || it->second.sizes != spec.sizes || it->second.dtype != spec.dtype) {
        return absl::FailedPreconditionError(absl::StrCat(
            loaded.checkpoint.weights_path, ": tensor '", key, "' is ",
            it == got.end() ? "missing" : Shape(it->second.sizes), ", the network_config needs ",
            Shape(spec.sizes), " (weights do not fit the manifest)"));
      }
    }
    const Normalization n = network->normalization();
    if (!Close(n.pose_mean, manifest.normalization.pose_mean) ||
        !Close(n.pose_std, manifest.normalization.pose_std) ||
        !Close(n.velocity_mean, manifest.normalization.velocity_mean) ||
        !Close(n.velocity_std, manifest.normalization.velocity_std)) {
      return absl::DataLossError(
          absl::StrCat(loaded.checkpoint.weights_path,
                       ": the normalisation buffers differ from the manifest's 'normalization'"));
    }
    network->to(device);
    network->eval();
    loaded.network = std::move(network);
  } catch (const c10::Error& e) {
    // Missing tensors and unreadable archives land here.
    return absl::FailedPreconditionError(absl::StrCat(
        loaded.checkpoint.weights_path, ": cannot load the network: ", e.what_without_backtrace()));
  }
  return loaded;
}

}  // namespace retarget
