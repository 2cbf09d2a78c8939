#include "model/nn/packed_linear.h"

#include <algorithm>
#include <cstring>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define RETARGET_PACKED_LINEAR_AVX2 1
#endif

namespace retarget {
namespace {

constexpr int kWidth = PackedLinear::kPanelWidth;
// Rows per block: 6 rows x 2 registers of accumulators + 2 of weights + 1
// broadcast fill 15 of AVX2's 16 registers.
constexpr int kBlockRows = 6;

// One block of `Rows` rows times one panel: the sums over every input, then
// the bias, the first `columns` (<= 16) of them stored.
template <int Rows>
void PanelPortable(const float* in, int64_t in_stride, const float* panel, int inputs,
                   const float* bias, float* out, int64_t out_stride, int columns) {
  float acc[Rows][kWidth] = {};
  for (int k = 0; k < inputs; ++k) {
    const float* w = panel + k * kWidth;
#pragma GCC unroll 8
    for (int r = 0; r < Rows; ++r) {
      const float a = in[r * in_stride + k];
      for (int j = 0; j < kWidth; ++j) acc[r][j] += a * w[j];
    }
  }
  for (int r = 0; r < Rows; ++r) {
    for (int j = 0; j < columns; ++j) out[r * out_stride + j] = acc[r][j] + bias[j];
  }
}

#ifdef RETARGET_PACKED_LINEAR_AVX2
template <int Rows>
__attribute__((target("avx2,fma"))) void PanelAvx2(const float* in, int64_t in_stride,
                                                   const float* panel, int inputs,
                                                   const float* bias, float* out,
                                                   int64_t out_stride, int columns) {
  __m256 acc[Rows][2];
  // Unrolled so that the accumulators live in registers (at -O2 GCC kept
  // them on the stack: a load and a store around every multiply-add).
#pragma GCC unroll 8
  for (int r = 0; r < Rows; ++r) acc[r][0] = acc[r][1] = _mm256_setzero_ps();
  for (int k = 0; k < inputs; ++k) {
    const __m256 w0 = _mm256_loadu_ps(panel + k * kWidth);
    const __m256 w1 = _mm256_loadu_ps(panel + k * kWidth + 8);
#pragma GCC unroll 8
    for (int r = 0; r < Rows; ++r) {
      const __m256 a = _mm256_broadcast_ss(in + r * in_stride + k);
      acc[r][0] = _mm256_fmadd_ps(a, w0, acc[r][0]);
      acc[r][1] = _mm256_fmadd_ps(a, w1, acc[r][1]);
    }
  }
  const __m256 b0 = _mm256_loadu_ps(bias), b1 = _mm256_loadu_ps(bias + 8);
#pragma GCC unroll 8
  for (int r = 0; r < Rows; ++r) {
    float* o = out + r * out_stride;
    const __m256 s0 = _mm256_add_ps(acc[r][0], b0), s1 = _mm256_add_ps(acc[r][1], b1);
    if (columns == kWidth) {
      _mm256_storeu_ps(o, s0);
      _mm256_storeu_ps(o + 8, s1);
    } else {
      alignas(32) float row[kWidth];
      _mm256_store_ps(row, s0);
      _mm256_store_ps(row + 8, s1);
      std::memcpy(o, row, sizeof(float) * columns);
    }
  }
}
#endif

using PanelFn = void (*)(const float*, int64_t, const float*, int, const float*, float*, int64_t,
                         int);

}  // namespace

// The kernel for 1..6 rows of one path.
struct PackedLinear::Kernels {
  PanelFn by_rows[kBlockRows + 1];
};

namespace {

constexpr PackedLinear::Kernels kPortable = {{nullptr, PanelPortable<1>, PanelPortable<2>,
                                              PanelPortable<3>, PanelPortable<4>, PanelPortable<5>,
                                              PanelPortable<6>}};
#ifdef RETARGET_PACKED_LINEAR_AVX2
constexpr PackedLinear::Kernels kAvx2 = {
    {nullptr, PanelAvx2<1>, PanelAvx2<2>, PanelAvx2<3>, PanelAvx2<4>, PanelAvx2<5>, PanelAvx2<6>}};
#endif

const PackedLinear::Kernels& ChosenKernels() {
#ifdef RETARGET_PACKED_LINEAR_AVX2
  static const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  if (avx2) return kAvx2;
#endif
  return kPortable;
}

int Panels(int outputs) { return (outputs + kWidth - 1) / kWidth; }

}  // namespace

bool PackedLinearUsesAvx2() {
#ifdef RETARGET_PACKED_LINEAR_AVX2
  return &ChosenKernels() == &kAvx2;
#else
  return false;
#endif
}

PackedLinear::PackedLinear(const float* weight, const float* bias, int outputs, int inputs)
    : inputs_(inputs),
      outputs_(outputs),
      panels_(static_cast<size_t>(Panels(outputs)) * inputs * kWidth, 0.f),
      bias_(static_cast<size_t>(Panels(outputs)) * kWidth, 0.f) {
  for (int o = 0; o < outputs; ++o) {
    float* panel = panels_.data() + static_cast<size_t>(o / kWidth) * inputs * kWidth;
    for (int k = 0; k < inputs; ++k) {
      panel[static_cast<size_t>(k) * kWidth + o % kWidth] =
          weight[static_cast<size_t>(o) * inputs + k];
    }
    if (bias != nullptr) bias_[o] = bias[o];
  }
}

void PackedLinear::Apply(const float* in, int64_t rows, int64_t in_stride, float* out,
                         int64_t out_stride) const {
  ApplyWith(ChosenKernels(), in, rows, in_stride, out, out_stride);
}

void PackedLinear::ApplyPortable(const float* in, int64_t rows, int64_t in_stride, float* out,
                                 int64_t out_stride) const {
  ApplyWith(kPortable, in, rows, in_stride, out, out_stride);
}

void PackedLinear::ApplyWith(const Kernels& kernels, const float* in, int64_t rows,
                             int64_t in_stride, float* out, int64_t out_stride) const {
  const int panels = Panels(outputs_);
  // Panels outside, row blocks inside: a panel (inputs x 16 floats, 18 KiB for
  // a 286-input layer) stays in L1 while the rows stream past it, so the
  // weights are read from memory once per call whatever the batch.
  for (int p = 0; p < panels; ++p) {
    const float* panel = panels_.data() + static_cast<size_t>(p) * inputs_ * kWidth;
    const int columns = std::min(kWidth, outputs_ - p * kWidth);
    for (int64_t r = 0; r < rows; r += kBlockRows) {
      const int block = static_cast<int>(std::min<int64_t>(kBlockRows, rows - r));
      kernels.by_rows[block](in + r * in_stride, in_stride, panel, inputs_,
                             bias_.data() + p * kWidth, out + r * out_stride + p * kWidth,
                             out_stride, columns);
    }
  }
}

}  // namespace retarget
