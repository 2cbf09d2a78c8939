#include "model/nn/device.h"

#include <torch/cuda.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"

namespace retarget {

absl::StatusOr<torch::Device> ParseDevice(const std::string& spec) {
  if (spec == "cpu") return torch::Device(torch::kCPU);
  if (spec == "auto") {
    return torch::cuda::is_available() ? torch::Device(torch::kCUDA, 0)
                                       : torch::Device(torch::kCPU);
  }
  int index = 0;
  if (spec != "cuda") {
    absl::string_view s(spec);
    if (!absl::ConsumePrefix(&s, "cuda:")) {
      return absl::InvalidArgumentError(
          absl::StrFormat("unknown device '%s' (expected auto, cpu, cuda or cuda:N)", spec));
    }
    // SimpleAtoi accepts a sign and surrounding spaces; a device index is digits only.
    bool digits = !s.empty() && s.size() <= 9;
    for (char c : s) digits = digits && c >= '0' && c <= '9';
    if (!digits || !absl::SimpleAtoi(s, &index)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "device '%s': the CUDA device index must be a non-negative integer", spec));
    }
  }
  if (!torch::cuda::is_available()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "device '%s' requested but CUDA is not available (this LibTorch build has no CUDA "
        "support or no GPU is visible); use 'cpu' or 'auto'",
        spec));
  }
  const int count = static_cast<int>(torch::cuda::device_count());
  if (index >= count) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "device '%s' requested but only %d CUDA device(s) are visible (indices 0..%d)", spec, count,
        count - 1));
  }
  return torch::Device(torch::kCUDA, static_cast<c10::DeviceIndex>(index));
}

}  // namespace retarget
