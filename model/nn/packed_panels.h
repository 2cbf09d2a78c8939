// What the packed product kernels share (packed_linear.h: float32 weights,
// packed_linear_bf16.h: bf16 weights): the panel layout's sizes, the walk
// over panels and row blocks, and the AVX-512 kernels' store of a block of
// two panels. Internal to model/nn; plain arrays, no LibTorch.
#pragma once

#include <algorithm>
#include <cstdint>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define RETARGET_PACKED_PANELS_X86 1
#endif

namespace retarget::packed_panels {

// Outputs per panel: two AVX2 registers of eight floats, one of AVX-512's.
inline constexpr int kWidth = 16;
// Rows per block: 6 rows x 2 registers of accumulators (+ the weights and a
// broadcast) fill AVX2's 16 registers, and give AVX-512's two-panel kernels
// 12 independent chains, enough to cover the multiply-add's latency.
inline constexpr int kBlockRows = 6;

inline int Panels(int outputs) { return (outputs + kWidth - 1) / kWidth; }

// Panels outside, row blocks inside: a kernel's panels (inputs x 16 values
// each, 18 KiB for a 286-input float32 layer) stay in L1 while the rows
// stream past them, so the weights are read from memory once per call
// whatever the batch. Calls block(first panel, outputs of this call (at most
// 16 x panels_per_call), first row, rows of this block (1..kBlockRows)).
template <typename Block>
void ForEachBlock(int outputs, int panels_per_call, int64_t rows, const Block& block) {
  const int panels = Panels(outputs);
  for (int p = 0; p < panels; p += panels_per_call) {
    const int columns = std::min(kWidth * panels_per_call, outputs - p * kWidth);
    for (int64_t r = 0; r < rows; r += kBlockRows) {
      block(p, columns, r, static_cast<int>(std::min<int64_t>(kBlockRows, rows - r)));
    }
  }
}

#ifdef RETARGET_PACKED_PANELS_X86
// Adds `bias` (two panels' worth, padded) to each row's two accumulators and
// stores its first `columns` (1..32) outputs; the second panel's only when
// columns > 16.
template <int Rows>
__attribute__((target("avx512f"))) inline void StorePairAvx512(const __m512 (&acc)[Rows][2],
                                                               const float* bias, float* out,
                                                               int64_t out_stride, int columns) {
  const auto mask = [](int n) {
    return n >= kWidth ? static_cast<__mmask16>(0xFFFF)
                       : static_cast<__mmask16>(n <= 0 ? 0u : (1u << n) - 1);
  };
  const bool pair = columns > kWidth;
  const __mmask16 mask0 = mask(columns), mask1 = mask(columns - kWidth);
  const __m512 b0 = _mm512_loadu_ps(bias);
  const __m512 b1 = pair ? _mm512_loadu_ps(bias + kWidth) : _mm512_setzero_ps();
#pragma GCC unroll 8
  for (int r = 0; r < Rows; ++r) {
    float* o = out + r * out_stride;
    _mm512_mask_storeu_ps(o, mask0, _mm512_add_ps(acc[r][0], b0));
    if (pair) _mm512_mask_storeu_ps(o + kWidth, mask1, _mm512_add_ps(acc[r][1], b1));
  }
}
#endif

}  // namespace retarget::packed_panels
