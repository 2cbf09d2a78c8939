#include "model/nn/batch_gather.h"

#include <functional>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

namespace retarget {
namespace {

using ::testing::HasSubstr;

// Distinct values in every element, so a row or block in the wrong place shows.
std::vector<torch::Tensor> Rows(int count, std::vector<int64_t> shape) {
  std::vector<torch::Tensor> rows;
  for (int i = 0; i < count; ++i) rows.push_back(torch::randn(shape) + 100.0 * i);
  return rows;
}

std::vector<const torch::Tensor*> Pointers(const std::vector<torch::Tensor>& rows) {
  std::vector<const torch::Tensor*> pointers;
  for (const torch::Tensor& row : rows) pointers.push_back(&row);
  return pointers;
}

TEST(BatchGatherTest, GathersAsTorchCatAlongTheBatchDimension) {
  // (1, W) conditioning rows, (1) scalars per stream, (layers, 1, H) GRU states.
  for (const auto& [shape, dim] : std::vector<std::pair<std::vector<int64_t>, int64_t>>{
           {{1, 66}, 0}, {{1}, 0}, {{1, 2}, 0}, {{2, 1, 128}, 1}, {{3, 1, 5}, 1}}) {
    for (int count : {1, 2, 48}) {
      const std::vector<torch::Tensor> rows = Rows(count, shape);
      const torch::Tensor gathered = GatherRows(Pointers(rows), dim);
      const torch::Tensor expected = torch::cat(rows, dim);
      ASSERT_EQ(gathered.sizes(), expected.sizes());
      EXPECT_TRUE(gathered.is_contiguous());
      EXPECT_TRUE(torch::equal(gathered, expected))
          << "shape " << torch::IntArrayRef(shape) << " dim " << dim << " rows " << count;
    }
  }
}

TEST(BatchGatherTest, ScatterWritesEachRowIntoItsOwnStorage) {
  for (const auto& [shape, dim] :
       std::vector<std::pair<std::vector<int64_t>, int64_t>>{{{1, 70}, 0}, {{2, 1, 128}, 1}}) {
    std::vector<torch::Tensor> rows = Rows(5, shape);
    std::vector<const float*> storage;
    std::vector<torch::Tensor*> targets;
    for (torch::Tensor& row : rows) {
      storage.push_back(row.data_ptr<float>());
      targets.push_back(&row);
    }
    // A non-contiguous batch (a transpose made contiguous the other way).
    const torch::Tensor batched = torch::randn(shape.size() == 2 ? std::vector<int64_t>{70, 5}
                                                                 : std::vector<int64_t>{128, 5, 2})
                                      .permute(shape.size() == 2 ? std::vector<int64_t>{1, 0}
                                                                 : std::vector<int64_t>{2, 1, 0});
    ASSERT_FALSE(batched.is_contiguous());
    ScatterRows(batched, dim, targets);
    for (int i = 0; i < 5; ++i) {
      EXPECT_EQ(rows[i].data_ptr<float>(), storage[i]) << "row " << i << " got new storage";
      EXPECT_TRUE(torch::equal(rows[i], batched.narrow(dim, i, 1))) << "row " << i;
    }
    // Gathering the rows back gives the batch.
    std::vector<const torch::Tensor*> sources(targets.begin(), targets.end());
    EXPECT_TRUE(torch::equal(GatherRows(sources, dim), batched));
  }
}

// The message of the c10::Error `call` throws, or "no error".
std::string ErrorOf(const std::function<void()>& call) {
  try {
    call();
  } catch (const c10::Error& e) {
    return e.what_without_backtrace();
  }
  return "no error";
}

TEST(BatchGatherTest, RefusesRowsThatAreNotOneStreamsContiguousFloatRows) {
  const torch::Tensor row = torch::zeros({1, 4});
  const torch::Tensor wide = torch::zeros({1, 5});
  const torch::Tensor doubles = torch::zeros({1, 4}, torch::kFloat64);
  const torch::Tensor two = torch::zeros({2, 4});
  EXPECT_THAT(ErrorOf([&] { GatherRows({&row, &wide}, 0); }), HasSubstr("row of shape [1, 5]"));
  EXPECT_THAT(ErrorOf([&] {
                GatherRows({&row, &doubles}, 0);
              }),
              HasSubstr("contiguous float32 CPU"));
  EXPECT_THAT(ErrorOf([&] { GatherRows({&two}, 0); }), HasSubstr("size 1 in dimension 0"));
  EXPECT_THAT(ErrorOf([&] { GatherRows({}, 0); }), HasSubstr("no rows"));
  // GatherableRows says beforehand what GatherRows takes.
  EXPECT_TRUE(GatherableRows({&row, &row}, 0));
  EXPECT_FALSE(GatherableRows({&row, &wide}, 0));
  EXPECT_FALSE(GatherableRows({&row, &doubles}, 0));
  EXPECT_FALSE(GatherableRows({&two}, 0));
  EXPECT_FALSE(GatherableRows({&row}, 2));
  EXPECT_FALSE(GatherableRows({}, 0));
  torch::Tensor target = torch::zeros({1, 4});
  EXPECT_THAT(ErrorOf([&] {
                ScatterRows(torch::zeros({3, 4}), 0, {&target});
              }),
              HasSubstr("1 rows, but the batch has 3 in dimension 0"));
  EXPECT_THAT(ErrorOf([&] {
                ScatterRows(torch::zeros({1, 6}), 0, {&target});
              }),
              HasSubstr("rows of shape [1, 4] for a batch of [1, 6]"));
}

}  // namespace
}  // namespace retarget
