// Saving and loading an NknNetwork as a checkpoint version
// (model/checkpoint/checkpoint_store.h): weights.pt is torch::save of the
// module (parameters and buffers, the normalisation statistics included), the
// manifest carries the network config and the same statistics.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include <torch/serialize/output-archive.h>
#include <torch/types.h>

#include "absl/status/statusor.h"
#include "model/checkpoint/checkpoint_store.h"
#include "model/nn/nkn_network.h"

namespace retarget {

// Serialises `archive` in memory, then writes it with WriteFileSynced: LibTorch's
// own file writer throws from a destructor when a write fails (a full disk
// aborted the trainer), so no file write is left to it. `what` names the
// content in errors ("the network", "the training state").
absl::Status SaveArchive(torch::serialize::OutputArchive& archive, const std::string& path,
                         const char* what);

// Writes MODELS_DIR/<name>/<version or next>/ through CheckpointWriter. The
// writer fills manifest.network_config, normalization and variant (the config's) from
// `network`; the caller supplies source/target, training_step, data and
// validation_scores. Returns the version folder.
absl::StatusOr<std::string> SaveNetworkCheckpoint(const std::string& models_dir,
                                                  std::string_view name,
                                                  std::optional<int64_t> version,
                                                  const NknNetwork& network, Manifest manifest);

struct LoadedNetwork {
  LoadedCheckpoint checkpoint;
  std::shared_ptr<NknNetwork> network;  // in eval() mode, on the requested device
};

// `path` is MODELS_DIR/<name> (newest version) or MODELS_DIR/<name>/<version>.
// ReadCheckpoint's errors (NotFound, InvalidArgument, FailedPrecondition,
// DataLoss), and: FailedPrecondition for an unknown variant or one that differs from
// network_config's;
// InvalidArgument for a bad network_config (naming the manifest);
// FailedPrecondition when the weights (checksum intact) are not a torch archive
// of this network or do not fit the config (missing tensor, wrong shape or
// dtype); DataLoss when their normalisation buffers disagree with the manifest.
absl::StatusOr<LoadedNetwork> LoadNetworkCheckpoint(const std::string& path,
                                                    torch::Device device = torch::kCPU);

}  // namespace retarget
