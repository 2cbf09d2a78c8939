// Choosing where the network runs from a user-facing string.
#pragma once

#include <string>

#include <torch/types.h>

#include "absl/status/statusor.h"

namespace retarget {

// "auto": cuda:0 when torch::cuda::is_available(), else cpu; "cpu"; "cuda"
// (= cuda:0); "cuda:N". InvalidArgument for any other spelling (including a
// malformed or negative N); FailedPrecondition when CUDA is requested but this
// LibTorch build or machine has none, or N is not below the device count.
absl::StatusOr<torch::Device> ParseDevice(const std::string& spec);

}  // namespace retarget
