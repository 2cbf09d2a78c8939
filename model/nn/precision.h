// The arithmetic the network's recurrent layers run in at inference. Plain
// data, no LibTorch: the server's flags and the CLI parse it.
//
// bf16 runs the products of the encoder and decoder GRUs (nearly all of a
// step's FLOPs) in bfloat16: on a CPU with AVX512-BF16 through weights packed
// in bf16 with float32 sums, gates and state (packed_linear_bf16.h; on a Zen 5
// 1.4-2.2x as fast as float32's step, docs/BENCHMARKS.md), elsewhere through LibTorch's
// bf16 GRU on oneDNN (AMX where the CPU has it; 3x faster at batch 48 on this
// project's Sapphire Rapids machine); the heads, the copy prior, the FK layer
// and the recurrent state between steps stay float32, so rounding does not
// accumulate in the state's storage. Where bf16 does not pay, a model loaded
// for bf16 measures that and keeps its GRUs in float32
// (NknNetwork::SetRecurrentPrecision). Training always runs float32.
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
