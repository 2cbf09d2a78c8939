// out = in W^T + b like PackedLinear, with W held in bfloat16 and each input
// row rounded to bfloat16, the products summed in float32: what `--precision
// bf16` asks of a GRU's products, at half the weight bytes of float32 and,
// on a CPU with AVX512-BF16 (VDPBF16PS: two products per float lane), twice
// AVX-512's products per instruction. Unlike LibTorch's bf16 GRU copies, the
// gates, the hidden state and the sums stay float32: only the products'
// operands are rounded.
//
// Each output is bias + the in-order sum over the inputs of bf16(in[k]) *
// bf16(W[o][k]) (each product exact in float32, each addition rounded to
// nearest even, bfloat16 and float32 subnormals taken as zero, as VDPBF16PS
// does), whatever the batch: a stream's numbers do not depend on the streams
// it is batched with. The portable path computes the same sums one at a time
// and gives the same bits (the tests check it); it is only fast enough for
// them, so a network packs bf16 weights only where Supported().
// No LibTorch here: it is plain arrays.
#pragma once

#include <cstdint>
#include <vector>

namespace retarget {

class PackedLinearBf16 {
 public:
  // Whether this CPU runs the AVX512-BF16 kernel.
  static bool Supported();

  PackedLinearBf16() = default;
  // `weight` (outputs x inputs, row-major) is rounded to bfloat16 (to nearest
  // even, as torch's to(kBFloat16)); `bias` (outputs; nullptr for none) stays
  // float32.
  PackedLinearBf16(const float* weight, const float* bias, int outputs, int inputs);

  int inputs() const { return inputs_; }
  int outputs() const { return outputs_; }

  // For r in [0, rows): out[r * out_stride + o] = bias[o] + sum_k bf16(in[r * in_stride + k])
  // bf16(W[o][k]). The AVX512-BF16 kernel where Supported(), else the portable
  // path. `in` and `out` must not overlap.
  void Apply(const float* in, int64_t rows, int64_t in_stride, float* out,
             int64_t out_stride) const;
  // Apply through the portable path whatever the CPU.
  void ApplyPortable(const float* in, int64_t rows, int64_t in_stride, float* out,
                     int64_t out_stride) const;

 private:
  int inputs_ = 0, outputs_ = 0;
  // Panel p holds outputs [16p, 16p + 16), the inputs in pairs: pair q of
  // output 16p + j is the 32-bit lane at (p * pairs + q) * 16 + j, W[.][2q] in
  // its high half (VDPBF16PS adds the high product first), W[.][2q + 1] (zero
  // past the last input) in the low half; zero past the last output.
  std::vector<uint32_t> panels_;
  std::vector<float> bias_;  // padded with zeros to a whole panel

  void Run(bool portable, const float* in, int64_t rows, int64_t in_stride, float* out,
           int64_t out_stride) const;
};

// Round to nearest even, as torch's to(kBFloat16) (NaN stays a NaN);
// subnormals become zero of their sign (VDPBF16PS takes them as zero).
uint16_t RoundToBf16(float value);

}  // namespace retarget
