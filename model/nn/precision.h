// The arithmetic the network's recurrent layers run in at inference. Plain
// data, no LibTorch: the server's flags and the CLI parse it.
//
// bf16 runs the encoder and decoder GRUs (nearly all of a step's FLOPs) in
// bfloat16 on oneDNN (AMX / AVX512-BF16 where the CPU has them; 3x faster at
// batch 48 on this project's Sapphire Rapids machine, docs/BENCHMARKS.md); the
// heads, the copy prior, the FK layer and the recurrent state between steps
// stay float32, so rounding does not accumulate in the state's storage.
// Where bf16 does not pay (a small network on a CPU without AMX: its float32
// packed path is faster), a model loaded for bf16 measures that and keeps its
// GRUs in float32 (NknNetwork::SetRecurrentPrecision). Training always runs
// float32.
#pragma once

#include <string_view>

#include "absl/status/statusor.h"

namespace retarget {

enum class Precision { kFloat32, kBFloat16 };

// "fp32", "bf16", or "auto": bf16 on a CPU device whose processor has native
// bf16 arithmetic (CpuHasNativeBf16), fp32 otherwise (and on CUDA, where the
// step is not the bottleneck). InvalidArgument naming the value otherwise.
absl::StatusOr<Precision> ParsePrecision(std::string_view name, bool cuda_device = false);
// AVX512-BF16 or AMX-BF16: without them bf16 is emulated and slower than fp32.
bool CpuHasNativeBf16();
const char* PrecisionName(Precision precision);

}  // namespace retarget
