// Size and regularisation of the NKN retargeting network (method.md, "Network").
// Plain data, no LibTorch: the trainer, the checkpoint manifest and the server
// read and write it as JSON.
#pragma once

#include <nlohmann/json_fwd.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace retarget {

struct NetworkConfig {
  // GRU units per layer, encoder and decoder alike (paper: 512).
  int hidden_size = 512;
  // Stacked GRU layers, encoder and decoder alike (paper: 2).
  int layers = 2;
  // Dropout between stacked GRU layers, training mode only (paper: 0.1). Has
  // no effect with one layer.
  double dropout = 0.1;
  // Standard deviation of the normal initialisation of the output heads'
  // weights (NKN: 0.002); the quaternion head's bias starts at the identity.
  double head_init_std = 0.002;

  // InvalidArgument naming the offending field.
  absl::Status Validate() const;
};

// {"hidden_size": 512, "layers": 2, "dropout": 0.1, "head_init_std": 0.002}.
nlohmann::json NetworkConfigToJson(const NetworkConfig& config);
// A field that is absent keeps its default; an unknown field, a value of the
// wrong type or one that fails Validate() is InvalidArgument naming the field.
absl::StatusOr<NetworkConfig> NetworkConfigFromJson(const nlohmann::json& json);

}  // namespace retarget
