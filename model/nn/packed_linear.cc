#include "model/nn/packed_linear.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "model/nn/packed_panels.h"

#ifdef RETARGET_PACKED_PANELS_X86
#define RETARGET_PACKED_LINEAR_AVX2 1
#endif

namespace retarget {
namespace {

using packed_panels::kBlockRows;
using packed_panels::kWidth;
using packed_panels::Panels;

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

#ifdef RETARGET_PACKED_LINEAR_AVX2
// Two panels at once, one AVX-512 register each per row: 6 rows x 2
// accumulators (12 independent chains, enough to cover the multiply-add's
// latency), and twice AVX2's floats per instruction. Each output is still
// bias + the in-order fused sum over the inputs, so this path gives AVX2's
// bits exactly. `columns` (1..32) outputs are stored; `second` (the next
// panel) is read only when columns > 16.
template <int Rows>
__attribute__((target("avx512f"))) void PanelPairAvx512(const float* in, int64_t in_stride,
                                                        const float* panel, int inputs,
                                                        const float* bias, float* out,
                                                        int64_t out_stride, int columns) {
  const float* second = panel + static_cast<int64_t>(inputs) * kWidth;
  const bool pair = columns > kWidth;
  __m512 acc[Rows][2];
#pragma GCC unroll 8
  for (int r = 0; r < Rows; ++r) acc[r][0] = acc[r][1] = _mm512_setzero_ps();
  if (pair) {
    for (int k = 0; k < inputs; ++k) {
      const __m512 w0 = _mm512_loadu_ps(panel + k * kWidth);
      const __m512 w1 = _mm512_loadu_ps(second + k * kWidth);
#pragma GCC unroll 8
      for (int r = 0; r < Rows; ++r) {
        const __m512 a = _mm512_set1_ps(in[r * in_stride + k]);
        acc[r][0] = _mm512_fmadd_ps(a, w0, acc[r][0]);
        acc[r][1] = _mm512_fmadd_ps(a, w1, acc[r][1]);
      }
    }
  } else {
    for (int k = 0; k < inputs; ++k) {
      const __m512 w0 = _mm512_loadu_ps(panel + k * kWidth);
#pragma GCC unroll 8
      for (int r = 0; r < Rows; ++r) {
        acc[r][0] = _mm512_fmadd_ps(_mm512_set1_ps(in[r * in_stride + k]), w0, acc[r][0]);
      }
    }
  }
  packed_panels::StorePairAvx512<Rows>(acc, bias, out, out_stride, columns);
}
#endif

using PanelFn = void (*)(const float*, int64_t, const float*, int, const float*, float*, int64_t,
                         int);

}  // namespace

// The kernel for 1..6 rows of one path, and how many panels (16 outputs
// each) one call covers.
struct PackedLinear::Kernels {
  PanelFn by_rows[kBlockRows + 1];
  int panels_per_call;
};

namespace {

constexpr PackedLinear::Kernels kPortable = {
    {nullptr, PanelPortable<1>, PanelPortable<2>, PanelPortable<3>, PanelPortable<4>,
     PanelPortable<5>, PanelPortable<6>},
    1};
#ifdef RETARGET_PACKED_LINEAR_AVX2
constexpr PackedLinear::Kernels kAvx2 = {
    {nullptr, PanelAvx2<1>, PanelAvx2<2>, PanelAvx2<3>, PanelAvx2<4>, PanelAvx2<5>, PanelAvx2<6>},
    1};
constexpr PackedLinear::Kernels kAvx512 = {
    {nullptr, PanelPairAvx512<1>, PanelPairAvx512<2>, PanelPairAvx512<3>, PanelPairAvx512<4>,
     PanelPairAvx512<5>, PanelPairAvx512<6>},
    2};
#endif

const PackedLinear::Kernels* KernelsOf(PackedLinearPath path) {
  switch (path) {
    case PackedLinearPath::kPortable:
      return &kPortable;
#ifdef RETARGET_PACKED_LINEAR_AVX2
    case PackedLinearPath::kAvx2:
      return &kAvx2;
    case PackedLinearPath::kAvx512:
      return &kAvx512;
#else
    case PackedLinearPath::kAvx2:
    case PackedLinearPath::kAvx512:
      return nullptr;
#endif
  }
  return nullptr;
}

const PackedLinear::Kernels& ChosenKernels() {
  static const PackedLinear::Kernels* const chosen = KernelsOf(PackedLinearBestPath());
  return *chosen;
}

}  // namespace

bool PackedLinearSupports(PackedLinearPath path) {
  switch (path) {
    case PackedLinearPath::kPortable:
      return true;
#ifdef RETARGET_PACKED_LINEAR_AVX2
    case PackedLinearPath::kAvx2:
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    case PackedLinearPath::kAvx512:
      // avx512f implies FMA; libgcc checks that the OS saves the zmm state.
      return __builtin_cpu_supports("avx512f");
#else
    case PackedLinearPath::kAvx2:
    case PackedLinearPath::kAvx512:
      return false;
#endif
  }
  return false;
}

PackedLinearPath PackedLinearBestPath() {
  for (const PackedLinearPath path : {PackedLinearPath::kAvx512, PackedLinearPath::kAvx2}) {
    if (PackedLinearSupports(path)) return path;
  }
  return PackedLinearPath::kPortable;
}

const char* PackedLinearPathName(PackedLinearPath path) {
  switch (path) {
    case PackedLinearPath::kPortable:
      return "portable";
    case PackedLinearPath::kAvx2:
      return "AVX2 + FMA";
    case PackedLinearPath::kAvx512:
      return "AVX-512";
  }
  return "unknown";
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
  ApplyKernels(ChosenKernels(), in, rows, in_stride, out, out_stride);
}

void PackedLinear::ApplyWith(PackedLinearPath path, const float* in, int64_t rows,
                             int64_t in_stride, float* out, int64_t out_stride) const {
  const Kernels* kernels = PackedLinearSupports(path) ? KernelsOf(path) : nullptr;
  if (kernels == nullptr) {
    std::fprintf(stderr, "PackedLinear::ApplyWith: this CPU has no %s path\n",
                 PackedLinearPathName(path));
    std::abort();
  }
  ApplyKernels(*kernels, in, rows, in_stride, out, out_stride);
}

void PackedLinear::ApplyKernels(const Kernels& kernels, const float* in, int64_t rows,
                                int64_t in_stride, float* out, int64_t out_stride) const {
  packed_panels::ForEachBlock(
      outputs_, kernels.panels_per_call, rows, [&](int p, int columns, int64_t r, int block) {
        kernels.by_rows[block](in + r * in_stride, in_stride,
                               panels_.data() + static_cast<size_t>(p) * inputs_ * kWidth, inputs_,
                               bias_.data() + p * kWidth, out + r * out_stride + p * kWidth,
                               out_stride, columns);
      });
}

}  // namespace retarget
