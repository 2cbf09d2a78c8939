#include "model/nn/batch_gather.h"

#include <cstring>
#include <string>

#include <torch/torch.h>

namespace retarget {
namespace {

// Elements before and after `dim` of one row.
struct RowBlocks {
  int64_t outer = 1;  // blocks per row (the dims before `dim`)
  int64_t inner = 1;  // floats per block (the dims after `dim`)
};

// Why `row` cannot stand beside `first` in a gather along `dim`, or "" when it can.
std::string RowProblem(const torch::Tensor& row, const torch::Tensor& first, int64_t dim) {
  if (!row.defined() || !row.device().is_cpu() || row.scalar_type() != torch::kFloat32 ||
      !row.is_contiguous()) {
    return "rows must be contiguous float32 CPU tensors";
  }
  if (row.sizes() != first.sizes()) {
    return c10::str("row of shape ", row.sizes(), " beside one of ", first.sizes());
  }
  if (dim < 0 || dim >= row.dim() || row.size(dim) != 1) {
    return c10::str("rows need size 1 in dimension ", dim, ", got ", row.sizes());
  }
  return "";
}

RowBlocks CheckRow(const torch::Tensor& row, const torch::Tensor& first, int64_t dim,
                   const char* caller) {
  const std::string problem = RowProblem(row, first, dim);
  TORCH_CHECK(problem.empty(), caller, ": ", problem);
  RowBlocks blocks;
  for (int64_t d = 0; d < dim; ++d) blocks.outer *= row.size(d);
  for (int64_t d = dim + 1; d < row.dim(); ++d) blocks.inner *= row.size(d);
  return blocks;
}

}  // namespace

bool GatherableRows(const std::vector<const torch::Tensor*>& rows, int64_t dim) {
  if (rows.empty()) return false;
  for (const torch::Tensor* row : rows) {
    if (!RowProblem(*row, *rows.front(), dim).empty()) return false;
  }
  return true;
}

torch::Tensor GatherRows(const std::vector<const torch::Tensor*>& rows, int64_t dim) {
  TORCH_CHECK(!rows.empty(), "GatherRows: no rows");
  const torch::Tensor& first = *rows.front();
  const RowBlocks blocks = CheckRow(first, first, dim, "GatherRows");
  const int64_t batch = static_cast<int64_t>(rows.size());
  std::vector<int64_t> shape = first.sizes().vec();
  shape[dim] = batch;
  torch::Tensor out = torch::empty(shape, first.options());
  float* dst = out.data_ptr<float>();
  for (int64_t i = 0; i < batch; ++i) {
    CheckRow(*rows[i], first, dim, "GatherRows");
    const float* src = rows[i]->data_ptr<float>();
    for (int64_t o = 0; o < blocks.outer; ++o) {
      std::memcpy(dst + (o * batch + i) * blocks.inner, src + o * blocks.inner,
                  sizeof(float) * blocks.inner);
    }
  }
  return out;
}

void ScatterRows(const torch::Tensor& batched, int64_t dim,
                 const std::vector<torch::Tensor*>& rows) {
  TORCH_CHECK(!rows.empty(), "ScatterRows: no rows");
  const int64_t batch = static_cast<int64_t>(rows.size());
  TORCH_CHECK(batched.defined() && dim >= 0 && dim < batched.dim() && batched.size(dim) == batch,
              "ScatterRows: ", batch, " rows, but the batch has ",
              batched.defined() && dim >= 0 && dim < batched.dim() ? batched.size(dim) : 0,
              " in dimension ", dim);
  const torch::Tensor host = batched.to(torch::kCPU, torch::kFloat32).contiguous();
  const torch::Tensor& first = *rows.front();
  const RowBlocks blocks = CheckRow(first, first, dim, "ScatterRows");
  std::vector<int64_t> row_shape = host.sizes().vec();
  row_shape[dim] = 1;
  TORCH_CHECK(first.sizes() == torch::IntArrayRef(row_shape), "ScatterRows: rows of shape ",
              first.sizes(), " for a batch of ", host.sizes());
  const float* src = host.data_ptr<float>();
  for (int64_t i = 0; i < batch; ++i) {
    CheckRow(*rows[i], first, dim, "ScatterRows");
    float* dst = rows[i]->data_ptr<float>();
    for (int64_t o = 0; o < blocks.outer; ++o) {
      std::memcpy(dst + o * blocks.inner, src + (o * batch + i) * blocks.inner,
                  sizeof(float) * blocks.inner);
    }
  }
}

}  // namespace retarget
