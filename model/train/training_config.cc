#include "model/train/training_config.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>
#include <utility>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/checkpoint/model_name.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/status_macros.h"
#include "model/nn/device_spec.h"

namespace retarget {
namespace {

absl::Status KeyError(const std::string& key, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat("key '", key, "': ", what));
}

absl::Status CheckPositive(const std::string& key, double value) {
  if (!std::isfinite(value) || value <= 0.0) {
    return KeyError(key, absl::StrFormat("is %g, must be > 0", value));
  }
  return absl::OkStatus();
}

absl::Status CheckNonNegative(const std::string& key, double value) {
  if (!std::isfinite(value) || value < 0.0) {
    return KeyError(key, absl::StrFormat("is %g, must be >= 0", value));
  }
  return absl::OkStatus();
}

absl::Status CheckNames(const std::string& key, const std::vector<std::string>& names) {
  std::set<std::string> seen;
  for (const std::string& name : names) {
    if (name.empty()) return KeyError(key, "holds an empty name");
    if (!seen.insert(name).second) return KeyError(key, absl::StrCat("lists '", name, "' twice"));
  }
  return absl::OkStatus();
}

// Typed readers for one key; errors name the key and show the value.
using Reader = std::function<absl::Status(const nlohmann::json&)>;

Reader Int(const std::string& key, int* out) {
  return [key, out](const nlohmann::json& v) -> absl::Status {
    if (!v.is_number_integer()) return KeyError(key, "expected an integer, got " + v.dump());
    const int64_t value = v.get<int64_t>();
    if (value < INT32_MIN || value > INT32_MAX) return KeyError(key, "out of range: " + v.dump());
    *out = static_cast<int>(value);
    return absl::OkStatus();
  };
}
Reader Int64(const std::string& key, int64_t* out) {
  return [key, out](const nlohmann::json& v) -> absl::Status {
    if (!v.is_number_integer()) return KeyError(key, "expected an integer, got " + v.dump());
    *out = v.get<int64_t>();
    return absl::OkStatus();
  };
}
Reader Uint64(const std::string& key, uint64_t* out) {
  return [key, out](const nlohmann::json& v) -> absl::Status {
    if (!v.is_number_integer() ||
        (v.is_number_integer() && !v.is_number_unsigned() && v.get<int64_t>() < 0)) {
      return KeyError(key, "expected a non-negative integer, got " + v.dump());
    }
    *out = v.get<uint64_t>();
    return absl::OkStatus();
  };
}
Reader Double(const std::string& key, double* out) {
  return [key, out](const nlohmann::json& v) -> absl::Status {
    if (!v.is_number()) return KeyError(key, "expected a number, got " + v.dump());
    *out = v.get<double>();
    return absl::OkStatus();
  };
}
Reader String(const std::string& key, std::string* out) {
  return [key, out](const nlohmann::json& v) -> absl::Status {
    if (!v.is_string()) return KeyError(key, "expected a string, got " + v.dump());
    *out = v.get<std::string>();
    return absl::OkStatus();
  };
}
Reader Strings(const std::string& key, std::vector<std::string>* out) {
  return [key, out](const nlohmann::json& v) -> absl::Status {
    if (!v.is_array()) return KeyError(key, "expected an array of strings, got " + v.dump());
    std::vector<std::string> values;
    for (const nlohmann::json& e : v) {
      if (!e.is_string()) return KeyError(key, "expected an array of strings, got " + v.dump());
      values.push_back(e.get<std::string>());
    }
    *out = std::move(values);
    return absl::OkStatus();
  };
}

std::map<std::string, Reader> Readers(TrainingConfig* c) {
  return {
      {"model_name", String("model_name", &c->model_name)},
      {"learning_rate", Double("learning_rate", &c->learning_rate)},
      {"adam_beta1", Double("adam_beta1", &c->adam_beta1)},
      {"adam_beta2", Double("adam_beta2", &c->adam_beta2)},
      {"grad_clip", Double("grad_clip", &c->grad_clip)},
      {"warmup_steps", Int64("warmup_steps", &c->warmup_steps)},
      {"learning_rate_decay_step", Int64("learning_rate_decay_step", &c->learning_rate_decay_step)},
      {"learning_rate_decay_factor",
       Double("learning_rate_decay_factor", &c->learning_rate_decay_factor)},
      {"batch_size", Int("batch_size", &c->batch_size)},
      {"window", Int("window", &c->window)},
      {"steps", Int64("steps", &c->steps)},
      {"lambda", Double("lambda", &c->lambda)},
      {"omega", Double("omega", &c->omega)},
      {"adversarial_weight", Double("adversarial_weight", &c->adversarial_weight)},
      {"identity_weight", Double("identity_weight", &c->identity_weight)},
      {"cycle_weight", Double("cycle_weight", &c->cycle_weight)},
      {"paired_weight", Double("paired_weight", &c->paired_weight)},
      {"trajectory_weight", Double("trajectory_weight", &c->trajectory_weight)},
      {"root_scale_prior_weight",
       Double("root_scale_prior_weight", &c->root_scale_prior_weight)},
      {"same_skeleton_probability",
       Double("same_skeleton_probability", &c->same_skeleton_probability)},
      {"same_skeleton_draw", String("same_skeleton_draw", &c->same_skeleton_draw)},
      {"loss_reduction", String("loss_reduction", &c->loss_reduction)},
      {"discriminator_margin", Double("discriminator_margin", &c->discriminator_margin)},
      {"n", Double("n", &c->n)},
      {"weighted_joints", Strings("weighted_joints", &c->weighted_joints)},
      {"characters", Strings("characters", &c->characters)},
      {"held_out_characters", Strings("held_out_characters", &c->held_out_characters)},
      {"motions", Strings("motions", &c->motions)},
      {"held_out_motions", Strings("held_out_motions", &c->held_out_motions)},
      {"fps", Double("fps", &c->fps)},
      {"seed", Uint64("seed", &c->seed)},
      {"device", String("device", &c->device)},
      {"checkpoint_interval", Int64("checkpoint_interval", &c->checkpoint_interval)},
      {"log_interval", Int64("log_interval", &c->log_interval)},
      {"threads", Int("threads", &c->threads)},
      {"validation_windows", Int("validation_windows", &c->validation_windows)},
      {"validation_window", Int("validation_window", &c->validation_window)},
  };
}

}  // namespace

