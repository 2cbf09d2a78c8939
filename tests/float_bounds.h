// Tolerances derived from float32 arithmetic, so that a comparison holds on
// any x86-64 CPU whatever order its kernels take (SIMD width, OpenBLAS's and
// oneDNN's paths, thread count): never a number tuned on one machine.
// u = 2^-24 is float32's unit roundoff: one correctly rounded operation is off
// by at most u relative to its exact result.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace retarget::testing {

inline constexpr double kFloat32Roundoff = 0x1p-24;

// Two float32 computations of one sum (or mean) of `n` non-negative terms
// whose exact value is `value`, each adding in any order, each term the result
// of at most `term_ops` rounded operations: recursive summation in any order is
// within (n - 1)u of the exact sum relatively (Higham, "Accuracy and Stability
// of Numerical Algorithms", 2nd ed., 4.2), a term within term_ops u, a mean's
// division adds u; so the two differ by at most 2 (n + term_ops) u |value|.
inline double SumBound(int64_t n, double value, int term_ops = 4) {
  return 2.0 * static_cast<double>(n + term_ops) * kFloat32Roundoff * std::abs(value);
}

// A float32 result of `ops` rounded operations (library functions such as
// atan2 count as one each: they are accurate to about an ulp) on inputs of
// magnitude up to `scale`, against the exact value.
inline double OpsBound(int ops, double scale) {
  return ops * kFloat32Roundoff * std::max(std::abs(scale), 1.0);
}

}  // namespace retarget::testing
