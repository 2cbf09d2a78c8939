#include "model/nn/joint_weights.h"

#include <array>
#include <cmath>
#include <stdexcept>

#include "absl/strings/str_cat.h"
#include "model/core/canonical_skeleton.h"

namespace retarget {

absl::Status JointWeightConfig::Validate() const {
  if (!std::isfinite(n) || n < 1.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("JointWeightConfig: n must be finite and >= 1, got ", n));
  }
  for (const std::string& name : weighted_joints) {
    if (CanonicalIndex(name) < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("JointWeightConfig: weighted joint '", name, "' is not a canonical joint"));
    }
  }
  return absl::OkStatus();
}

torch::Tensor JointWeightMask(const JointWeightConfig& config) {
  if (absl::Status status = config.Validate(); !status.ok()) {
    throw std::invalid_argument(std::string(status.message()));
  }
  std::array<bool, kCanonicalJointCount> weighted{};
  for (const std::string& name : config.weighted_joints) weighted[CanonicalIndex(name)] = true;
  int num_weighted = 0;
  for (bool w : weighted) num_weighted += w ? 1 : 0;
  const int num_rest = kCanonicalJointCount - num_weighted;
  const double denominator = config.n * num_weighted + num_rest;
  const double base = kCanonicalJointCount / denominator;
  torch::Tensor mask = torch::empty({kCanonicalJointCount}, torch::kFloat);
  auto accessor = mask.accessor<float, 1>();
  for (int j = 0; j < kCanonicalJointCount; ++j) {
    accessor[j] = static_cast<float>(weighted[j] ? config.n * base : base);
  }
  return mask;
}

}  // namespace retarget