std::vector<std::string> TrainingConfig::TrainingCharacters() const {
  std::vector<std::string> out;
  for (const std::string& c : characters) {
    if (std::find(held_out_characters.begin(), held_out_characters.end(), c) ==
        held_out_characters.end()) {
      out.push_back(c);
    }
  }
  return out;
}

absl::Status TrainingConfig::Validate() const {
  if (absl::Status s = ValidateModelName(model_name); !s.ok()) {
    return KeyError("model_name", std::string(s.message()));
  }
  if (absl::Status s = network.Validate(); !s.ok()) {
    // NetworkConfig's message names its field, which is the key here.
    return absl::InvalidArgumentError(s.message());
  }
  RETURN_IF_ERROR(CheckPositive("learning_rate", learning_rate));
  if (!(adam_beta1 >= 0.0 && adam_beta1 < 1.0)) {
    return KeyError("adam_beta1", absl::StrFormat("is %g, must be in [0, 1)", adam_beta1));
  }
  if (!(adam_beta2 >= 0.0 && adam_beta2 < 1.0)) {
    return KeyError("adam_beta2", absl::StrFormat("is %g, must be in [0, 1)", adam_beta2));
  }
  RETURN_IF_ERROR(CheckNonNegative("grad_clip", grad_clip));
  if (warmup_steps < 0) {
    return KeyError("warmup_steps", absl::StrCat("is ", warmup_steps, ", must be >= 0"));
  }
  if (learning_rate_decay_step < 0) {
    return KeyError("learning_rate_decay_step",
                    absl::StrCat("is ", learning_rate_decay_step, ", must be >= 0 (0 = none)"));
  }
  if (!(learning_rate_decay_factor > 0.0 && learning_rate_decay_factor <= 1.0)) {
    return KeyError("learning_rate_decay_factor",
                    absl::StrFormat("is %g, must be in (0, 1]", learning_rate_decay_factor));
  }
  if (batch_size < 1)
    return KeyError("batch_size", absl::StrCat("is ", batch_size, ", must be >= 1"));
  if (window < 2) return KeyError("window", absl::StrCat("is ", window, ", must be >= 2"));
  if (steps < 1) return KeyError("steps", absl::StrCat("is ", steps, ", must be >= 1"));
  RETURN_IF_ERROR(CheckNonNegative("lambda", lambda));
  RETURN_IF_ERROR(CheckNonNegative("omega", omega));
  RETURN_IF_ERROR(CheckNonNegative("adversarial_weight", adversarial_weight));
  RETURN_IF_ERROR(CheckNonNegative("identity_weight", identity_weight));
  RETURN_IF_ERROR(CheckNonNegative("cycle_weight", cycle_weight));
  RETURN_IF_ERROR(CheckNonNegative("paired_weight", paired_weight));
  RETURN_IF_ERROR(CheckNonNegative("trajectory_weight", trajectory_weight));
  RETURN_IF_ERROR(CheckNonNegative("root_scale_prior_weight", root_scale_prior_weight));
  if (root_scale_prior_weight > 0.0 && !network.root_scale_from_body_ratios) {
    return KeyError("root_scale_prior_weight",
                    "needs root_scale_from_body_ratios: it pulls that root scale toward copy's");
  }
  if (trajectory_weight > 0.0 && paired_weight == 0.0) {
    return KeyError("trajectory_weight",
                    "needs paired_weight > 0: the trajectory is compared with the paired clip's");
  }
  if (cycle_weight == 0.0 && paired_weight == 0.0 && same_skeleton_probability < 1.0) {
    return KeyError("paired_weight",
                    "is 0 and so is cycle_weight: nothing ties the output to the input motion");
  }
  if (!(same_skeleton_probability >= 0.0 && same_skeleton_probability <= 1.0)) {
    return KeyError("same_skeleton_probability",
                    absl::StrFormat("is %g, must be in [0, 1]", same_skeleton_probability));
  }
  if (same_skeleton_draw != "sample" && same_skeleton_draw != "batch") {
    return KeyError("same_skeleton_draw", absl::StrCat("is \"", same_skeleton_draw,
                                                       "\", must be \"sample\" or \"batch\""));
  }
  if (loss_reduction != "frame" && loss_reduction != "element") {
    return KeyError("loss_reduction",
                    absl::StrCat("is \"", loss_reduction, "\", must be \"frame\" or \"element\""));
  }
  if (!(discriminator_margin >= 0.0 && discriminator_margin < 1.0)) {
    return KeyError("discriminator_margin",
                    absl::StrFormat("is %g, must be in [0, 1)", discriminator_margin));
  }
  if (!std::isfinite(n) || n < 1.0) {
    return KeyError("n", absl::StrFormat("is %g, must be >= 1 (1 = no weighting)", n));
  }
  for (const std::string& joint : weighted_joints) {
    if (!IsCanonicalName(joint)) {
      return KeyError("weighted_joints", absl::StrCat("'", joint, "' is not a canonical joint (",
                                                      CanonicalNameList(), ")"));
    }
  }
  RETURN_IF_ERROR(CheckNames("characters", characters));
  RETURN_IF_ERROR(CheckNames("held_out_characters", held_out_characters));
  RETURN_IF_ERROR(CheckNames("motions", motions));
  RETURN_IF_ERROR(CheckNames("held_out_motions", held_out_motions));
  for (const std::string& c : held_out_characters) {
    if (std::find(characters.begin(), characters.end(), c) == characters.end()) {
      return KeyError("held_out_characters", absl::StrCat("'", c, "' is not one of 'characters'"));
    }
  }
  const size_t training = TrainingCharacters().size();
  if (training < (same_skeleton_probability == 1.0 ? 1u : 2u)) {
    return KeyError("characters", absl::StrCat(training,
                                               " training character(s) after held_out_characters; "
                                               "unpaired retargeting needs at least 2"));
  }
  if (!std::isfinite(fps) || fps < 0.0) {
    return KeyError("fps", absl::StrFormat("is %g, must be >= 0 (0 = native)", fps));
  }
  // The spelling only: whether this machine has the GPU is the trainer's check
  // (ParseDevice), so a GPU job's config can be checked anywhere.
  if (absl::StatusOr<DeviceSpec> d = ParseDeviceSpec(device); !d.ok()) {
    return KeyError("device", std::string(d.status().message()));
  }
  if (checkpoint_interval < 1) {
    return KeyError("checkpoint_interval",
                    absl::StrCat("is ", checkpoint_interval, ", must be >= 1"));
  }
  if (log_interval < 1)
    return KeyError("log_interval", absl::StrCat("is ", log_interval, ", must be >= 1"));
  if (threads < 1) return KeyError("threads", absl::StrCat("is ", threads, ", must be >= 1"));
  if (validation_windows < 0) {
    return KeyError("validation_windows",
                    absl::StrCat("is ", validation_windows, ", must be >= 0"));
  }
  if (validation_window < 2) {
    return KeyError("validation_window", absl::StrCat("is ", validation_window, ", must be >= 2"));
  }
  return absl::OkStatus();
}

