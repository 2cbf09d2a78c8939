#include "model/nn/packed_linear_bf16.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "model/nn/packed_panels.h"

#ifdef RETARGET_PACKED_PANELS_X86
#define RETARGET_PACKED_LINEAR_BF16 1
#endif

namespace retarget {
namespace {

using packed_panels::kBlockRows;
using packed_panels::kWidth;
using packed_panels::Panels;

int Pairs(int inputs) { return (inputs + 1) / 2; }

float FromBf16(uint32_t bits16) {
  const uint32_t bits = bits16 << 16;
  float value;
  std::memcpy(&value, &bits, sizeof(value));
  return value;
}

// VDPBF16PS's float32 results are flushed to zero when subnormal.
float FlushSubnormal(float value) {
  return std::fabs(value) < std::numeric_limits<float>::min() ? std::copysign(0.f, value) : value;
}

// A row's inputs as bf16 pairs in the panels' lane order (2q high, 2q + 1 low).
void PackRow(const float* in, int inputs, uint32_t* pairs) {
  for (int q = 0; q < Pairs(inputs); ++q) {
    const uint32_t high = RoundToBf16(in[2 * q]);
    const uint32_t low = 2 * q + 1 < inputs ? RoundToBf16(in[2 * q + 1]) : 0u;
    pairs[q] = high << 16 | low;
  }
}

// The portable path: one block of `rows` rows times `columns` (<= 32)
// outputs of two adjacent panels, the sums in VDPBF16PS's order.
void PanelsPortable(const uint32_t* in, int64_t in_stride, const uint32_t* panel, int pairs,
                    const float* bias, float* out, int64_t out_stride, int rows, int columns) {
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < columns; ++c) {
      const uint32_t* lanes =
          panel + static_cast<int64_t>(c / kWidth) * pairs * kWidth + c % kWidth;
      float acc = 0.f;
      for (int q = 0; q < pairs; ++q) {
        const uint32_t w = lanes[static_cast<int64_t>(q) * kWidth], a = in[r * in_stride + q];
        acc = FlushSubnormal(acc + FromBf16(w >> 16) * FromBf16(a >> 16));
        acc = FlushSubnormal(acc + FromBf16(w & 0xFFFF) * FromBf16(a & 0xFFFF));
      }
      out[r * out_stride + c] = acc + bias[c];
    }
  }
}

#ifdef RETARGET_PACKED_LINEAR_BF16
// Two panels a call (as PackedLinear's AVX-512 kernel), a pair of inputs per
// instruction; `second` is read only when columns > 16.
template <int Rows>
__attribute__((target("avx512f,avx512bf16"))) void PanelsAvx512Bf16(
    const uint32_t* in, int64_t in_stride, const uint32_t* panel, int pairs, const float* bias,
    float* out, int64_t out_stride, int columns) {
  const uint32_t* second = panel + static_cast<int64_t>(pairs) * kWidth;
  const bool pair = columns > kWidth;
  __m512 acc[Rows][2];
#pragma GCC unroll 8
  for (int r = 0; r < Rows; ++r) acc[r][0] = acc[r][1] = _mm512_setzero_ps();
  if (pair) {
    for (int q = 0; q < pairs; ++q) {
      const __m512bh w0 = (__m512bh)_mm512_loadu_si512(panel + q * kWidth);
      const __m512bh w1 = (__m512bh)_mm512_loadu_si512(second + q * kWidth);
#pragma GCC unroll 8
      for (int r = 0; r < Rows; ++r) {
        const __m512bh a = (__m512bh)_mm512_set1_epi32(static_cast<int>(in[r * in_stride + q]));
        acc[r][0] = _mm512_dpbf16_ps(acc[r][0], w0, a);
        acc[r][1] = _mm512_dpbf16_ps(acc[r][1], w1, a);
      }
    }
  } else {
    for (int q = 0; q < pairs; ++q) {
      const __m512bh w0 = (__m512bh)_mm512_loadu_si512(panel + q * kWidth);
#pragma GCC unroll 8
      for (int r = 0; r < Rows; ++r) {
        const __m512bh a = (__m512bh)_mm512_set1_epi32(static_cast<int>(in[r * in_stride + q]));
        acc[r][0] = _mm512_dpbf16_ps(acc[r][0], w0, a);
      }
    }
  }
  packed_panels::StorePairAvx512<Rows>(acc, bias, out, out_stride, columns);
}

