#include "model/nn/network_config.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <string>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/status_macros.h"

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
  if (root_scale_from_body_ratios && root_scale_from_skeletons) {
    return FieldError("root_scale_from_body_ratios",
                      "is true but root_scale_from_skeletons is true too: choose one root scale");
  }
  if (!serve_root_scale && !root_scale_from_skeletons && !root_scale_from_body_ratios) {
    return FieldError("serve_root_scale",
                      "is false but there is no root scale (root_scale_from_skeletons or "
                      "root_scale_from_body_ratios) to leave out");
  }
  if (!std::isfinite(root_scale_bound) || root_scale_bound <= 0.0 || root_scale_bound > 1.0) {
    return FieldError("root_scale_bound",
                      absl::StrFormat("is %g, must be in (0, 1]", root_scale_bound));
  }
  if (!std::isfinite(same_body_width) || same_body_width < 0.0) {
    return FieldError("same_body_width",
                      absl::StrFormat("is %g, must be finite and >= 0", same_body_width));
  }
  if (trust_region) {
    const TrustRule& t = *trust_region;
    if (!std::isfinite(t.inside) || !std::isfinite(t.beyond) || t.inside < 0.0 ||
        t.beyond <= t.inside) {
      return FieldError("trust_region", absl::StrFormat("has inside %g and beyond %g; they must "
                                                        "be finite with 0 <= inside < beyond",
                                                        t.inside, t.beyond));
    }
    if (t.span) {
      for (int i = 0; i < kBodyRatioCount; ++i) {
        if (!std::isfinite(t.span->min[i]) || !std::isfinite(t.span->max[i]) ||
            t.span->min[i] > t.span->max[i]) {
          return FieldError("trust_region",
                            absl::StrFormat("has a span for '%s' of [%g, %g]; it must be finite "
                                            "with min <= max",
                                            kBodyRatioNames[i], t.span->min[i], t.span->max[i]));
        }
      }
    }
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
        {"root_scale_from_body_ratios", root_scale_from_body_ratios, "is true"},
        {"same_body_width", same_body_width > 0.0, "is set"},
        {"trust_region", trust_region.has_value(), "is set"},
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

std::optional<TrustRegion> NetworkConfig::trust() const {
  if (!trust_region || !trust_region->span) return std::nullopt;
  return TrustRegion{*trust_region->span, trust_region->inside, trust_region->beyond};
}

namespace {

nlohmann::json RatiosToJson(const BodyRatios& r) { return std::vector<double>(r.begin(), r.end()); }

absl::StatusOr<BodyRatios> RatiosFromJson(const nlohmann::json& j, const char* what) {
  if (!j.is_array() || j.size() != kBodyRatioCount) {
    return FieldError("trust_region", absl::StrFormat("span '%s' must be an array of %d numbers, "
                                                      "got %s",
                                                      what, kBodyRatioCount, j.dump()));
  }
  BodyRatios r;
  for (int i = 0; i < kBodyRatioCount; ++i) {
    if (!j[i].is_number()) {
      return FieldError("trust_region",
                        absl::StrFormat("span '%s' has a value that is not a number (%s)", what,
                                        j[i].dump()));
    }
    r[i] = j[i].get<double>();
  }
  return r;
}

absl::StatusOr<NetworkConfig::TrustRule> TrustRuleFromJson(const nlohmann::json& j) {
  if (!j.is_object()) return FieldError("trust_region", "is not an object (" + j.dump() + ")");
  NetworkConfig::TrustRule rule;
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() == "inside" || it.key() == "beyond") {
      if (!it.value().is_number()) {
        return FieldError("trust_region", absl::StrCat("'", it.key(), "' is not a number (",
                                                       it.value().dump(), ")"));
      }
      (it.key() == "inside" ? rule.inside : rule.beyond) = it.value().get<double>();
    } else if (it.key() == "span") {
      const nlohmann::json& span = it.value();
      if (!span.is_object() || !span.contains("min") || !span.contains("max")) {
        return FieldError("trust_region",
                          "'span' must be an object with 'min' and 'max' (" + span.dump() + ")");
      }
      if (span.contains("ratios") &&
          span["ratios"] != nlohmann::json(std::vector<std::string>(kBodyRatioNames.begin(),
                                                                    kBodyRatioNames.end()))) {
        return FieldError("trust_region", "span 'ratios' " + span["ratios"].dump() +
                                              " are not this build's body ratios");
      }
      BodySpan s;
      ASSIGN_OR_RETURN(s.min, RatiosFromJson(span["min"], "min"));
      ASSIGN_OR_RETURN(s.max, RatiosFromJson(span["max"], "max"));
      rule.span = s;
    } else {
      return FieldError("trust_region", absl::StrCat("has an unknown key '", it.key(), "'"));
    }
  }
  return rule;
}

}  // namespace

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
  if (config.root_scale_from_body_ratios) {
    j["root_scale_from_body_ratios"] = true;
    j["root_scale_bound"] = config.root_scale_bound;
  }
  if (!config.serve_root_scale) j["serve_root_scale"] = false;
  if (config.same_body_width > 0.0) j["same_body_width"] = config.same_body_width;
  if (config.trust_region) {
    nlohmann::json t = {{"inside", config.trust_region->inside},
                        {"beyond", config.trust_region->beyond}};
    if (config.trust_region->span) {
      t["span"] = {
          {"ratios", std::vector<std::string>(kBodyRatioNames.begin(), kBodyRatioNames.end())},
          {"min", RatiosToJson(config.trust_region->span->min)},
          {"max", RatiosToJson(config.trust_region->span->max)}};
    }
    j["trust_region"] = t;
  }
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
    } else if (key == "dropout" || key == "head_init_std" || key == "root_scale_bound" ||
               key == "same_body_width") {
      if (!value.is_number()) {
        return FieldError(key.c_str(), "is not a number (" + value.dump() + ")");
      }
      double* field = key == "dropout"            ? &config.dropout
                      : key == "head_init_std"    ? &config.head_init_std
                      : key == "root_scale_bound" ? &config.root_scale_bound
                                                  : &config.same_body_width;
      *field = value.get<double>();
    } else if (key == "root_scale_from_skeletons" || key == "root_height_head" ||
               key == "serve_root_height_head" || key == "root_scale_from_body_ratios" ||
               key == "serve_root_scale") {
      if (!value.is_boolean()) {
        return FieldError(key.c_str(), "is not a boolean (" + value.dump() + ")");
      }
      bool* field = key == "root_height_head"              ? &config.root_height_head
                    : key == "serve_root_height_head"      ? &config.serve_root_height_head
                    : key == "root_scale_from_body_ratios" ? &config.root_scale_from_body_ratios
                    : key == "serve_root_scale"            ? &config.serve_root_scale
                                                           : &config.root_scale_from_skeletons;
      *field = value.get<bool>();
    } else if (key == "trust_region") {
      ASSIGN_OR_RETURN(config.trust_region, TrustRuleFromJson(value));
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

absl::StatusOr<PairTrust> TrustOfPair(const NetworkConfig& config, const float* s_source,
                                      const float* s_target) {
  PairTrust pair;
  const std::optional<TrustRegion> region = config.trust();
  if (!region) return pair;
  ASSIGN_OR_RETURN(const BodyRatios source, BodyRatiosFromSkeletonVector(s_source));
  ASSIGN_OR_RETURN(const BodyRatios target, BodyRatiosFromSkeletonVector(s_target));
  const double source_trust = region->Trust(source), target_trust = region->Trust(target);
  pair.trust = std::min(source_trust, target_trust);
  for (const auto& [name, body] : {std::pair{"source", &source}, std::pair{"target", &target}}) {
    const std::string outside = DescribeOutside(region->span, *body);
    if (!outside.empty()) {
      absl::StrAppend(&pair.outside, pair.outside.empty() ? "" : "; ", name, ": ", outside);
    }
  }
  return pair;
}

bool IsNetworkConfigKey(const std::string& key) {
  static const std::set<std::string> kKeys = {
      "variant",          "hidden_size",          "layers",
      "dropout",          "head_init_std",        "corrected_joints",
      "root_scale_from_skeletons", "root_height_head", "serve_root_height_head",
      "root_scale_from_body_ratios", "root_scale_bound", "serve_root_scale", "same_body_width",
      "trust_region"};
  return kKeys.count(key) > 0;
}

}  // namespace retarget