nlohmann::json TrainingConfigToJson(const TrainingConfig& c) {
  nlohmann::json j = {
      {"model_name", c.model_name},
      {"learning_rate", c.learning_rate},
      {"adam_beta1", c.adam_beta1},
      {"adam_beta2", c.adam_beta2},
      {"grad_clip", c.grad_clip},
      {"warmup_steps", c.warmup_steps},
      {"learning_rate_decay_step", c.learning_rate_decay_step},
      {"learning_rate_decay_factor", c.learning_rate_decay_factor},
      {"batch_size", c.batch_size},
      {"window", c.window},
      {"steps", c.steps},
      {"lambda", c.lambda},
      {"omega", c.omega},
      {"adversarial_weight", c.adversarial_weight},
      {"identity_weight", c.identity_weight},
      {"cycle_weight", c.cycle_weight},
      {"paired_weight", c.paired_weight},
      {"trajectory_weight", c.trajectory_weight},
      {"root_scale_prior_weight", c.root_scale_prior_weight},
      {"same_skeleton_probability", c.same_skeleton_probability},
      {"same_skeleton_draw", c.same_skeleton_draw},
      {"loss_reduction", c.loss_reduction},
      {"discriminator_margin", c.discriminator_margin},
      {"n", c.n},
      {"weighted_joints", c.weighted_joints},
      {"characters", c.characters},
      {"held_out_characters", c.held_out_characters},
      {"motions", c.motions},
      {"held_out_motions", c.held_out_motions},
      {"fps", c.fps},
      {"seed", c.seed},
      {"device", c.device},
      {"checkpoint_interval", c.checkpoint_interval},
      {"log_interval", c.log_interval},
      {"threads", c.threads},
      {"validation_windows", c.validation_windows},
      {"validation_window", c.validation_window},
  };
  // The network's keys as NetworkConfig writes them (one reader and writer).
  j.update(NetworkConfigToJson(c.network));
  return j;
}

