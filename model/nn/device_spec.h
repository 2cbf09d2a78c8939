// The spelling of a device ("auto", "cpu", "cuda", "cuda:N"), read without
// LibTorch: a config can be checked (and fuzzed) on any machine; ParseDevice
// (device.h) resolves a spec against the machine's GPUs.
#pragma once

#include <string>

#include "absl/status/statusor.h"

namespace retarget {

struct DeviceSpec {
  enum class Kind { kAuto, kCpu, kCuda };
  Kind kind = Kind::kAuto;
  int index = 0;  // kCuda only
};

// InvalidArgument for any other spelling (including a malformed or negative N).
absl::StatusOr<DeviceSpec> ParseDeviceSpec(const std::string& spec);

}  // namespace retarget
