#include "model/nn/device_spec.h"

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"

namespace retarget {

absl::StatusOr<DeviceSpec> ParseDeviceSpec(const std::string& spec) {
  if (spec == "cpu") return DeviceSpec{DeviceSpec::Kind::kCpu, 0};
  if (spec == "auto") return DeviceSpec{DeviceSpec::Kind::kAuto, 0};
  if (spec == "cuda") return DeviceSpec{DeviceSpec::Kind::kCuda, 0};
  absl::string_view s(spec);
  if (!absl::ConsumePrefix(&s, "cuda:")) {
    return absl::InvalidArgumentError(
        absl::StrFormat("unknown device '%s' (expected auto, cpu, cuda or cuda:N)", spec));
  }
  // SimpleAtoi accepts a sign and surrounding spaces; a device index is digits only.
  bool digits = !s.empty() && s.size() <= 9;
  for (char c : s) digits = digits && c >= '0' && c <= '9';
  int index = 0;
  if (!digits || !absl::SimpleAtoi(s, &index)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "device '%s': the CUDA device index must be a non-negative integer", spec));
  }
  return DeviceSpec{DeviceSpec::Kind::kCuda, index};
}

}  // namespace retarget
