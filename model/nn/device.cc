#include "model/nn/device.h"

#include <torch/cuda.h>

#include "absl/strings/str_format.h"
#include "model/nn/device_spec.h"

namespace retarget {

absl::StatusOr<torch::Device> ParseDevice(const std::string& spec) {
  absl::StatusOr<DeviceSpec> parsed = ParseDeviceSpec(spec);
  if (!parsed.ok()) return parsed.status();
  if (parsed->kind == DeviceSpec::Kind::kCpu) return torch::Device(torch::kCPU);
  if (parsed->kind == DeviceSpec::Kind::kAuto) {
    return torch::cuda::is_available() ? torch::Device(torch::kCUDA, 0)
                                       : torch::Device(torch::kCPU);
  }
  if (!torch::cuda::is_available()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "device '%s' requested but CUDA is not available (this LibTorch build has no CUDA "
        "support or no GPU is visible); use 'cpu' or 'auto'",
        spec));
  }
  const int count = static_cast<int>(torch::cuda::device_count());
  if (parsed->index >= count) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "device '%s' requested but only %d CUDA device(s) are visible (indices 0..%d)", spec, count,
        count - 1));
  }
  return torch::Device(torch::kCUDA, static_cast<c10::DeviceIndex>(parsed->index));
}

}  // namespace retarget