using PanelFn = void (*)(const uint32_t*, int64_t, const uint32_t*, int, const float*, float*,
                         int64_t, int);
constexpr PanelFn kAvx512Bf16ByRows[kBlockRows + 1] = {nullptr,
                                                       PanelsAvx512Bf16<1>,
                                                       PanelsAvx512Bf16<2>,
                                                       PanelsAvx512Bf16<3>,
                                                       PanelsAvx512Bf16<4>,
                                                       PanelsAvx512Bf16<5>,
                                                       PanelsAvx512Bf16<6>};
#endif

}  // namespace

uint16_t RoundToBf16(float value) {
  uint32_t bits;
  std::memcpy(&bits, &value, sizeof(bits));
  if ((bits & 0x7FFFFFFFu) > 0x7F800000u) return static_cast<uint16_t>(bits >> 16 | 0x40);  // NaN
  if ((bits & 0x7F800000u) == 0) return static_cast<uint16_t>(bits >> 16 & 0x8000);  // subnormal
  bits += 0x7FFFu + (bits >> 16 & 1u);
  return static_cast<uint16_t>(bits >> 16);
}

bool PackedLinearBf16::Supported() {
#ifdef RETARGET_PACKED_LINEAR_BF16
  static const bool supported =
      __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bf16");
  return supported;
#else
  return false;
#endif
}

PackedLinearBf16::PackedLinearBf16(const float* weight, const float* bias, int outputs, int inputs)
    : inputs_(inputs),
      outputs_(outputs),
      panels_(static_cast<size_t>(Panels(outputs)) * Pairs(inputs) * kWidth, 0u),
      bias_(static_cast<size_t>(Panels(outputs)) * kWidth, 0.f) {
  std::vector<uint32_t> row(Pairs(inputs));
  for (int o = 0; o < outputs; ++o) {
    PackRow(weight + static_cast<size_t>(o) * inputs, inputs, row.data());
    uint32_t* lanes =
        panels_.data() + static_cast<size_t>(o / kWidth) * Pairs(inputs) * kWidth + o % kWidth;
    for (int q = 0; q < Pairs(inputs); ++q) lanes[static_cast<size_t>(q) * kWidth] = row[q];
    if (bias != nullptr) bias_[o] = bias[o];
  }
}

void PackedLinearBf16::Apply(const float* in, int64_t rows, int64_t in_stride, float* out,
                             int64_t out_stride) const {
  Run(!Supported(), in, rows, in_stride, out, out_stride);
}

void PackedLinearBf16::ApplyPortable(const float* in, int64_t rows, int64_t in_stride, float* out,
                                     int64_t out_stride) const {
  Run(/*portable=*/true, in, rows, in_stride, out, out_stride);
}

void PackedLinearBf16::Run(bool portable, const float* in, int64_t rows, int64_t in_stride,
                           float* out, int64_t out_stride) const {
  if (rows <= 0) return;
  const int pairs = Pairs(inputs_);
  // The rows rounded once per call, not once per panel; per thread, so a
  // step allocates only when its batch outgrows the last one.
  thread_local std::vector<uint32_t> packed_rows;
  packed_rows.resize(static_cast<size_t>(rows) * pairs);
  for (int64_t r = 0; r < rows; ++r) {
    PackRow(in + r * in_stride, inputs_, packed_rows.data() + r * pairs);
  }
  // Two panels a call on both paths.
  packed_panels::ForEachBlock(outputs_, 2, rows, [&](int p, int columns, int64_t r, int block) {
    const uint32_t* panel = panels_.data() + static_cast<size_t>(p) * pairs * kWidth;
    const uint32_t* block_in = packed_rows.data() + r * pairs;
    const float* bias = bias_.data() + p * kWidth;
    float* block_out = out + r * out_stride + p * kWidth;
#ifdef RETARGET_PACKED_LINEAR_BF16
    if (!portable) {
      kAvx512Bf16ByRows[block](block_in, pairs, panel, pairs, bias, block_out, out_stride, columns);
      return;
    }
#endif
    PanelsPortable(block_in, pairs, panel, pairs, bias, block_out, out_stride, block, columns);
  });
}

}  // namespace retarget
