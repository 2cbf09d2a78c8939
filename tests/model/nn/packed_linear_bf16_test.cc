#include "model/nn/packed_linear_bf16.h"

#include <cmath>
#include <cstring>
#include <iostream>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "tests/float_bounds.h"
#include "tests/model/nn/packed_test_util.h"

namespace retarget {
namespace {

using Case = testing::PackedCase;
using testing::RandomValues;

// Shapes around the panel pair (32 outputs), an odd input count (a half
// pair), the block (6 rows), and the paper-size network's layers (1536 x 512
// GRU weights, 1536 x 352 the decoder's first).
const Case kCases[] = {{1, 1, 1},      {5, 7, 1},     {16, 3, 6},    {17, 13, 7},
                       {33, 64, 13},   {93, 127, 48}, {384, 286, 5}, {384, 128, 20},
                       {1536, 512, 3}, {1536, 352, 9}};

// The shared checks' way in: the CPU's path.
void Apply(const PackedLinearBf16& linear, const float* in, int64_t rows, int64_t in_stride,
           float* out, int64_t out_stride) {
  linear.Apply(in, rows, in_stride, out, out_stride);
}

float Bf16Value(float value) {
  const uint32_t bits = static_cast<uint32_t>(RoundToBf16(value)) << 16;
  float rounded;
  std::memcpy(&rounded, &bits, sizeof(rounded));
  return rounded;
}

TEST(RoundToBf16Test, RoundsToNearestEvenAndKeepsSpecials) {
  EXPECT_EQ(RoundToBf16(1.f), 0x3F80);
  EXPECT_EQ(RoundToBf16(-2.f), 0xC000);
  // bf16 keeps 7 fraction bits: 1 + 2^-8 is halfway, to the even 1; 1 + 3 *
  // 2^-8 is halfway too, to the even 1 + 2^-6; just above halfway rounds up.
  EXPECT_EQ(RoundToBf16(1.f + 0x1p-8f), 0x3F80);
  EXPECT_EQ(RoundToBf16(1.f + 3 * 0x1p-8f), 0x3F82);
  EXPECT_EQ(RoundToBf16(1.f + 0x1p-8f + 0x1p-20f), 0x3F81);
  EXPECT_EQ(RoundToBf16(std::numeric_limits<float>::infinity()), 0x7F80);
  EXPECT_EQ(RoundToBf16(-std::numeric_limits<float>::infinity()), 0xFF80);
  EXPECT_TRUE(std::isnan(Bf16Value(std::numeric_limits<float>::quiet_NaN())));
  EXPECT_EQ(RoundToBf16(std::numeric_limits<float>::max()), 0x7F80);  // past bf16's largest
  EXPECT_EQ(RoundToBf16(std::numeric_limits<float>::denorm_min()), 0x0000);
  EXPECT_EQ(RoundToBf16(-std::numeric_limits<float>::denorm_min()), 0x8000);
  EXPECT_EQ(RoundToBf16(std::numeric_limits<float>::min()), 0x0080);
}

// The portable path against the exact sum (double) of the rounded operands:
// every product is exact in float32, so only the additions round.
TEST(PackedLinearBf16Test, EachOutputIsTheSumOfRoundedProductsWithinRoundoff) {
  std::cout << "[ this CPU's bf16 kernel: "
            << (PackedLinearBf16::Supported() ? "AVX512-BF16" : "none (portable only)") << " ]\n";
  std::mt19937 rng(17);
  for (const Case& c : kCases) {
    const std::vector<float> w = RandomValues(static_cast<size_t>(c.outputs) * c.inputs, &rng);
    const std::vector<float> b = RandomValues(c.outputs, &rng, 4.f);
    const std::vector<float> in = RandomValues(static_cast<size_t>(c.rows) * c.inputs, &rng, 2.f);
    const PackedLinearBf16 linear(w.data(), b.data(), c.outputs, c.inputs);
    EXPECT_EQ(linear.outputs(), c.outputs);
    EXPECT_EQ(linear.inputs(), c.inputs);
    std::vector<float> out(static_cast<size_t>(c.rows) * c.outputs);
    linear.ApplyPortable(in.data(), c.rows, c.inputs, out.data(), c.outputs);
    for (int64_t r = 0; r < c.rows; ++r) {
      for (int o = 0; o < c.outputs; ++o) {
        double exact = b[o], magnitude = std::abs(b[o]);
        for (int k = 0; k < c.inputs; ++k) {
          const double term =
              static_cast<double>(Bf16Value(in[r * c.inputs + k])) * Bf16Value(w[o * c.inputs + k]);
          exact += term;
          magnitude += std::abs(term);
        }
        ASSERT_LE(std::abs(out[r * c.outputs + o] - exact),
                  testing::SumBound(c.inputs + 1, magnitude, 0))
            << c.outputs << " x " << c.inputs << ", row " << r << ", output " << o;
      }
    }
  }
}

// The AVX512-BF16 kernel adds in the portable path's order: the same bits.
TEST(PackedLinearBf16Test, TheKernelGivesThePortableBits) {
  if (!PackedLinearBf16::Supported()) {
    GTEST_SKIP() << "this CPU has no AVX512-BF16 (a network keeps LibTorch's bf16 GRUs there)";
  }
  std::mt19937 rng(19);
  for (const Case& c : kCases) {
    for (const int64_t rows : {c.rows, int64_t{1}, int64_t{64}}) {
      const std::vector<float> w = RandomValues(static_cast<size_t>(c.outputs) * c.inputs, &rng);
      const std::vector<float> b = RandomValues(c.outputs, &rng);
      const std::vector<float> in = RandomValues(static_cast<size_t>(rows) * c.inputs, &rng, 3.f);
      const PackedLinearBf16 linear(w.data(), b.data(), c.outputs, c.inputs);
      std::vector<float> kernel(static_cast<size_t>(rows) * c.outputs), portable(kernel.size());
      linear.Apply(in.data(), rows, c.inputs, kernel.data(), c.outputs);
      linear.ApplyPortable(in.data(), rows, c.inputs, portable.data(), c.outputs);
      ASSERT_EQ(kernel, portable) << c.outputs << " x " << c.inputs << ", " << rows << " rows";
    }
  }
}

// testing::ExpectARowsOutputDoesNotDependOnItsBatch through Apply.
TEST(PackedLinearBf16Test, ARowsOutputDoesNotDependOnItsBatch) {
  std::mt19937 rng(23);
  for (const Case& c : kCases) {
    testing::ExpectARowsOutputDoesNotDependOnItsBatch<PackedLinearBf16>(c, &rng, Apply);
    if (::testing::Test::HasFatalFailure()) return;
  }
}

TEST(PackedLinearBf16Test, WithoutBiasIsTheProductAlone) {
  testing::ExpectWithoutBiasIsTheProductAlone<PackedLinearBf16>(Apply);
}

}  // namespace
}  // namespace retarget
