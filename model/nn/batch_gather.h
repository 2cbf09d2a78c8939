// Many streams' batch-of-one tensors into one batched tensor and back, with a
// memcpy per row instead of LibTorch ops per stream. The server steps up to 64
// streams at once; torch::cat of their states and fixed terms plus a narrow
// per stream and field to hand each its next state were ~16 % of StepStreams
// at batch 48 (perf, docs/BENCHMARKS.md), and grow with the batch where these
// stay one op per field.
//
// A row is a float32, contiguous CPU tensor of size 1 in dimension `dim` (the
// batch: 0 for (1, W) or (1), 1 for a GRU's (layers, 1, H) hidden state); every
// row of one call has the same shape.
#pragma once

#include <cstdint>
#include <vector>

#include <torch/types.h>

namespace retarget {

// Whether GatherRows takes `rows` (non-empty, each such a row of one shape).
bool GatherableRows(const std::vector<const torch::Tensor*>& rows, int64_t dim);

// The rows stacked along `dim` (torch::cat's numbers), a new contiguous CPU tensor.
torch::Tensor GatherRows(const std::vector<const torch::Tensor*>& rows, int64_t dim);

// Writes row i of `batched` (along `dim`) into *rows[i]'s own storage (no new
// tensor: a stream keeps its buffers). `batched` may live on any device and
// be non-contiguous; it is copied to the CPU once.
void ScatterRows(const torch::Tensor& batched, int64_t dim,
                 const std::vector<torch::Tensor*>& rows);

}  // namespace retarget
