// The arithmetic the network's recurrent layers run in at inference. Plain
// data, no LibTorch: the server's flags and the CLI parse it.
//
// bf16 runs the encoder and decoder GRUs (nearly all of a step's FLOPs) in
// bfloat16 on oneDNN (AMX / AVX512-BF16 where the CPU has them; 3x faster at
// batch 48 on this project's Sapphire Rapids machine, docs/BENCHMARKS.md); the
// heads, the copy prior, the FK layer and the recurrent state between steps
// stay float32, so rounding does not accumulate in the state's storage.
// Training always runs float32.
#pragma once

#include <string_view>

#include "absl/status/statusor.h"

namespace retarget {

enum class Precision { kFloat32, kBFloat16 };

// "fp32" or "bf16"; InvalidArgument naming the value otherwise.
absl::StatusOr<Precision> ParsePrecision(std::string_view name);
const char* PrecisionName(Precision precision);

}  // namespace retarget
