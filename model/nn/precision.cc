#include "model/nn/precision.h"

#include <string>

#include "absl/strings/str_cat.h"

namespace retarget {

bool CpuHasNativeBf16() {
#if defined(__x86_64__) && defined(__GNUC__)
  return __builtin_cpu_supports("avx512bf16") || __builtin_cpu_supports("amx-bf16");
#else
  return false;
#endif
}

absl::StatusOr<Precision> ParsePrecision(std::string_view name, bool cuda_device) {
  if (name == "fp32") return Precision::kFloat32;
  if (name == "bf16") return Precision::kBFloat16;
  if (name == "auto") {
    return !cuda_device && CpuHasNativeBf16() ? Precision::kBFloat16 : Precision::kFloat32;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("precision '", std::string(name), "' is not one of 'fp32', 'bf16', 'auto'"));
}

const char* PrecisionName(Precision precision) {
  return precision == Precision::kBFloat16 ? "bf16" : "fp32";
}

}  // namespace retarget