absl::StatusOr<TrainingConfig> TrainingConfigFromJson(const nlohmann::json& json,
                                                      const std::string& source) {
  if (!json.is_object()) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": expected a JSON object of hyperparameters"));
  }
  TrainingConfig config;
  const std::map<std::string, Reader> readers = Readers(&config);
  nlohmann::json network = nlohmann::json::object();
  for (auto it = json.begin(); it != json.end(); ++it) {
    if (IsNetworkConfigKey(it.key())) {
      network[it.key()] = it.value();
      continue;
    }
    auto reader = readers.find(it.key());
    if (reader == readers.end()) {
      return absl::InvalidArgumentError(absl::StrCat(source, ": unknown key '", it.key(), "'"));
    }
    if (absl::Status s = reader->second(it.value()); !s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(source, ": ", s.message()));
    }
  }
  // NetworkConfig's messages name its field, which is the key here.
  absl::StatusOr<NetworkConfig> network_config = NetworkConfigFromJson(network);
  if (!network_config.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": ", network_config.status().message()));
  }
  config.network = *std::move(network_config);
  if (absl::Status s = config.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": ", s.message()));
  }
  return config;
}

double TrainingConfig::LearningRateAt(int64_t step) const {
  double rate = learning_rate;
  if (warmup_steps > 0) rate *= std::min(1.0, double(step + 1) / double(warmup_steps));
  if (learning_rate_decay_step > 0 && step >= learning_rate_decay_step) {
    rate *= learning_rate_decay_factor;
  }
  return rate;
}

absl::StatusOr<TrainingConfig> LoadTrainingConfig(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open the config file"));
  std::stringstream text;
  text << in.rdbuf();
  nlohmann::json json = nlohmann::json::parse(text.str(), nullptr, /*allow_exceptions=*/false,
                                              /*ignore_comments=*/true);
  if (json.is_discarded()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": malformed JSON"));
  }
  return TrainingConfigFromJson(json, path);
}

}  // namespace retarget
