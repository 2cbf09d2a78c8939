#include "model/nn/precision.h"

#include <string>

#include "absl/strings/str_cat.h"

namespace retarget {

absl::StatusOr<Precision> ParsePrecision(std::string_view name) {
  if (name == "fp32") return Precision::kFloat32;
  if (name == "bf16") return Precision::kBFloat16;
  return absl::InvalidArgumentError(
      absl::StrCat("precision '", std::string(name), "' is not one of 'fp32', 'bf16'"));
}

const char* PrecisionName(Precision precision) {
  return precision == Precision::kBFloat16 ? "bf16" : "fp32";
}

}  // namespace retarget
