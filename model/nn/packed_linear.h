// out = in W^T + b for a few rows at a time (one frame of the live streams in
// a batch, 1 to 64 rows), float32 on the CPU, with W packed once into the
// order the multiply reads it. LibTorch's addmm hands each call to OpenBLAS's
// sgemm, which copies (packs) the whole weight on every call: for a GRU
// layer's 384 x 286 weight and 20 rows the copy costs about as much as the
// multiply (sgemm_incopy 9 % of the server's CPU at 48 streams beside
// sgemm_kernel's 13 %, docs/BENCHMARKS.md). Weights are fixed while serving,
// so they are packed when a model version is first stepped and reused.
//
// Each output is bias + the in-order sum over the inputs (k = 0, 1, ...) of
// in[k] W[o][k], whatever the number of rows: a stream's numbers do not depend
// on the streams it is batched with, nor on how many there are. (The AVX2
// and AVX-512 paths fuse each multiply-add in that order, so they give the
// same bits; the portable path for CPUs without AVX2 and FMA rounds each
// product: within float32's roundoff of them.)
// No LibTorch here: it is plain arrays.
#pragma once

#include <cstdint>
#include <vector>

namespace retarget {

// The kernels Apply can run; it runs the fastest this CPU has.
enum class PackedLinearPath { kPortable, kAvx2, kAvx512 };
bool PackedLinearSupports(PackedLinearPath path);
PackedLinearPath PackedLinearBestPath();
const char* PackedLinearPathName(PackedLinearPath path);

class PackedLinear {
 public:
  // One path's kernel for each block of rows (defined in the .cc).
  struct Kernels;

  PackedLinear() = default;
  // `weight` (outputs x inputs, row-major: torch's Linear and GRU weights) and
  // `bias` (outputs; nullptr for none) are copied.
  PackedLinear(const float* weight, const float* bias, int outputs, int inputs);

  int inputs() const { return inputs_; }
  int outputs() const { return outputs_; }

  // For r in [0, rows): out[r * out_stride + o] = bias[o] + sum_k in[r * in_stride + k] W[o][k],
  // o in [0, outputs), k in [0, inputs). `in` and `out` must not overlap.
  void Apply(const float* in, int64_t rows, int64_t in_stride, float* out,
             int64_t out_stride) const;
  // Apply through `path` (the tests check every path this CPU has; a path it
  // lacks aborts, PackedLinearSupports says which it has).
  void ApplyWith(PackedLinearPath path, const float* in, int64_t rows, int64_t in_stride,
                 float* out, int64_t out_stride) const;

 private:
  int inputs_ = 0, outputs_ = 0;
  // Panel p holds outputs [16p, 16p + 16): W[16p + j][k] at p * inputs * 16 + k * 16 + j,
  // zero past the last output.
  std::vector<float> panels_;
  std::vector<float> bias_;  // padded with zeros to a whole panel

  void ApplyKernels(const Kernels& kernels, const float* in, int64_t rows, int64_t in_stride,
                    float* out, int64_t out_stride) const;
};

}  // namespace retarget
