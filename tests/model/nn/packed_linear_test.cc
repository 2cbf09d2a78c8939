#include "model/nn/packed_linear.h"

#include <cmath>
#include <iostream>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "tests/float_bounds.h"
#include "tests/model/nn/packed_test_util.h"

namespace retarget {
namespace {

using Case = testing::PackedCase;
using testing::RandomValues;

// Shapes around the panel (16 outputs) and block (6 rows) edges, and the
// shipped model's layers (384 x 286 and 384 x 128 GRU weights, 88 x 128 head).
const Case kCases[] = {{1, 1, 1},    {5, 7, 1},     {16, 3, 6},    {17, 13, 7},
                       {33, 64, 13}, {93, 128, 48}, {384, 286, 5}, {384, 128, 20}};

// Every path: Apply (this CPU's best) and each kernel the CPU has.
class PackedLinearTest : public ::testing::TestWithParam<PackedLinearPath> {
 protected:
  void SetUp() override {
    if (!PackedLinearSupports(GetParam())) {
      GTEST_SKIP() << "this CPU has no " << PackedLinearPathName(GetParam()) << " path (Apply runs "
                   << PackedLinearPathName(PackedLinearBestPath()) << ")";
    }
  }
  static void Run(const PackedLinear& linear, const float* in, int64_t rows, int64_t in_stride,
                  float* out, int64_t out_stride) {
    linear.ApplyWith(GetParam(), in, rows, in_stride, out, out_stride);
  }
};

INSTANTIATE_TEST_SUITE_P(Paths, PackedLinearTest,
                         ::testing::Values(PackedLinearPath::kPortable, PackedLinearPath::kAvx2,
                                           PackedLinearPath::kAvx512),
                         [](const ::testing::TestParamInfo<PackedLinearPath>& info) {
                           switch (info.param) {
                             case PackedLinearPath::kPortable:
                               return "Portable";
                             case PackedLinearPath::kAvx2:
                               return "Avx2";
                             case PackedLinearPath::kAvx512:
                               return "Avx512";
                           }
                           return "Unknown";
                         });

// Every output against the exact sum (double), within float32's bound for a
// sum of inputs + 1 terms (each product rounded once more where not fused).
TEST_P(PackedLinearTest, EachOutputIsTheLinearMapWithinRoundoff) {
  std::cout << "[ this CPU's PackedLinear path: " << PackedLinearPathName(PackedLinearBestPath())
            << " ]\n";
  std::mt19937 rng(7);
  for (const Case& c : kCases) {
    const std::vector<float> w = RandomValues(static_cast<size_t>(c.outputs) * c.inputs, &rng);
    const std::vector<float> b = RandomValues(c.outputs, &rng, 4.f);
    const std::vector<float> in = RandomValues(static_cast<size_t>(c.rows) * c.inputs, &rng, 2.f);
    const PackedLinear linear(w.data(), b.data(), c.outputs, c.inputs);
    EXPECT_EQ(linear.outputs(), c.outputs);
    EXPECT_EQ(linear.inputs(), c.inputs);
    std::vector<float> out(static_cast<size_t>(c.rows) * c.outputs);
    Run(linear, in.data(), c.rows, c.inputs, out.data(), c.outputs);
    for (int64_t r = 0; r < c.rows; ++r) {
      for (int o = 0; o < c.outputs; ++o) {
        double exact = b[o], magnitude = std::abs(b[o]);
        for (int k = 0; k < c.inputs; ++k) {
          const double term = static_cast<double>(in[r * c.inputs + k]) * w[o * c.inputs + k];
          exact += term;
          magnitude += std::abs(term);
        }
        ASSERT_LE(std::abs(out[r * c.outputs + o] - exact),
                  testing::SumBound(c.inputs + 1, magnitude, 1))
            << c.outputs << " x " << c.inputs << ", row " << r << ", output " << o;
      }
    }
  }
}

// testing::ExpectARowsOutputDoesNotDependOnItsBatch on every path.
TEST_P(PackedLinearTest, ARowsOutputDoesNotDependOnItsBatch) {
  std::mt19937 rng(11);
  for (const Case& c : kCases) {
    testing::ExpectARowsOutputDoesNotDependOnItsBatch<PackedLinear>(c, &rng, Run);
    if (HasFatalFailure()) return;
  }
}

TEST_P(PackedLinearTest, WithoutBiasIsTheProductAlone) {
  testing::ExpectWithoutBiasIsTheProductAlone<PackedLinear>(Run);
}

// The fused paths sum each output in the same order, so they agree bit for
// bit (a model serves the same numbers on an AVX2 and an AVX-512 machine),
// and Apply is the best path.
TEST(PackedLinearPathsTest, Avx2AndAvx512GiveTheSameBits) {
  if (!PackedLinearSupports(PackedLinearPath::kAvx2) ||
      !PackedLinearSupports(PackedLinearPath::kAvx512)) {
    GTEST_SKIP() << "needs a CPU with both AVX2 and AVX-512 (this one runs "
                 << PackedLinearPathName(PackedLinearBestPath()) << ")";
  }
  EXPECT_EQ(PackedLinearBestPath(), PackedLinearPath::kAvx512);
  std::mt19937 rng(13);
  for (const Case& c : kCases) {
    for (const int64_t rows : {c.rows, int64_t{1}, int64_t{64}}) {
      const std::vector<float> w = RandomValues(static_cast<size_t>(c.outputs) * c.inputs, &rng);
      const std::vector<float> b = RandomValues(c.outputs, &rng);
      const std::vector<float> in = RandomValues(static_cast<size_t>(rows) * c.inputs, &rng, 3.f);
      const PackedLinear linear(w.data(), b.data(), c.outputs, c.inputs);
      std::vector<float> avx2(static_cast<size_t>(rows) * c.outputs);
      std::vector<float> avx512(avx2.size()), best(avx2.size());
      linear.ApplyWith(PackedLinearPath::kAvx2, in.data(), rows, c.inputs, avx2.data(), c.outputs);
      linear.ApplyWith(PackedLinearPath::kAvx512, in.data(), rows, c.inputs, avx512.data(),
                       c.outputs);
      linear.Apply(in.data(), rows, c.inputs, best.data(), c.outputs);
      ASSERT_EQ(avx2, avx512) << c.outputs << " x " << c.inputs << ", " << rows << " rows";
      ASSERT_EQ(best, avx512) << c.outputs << " x " << c.inputs << ", " << rows << " rows";
    }
  }
}

}  // namespace
}  // namespace retarget
