#include "model/nn/network_config.h"

#include <cmath>
#include <limits>
#include <string>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/core/canonical_skeleton.h"

namespace retarget {
namespace {

constexpr int kMaxHiddenSize = 1 << 16;
constexpr int kMaxLayers = 16;

absl::Status FieldError(const char* field, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrFormat("NetworkConfig field '%s' %s", field, what));
}

}  // namespace

absl::Status NetworkConfig::Validate() const {
  if (variant != kNknVariant && variant != kResidualVariant) {
    return FieldError("variant", absl::StrFormat("is '%s', must be '%s' or '%s'", variant,
                                                 kNknVariant, kResidualVariant));
  }
  if (hidden_size < 1 || hidden_size > kMaxHiddenSize) {
    return FieldError("hidden_size",
                      absl::StrFormat("is %d, must be in [1, %d]", hidden_size, kMaxHiddenSize));
  }
  if (layers < 1 || layers > kMaxLayers) {
    return FieldError("layers", absl::StrFormat("is %d, must be in [1, %d]", layers, kMaxLayers));
  }
  if (!std::isfinite(dropout) || dropout < 0.0 || dropout >= 1.0) {
    return FieldError("dropout", absl::StrFormat("is %g, must be in [0, 1)", dropout));
  }
  if (!std::isfinite(head_init_std) || head_init_std < 0.0) {
    return FieldError("head_init_std",
                      absl::StrFormat("is %g, must be finite and >= 0", head_init_std));
  }
  for (const std::string& joint : corrected_joints) {
    if (!IsCanonicalName(joint)) {
      return FieldError("corrected_joints", absl::StrCat("has '", joint,
                                                         "', which is not a canonical joint (",
                                                         CanonicalNameList(), ")"));
    }
  }
  if (!serve_root_height_head && !root_height_head) {
    return FieldError("serve_root_height_head",
                      "is false but root_height_head is false too: there is no height term "
                      "to leave out (set only root_height_head)");
  }
  if (variant != kResidualVariant) {
    // Options of the residual variant, each with how it is set away from its default.
    const struct {
      const char* field;
      bool set;
      const char* how;
    } residual_only[] = {
        {"corrected_joints", !corrected_joints.empty(), "is set"},
        {"root_scale_from_skeletons", root_scale_from_skeletons, "is true"},
        {"root_height_head", !root_height_head, "is false"},
        {"serve_root_height_head", !serve_root_height_head, "is false"},
    };
    for (const auto& option : residual_only) {
      if (option.set) {
        return FieldError(option.field,
                          absl::StrFormat("%s but variant is '%s'; it is for '%s' only", option.how,
                                          variant, kResidualVariant));
      }
    }
  }
  return absl::OkStatus();
}

nlohmann::json NetworkConfigToJson(const NetworkConfig& config) {
  nlohmann::json j = nlohmann::json::object();
  j["variant"] = config.variant;
  j["hidden_size"] = config.hidden_size;
  j["layers"] = config.layers;
  j["dropout"] = config.dropout;
  j["head_init_std"] = config.head_init_std;
  if (!config.corrected_joints.empty()) j["corrected_joints"] = config.corrected_joints;
  if (config.root_scale_from_skeletons) j["root_scale_from_skeletons"] = true;
  if (!config.root_height_head) j["root_height_head"] = false;
  if (!config.serve_root_height_head) j["serve_root_height_head"] = false;
  return j;
}

absl::StatusOr<NetworkConfig> NetworkConfigFromJson(const nlohmann::json& json) {
  if (!json.is_object()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("NetworkConfig: expected a JSON object, got %s", json.type_name()));
  }
  NetworkConfig config;
  for (auto it = json.begin(); it != json.end(); ++it) {
    const std::string& key = it.key();
    const nlohmann::json& value = it.value();
    if (key == "variant") {
      if (!value.is_string()) {
        return FieldError("variant", "is not a string (" + value.dump() + ")");
      }
      config.variant = value.get<std::string>();
    } else if (key == "hidden_size" || key == "layers") {
      if (!value.is_number_integer() || value.get<int64_t>() < std::numeric_limits<int>::min() ||
          value.get<int64_t>() > std::numeric_limits<int>::max()) {
        return FieldError(key.c_str(), "is not an integer (" + value.dump() + ")");
      }
      (key == "hidden_size" ? config.hidden_size : config.layers) = value.get<int>();
    } else if (key == "dropout" || key == "head_init_std") {
      if (!value.is_number()) {
        return FieldError(key.c_str(), "is not a number (" + value.dump() + ")");
      }
      (key == "dropout" ? config.dropout : config.head_init_std) = value.get<double>();
    } else if (key == "root_scale_from_skeletons" || key == "root_height_head" ||
               key == "serve_root_height_head") {
      if (!value.is_boolean()) {
        return FieldError(key.c_str(), "is not a boolean (" + value.dump() + ")");
      }
      bool* field = key == "root_height_head"         ? &config.root_height_head
                    : key == "serve_root_height_head" ? &config.serve_root_height_head
                                                      : &config.root_scale_from_skeletons;
      *field = value.get<bool>();
    } else if (key == "corrected_joints") {
      if (!value.is_array()) {
        return FieldError("corrected_joints", "is not an array (" + value.dump() + ")");
      }
      for (const nlohmann::json& joint : value) {
        if (!joint.is_string()) {
          return FieldError("corrected_joints", "has a value that is not a string (" +
                                                    joint.dump() + ")");
        }
        config.corrected_joints.push_back(joint.get<std::string>());
      }
    } else {
      return FieldError(key.c_str(), "is unknown");
    }
  }
  if (absl::Status status = config.Validate(); !status.ok()) return status;
  return config;
}

}  // namespace retarget
