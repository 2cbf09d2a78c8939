// What the packed product kernels' tests share (packed_linear_test.cc,
// packed_linear_bf16_test.cc): shapes, random values, and the checks every
// path must pass whatever its weights' type.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace retarget::testing {

// A layer (outputs x inputs) applied to `rows` rows.
struct PackedCase {
  int outputs, inputs;
  int64_t rows;
};

inline std::vector<float> RandomValues(size_t n, std::mt19937* rng, float scale = 1.f) {
  std::uniform_real_distribution<float> value(-scale, scale);
  std::vector<float> v(n);
  for (float& x : v) x = value(*rng);
  return v;
}

// A row's outputs are the same bits alone, in any batch at any place, and with
// strided rows; nothing past a row's outputs is written. `apply(linear, in,
// rows, in_stride, out, out_stride)` runs the path under test.
template <typename Linear, typename Apply>
void ExpectARowsOutputDoesNotDependOnItsBatch(const PackedCase& c, std::mt19937* rng,
                                              const Apply& apply) {
  const std::vector<float> w = RandomValues(static_cast<size_t>(c.outputs) * c.inputs, rng);
  const std::vector<float> b = RandomValues(c.outputs, rng);
  const Linear linear(w.data(), b.data(), c.outputs, c.inputs);
  const int64_t batch = 13, in_stride = c.inputs + 3, out_stride = c.outputs + 5;
  const std::vector<float> in = RandomValues(static_cast<size_t>(batch) * in_stride, rng);
  constexpr float kUntouched = -12345.f;
  std::vector<float> batched(static_cast<size_t>(batch) * out_stride, kUntouched);
  apply(linear, in.data(), batch, in_stride, batched.data(), out_stride);
  for (int64_t r = 0; r < batch; ++r) {
    std::vector<float> alone(c.outputs);
    apply(linear, in.data() + r * in_stride, 1, in_stride, alone.data(), c.outputs);
    for (int o = 0; o < c.outputs; ++o) {
      ASSERT_EQ(batched[r * out_stride + o], alone[o])
          << c.outputs << " x " << c.inputs << ", row " << r << ", output " << o;
    }
    for (int64_t o = c.outputs; o < out_stride; ++o) {
      ASSERT_EQ(batched[r * out_stride + o], kUntouched)
          << c.outputs << " x " << c.inputs << ", row " << r << " padding " << o;
    }
  }
}

// Without a bias the outputs are the products alone (values bf16 holds
// exactly, so the products and sums are exact on every path); no rows: nothing
// written, nothing read.
template <typename Linear, typename Apply>
void ExpectWithoutBiasIsTheProductAlone(const Apply& apply) {
  const std::vector<float> w = {1.f, 2.f, 3.f, -1.f, 0.5f, 4.f};  // 2 outputs x 3 inputs
  const Linear linear(w.data(), nullptr, 2, 3);
  const std::vector<float> in = {1.f, 1.f, 2.f, 0.f, 2.f, -1.f};  // 2 rows
  std::vector<float> out(4);
  apply(linear, in.data(), 2, 3, out.data(), 2);
  EXPECT_EQ(out, (std::vector<float>{9.f, 7.5f, 1.f, -3.f}));
  apply(linear, nullptr, 0, 3, nullptr, 2);
}

}  // namespace retarget::testing
