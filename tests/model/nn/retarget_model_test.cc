#include "model/nn/retarget_model.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include <iostream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include "model/nn/checkpoint_io.h"
#include "model/nn/packed_linear_bf16.h"
#include "tests/model/nn/stream_test_util.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;

class RetargetModelTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::set_num_threads(1);
    models_dir_ = testing::MakeTempDir();
    absl::StatusOr<std::string> dir = testing::SaveTinyModel(models_dir_, "tiny");
    ASSERT_TRUE(dir.ok()) << dir.status();
    version_dir_ = *dir;
  }
  void TearDown() override { fs::remove_all(models_dir_); }

  std::string models_dir_;
  std::string version_dir_;
};

TEST_F(RetargetModelTest, LoadsNewestVersionOrAnExplicitOne) {
  absl::StatusOr<std::shared_ptr<const RetargetModel>> newest =
      RetargetModel::Load(models_dir_ + "/tiny", torch::kCPU);
  ASSERT_TRUE(newest.ok()) << newest.status();
  EXPECT_EQ((*newest)->dir(), version_dir_);
  EXPECT_EQ((*newest)->manifest().version, 1);
  EXPECT_EQ((*newest)->manifest().variant, "nkn");
  EXPECT_EQ((*newest)->config().hidden_size, 16);
  EXPECT_TRUE((*newest)->device().is_cpu());

  absl::StatusOr<std::shared_ptr<const RetargetModel>> explicit_version =
      RetargetModel::Load(version_dir_, torch::kCPU);
  ASSERT_TRUE(explicit_version.ok()) << explicit_version.status();
  EXPECT_EQ((*explicit_version)->dir(), version_dir_);
}

TEST_F(RetargetModelTest, StepOfBatchOneIsDeterministic) {
  auto model = RetargetModel::Load(version_dir_, torch::kCPU);
  ASSERT_TRUE(model.ok()) << model.status();
  const torch::Tensor x = torch::randn({1, 70});
  const torch::Tensor s = torch::randn({1, 66}) * 10 + 20;
  const StepResult a = (*model)->Step(x, s, (*model)->InitialState(1));
  const StepResult b = (*model)->Step(x, s, (*model)->InitialState(1));
  EXPECT_TRUE(torch::equal(a.rotations, b.rotations));
  EXPECT_FALSE(a.rotations.requires_grad());
  EXPECT_EQ(a.rotations.sizes(), (std::vector<int64_t>{1, 22, 4}));
}

// Steps `a` and `b` from zero state on the same random skeletons and frames
// (`batch` streams, `steps` frames): the largest difference of their
// rotations. `check`, when given, sees each of b's results.
double MaxRotationDifference(const RetargetModel& a, const RetargetModel& b, int64_t batch,
                             int steps,
                             const std::function<void(const StepResult&)>& check = nullptr) {
  const torch::Tensor s = torch::randn({batch, 66}) * 10 + 20;
  RecurrentState state_a = a.InitialState(batch), state_b = b.InitialState(batch);
  double worst = 0.0;
  for (int t = 0; t < steps; ++t) {
    const torch::Tensor x = torch::randn({batch, 70});
    const StepResult ra = a.Step(x, s, state_a);
    const StepResult rb = b.Step(x, s, state_b);
    if (check) check(rb);
    worst = std::max(worst, (ra.rotations - rb.rotations).abs().max().item<double>());
    state_a = ra.state;
    state_b = rb.state;
  }
  return worst;
}

// bf16 GRUs do run in bf16 (the outputs differ from float32) while outputs and
// state stay float32. How close they stay on a trained model:
// StreamTest.Bf16DefaultModelStaysWithinRoundingOfFloat32.
TEST_F(RetargetModelTest, Bf16GrusKeepFloat32OutputsAndState) {
  auto fp32 = RetargetModel::Load(version_dir_, torch::kCPU);
  // Every batch in bf16 (not where this CPU measures it pays).
  auto bf16 = RetargetModel::Load(version_dir_, torch::kCPU, Precision::kBFloat16, 1);
  ASSERT_TRUE(fp32.ok()) << fp32.status();
  ASSERT_TRUE(bf16.ok()) << bf16.status();
  EXPECT_EQ((*fp32)->precision(), Precision::kFloat32);
  EXPECT_EQ((*bf16)->precision(), Precision::kBFloat16);
  torch::manual_seed(5);
  const double worst_rotation =
      MaxRotationDifference(**fp32, **bf16, /*batch=*/3, /*steps=*/30, [](const StepResult& rb) {
        EXPECT_EQ(rb.rotations.scalar_type(), torch::kFloat32);
        EXPECT_EQ(rb.state.encoder_hidden.scalar_type(), torch::kFloat32);
      });
  EXPECT_GT(worst_rotation, 0.0);
  EXPECT_EQ(ParsePrecision("bf16").value(), Precision::kBFloat16);
  EXPECT_THAT(std::string(ParsePrecision("fp16").status().message()), ::testing::HasSubstr("'fp16'"));
}

// Below its bf16 batch a bf16 model steps float32's packed path: bit for bit
// the float32 model's numbers; from it on, bf16's (different, close). The
// measured choice is every batch or none.
TEST_F(RetargetModelTest, Bf16StepsOnlyFromItsBatchOnAndFloat32BelowIt) {
  auto fp32 = RetargetModel::Load(version_dir_, torch::kCPU);
  auto mixed = RetargetModel::Load(version_dir_, torch::kCPU, Precision::kBFloat16, 4);
  ASSERT_TRUE(fp32.ok() && mixed.ok());
  EXPECT_EQ((*fp32)->bf16_from_batch(), NknNetwork::kBf16Never);
  EXPECT_EQ((*mixed)->bf16_from_batch(), 4);
  // bf16 through the packed kernel exactly where the CPU has AVX512-BF16 (the
  // batch given, nothing measured against LibTorch's GRU).
  EXPECT_FALSE((*fp32)->bf16_through_kernel());
  EXPECT_EQ((*mixed)->bf16_through_kernel(), PackedLinearBf16::Supported());
  torch::manual_seed(9);
  for (const int64_t batch : {1, 3, 4, 8}) {
    const double worst = MaxRotationDifference(**fp32, **mixed, batch, /*steps=*/10);
    if (batch < 4) {
      EXPECT_EQ(worst, 0.0) << "batch " << batch;
    } else {
      // How close bf16 stays: StreamTest.Bf16DefaultModelStaysWithinRoundingOfFloat32.
      EXPECT_GT(worst, 0.0) << "batch " << batch;
    }
  }
  auto measured = RetargetModel::Load(version_dir_, torch::kCPU, Precision::kBFloat16);
  ASSERT_TRUE(measured.ok());
  const int64_t from = (*measured)->bf16_from_batch();
  EXPECT_TRUE(from == NknNetwork::kBf16Never || from == 1) << from;
  std::cout << "[ bf16 measured to pay for this tiny model on this CPU: "
            << (from == 1 ? "yes" : "no") << " ]\n";
}

TEST_F(RetargetModelTest, MissingCheckpointGivesTheLoadersError) {
  const std::string missing = models_dir_ + "/nope";
  absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
      RetargetModel::Load(missing, torch::kCPU);
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), absl::StatusCode::kNotFound) << model.status();
  EXPECT_EQ(model.status(), LoadNetworkCheckpoint(missing).status());
}

TEST_F(RetargetModelTest, CorruptWeightsGiveTheLoadersError) {
  const std::string weights = version_dir_ + "/weights.pt";
  ASSERT_TRUE(fs::is_regular_file(weights));
  {
    std::fstream file(weights, std::ios::in | std::ios::out | std::ios::binary);
    file.seekp(100);
    file.put('\x5a');
    file.put('\xa5');
  }
  absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
      RetargetModel::Load(version_dir_, torch::kCPU);
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), absl::StatusCode::kDataLoss) << model.status();
  EXPECT_EQ(model.status(), LoadNetworkCheckpoint(version_dir_).status());
}

TEST_F(RetargetModelTest, MalformedManifestGivesTheLoadersError) {
  {
    std::ofstream file(version_dir_ + "/manifest.json", std::ios::trunc);
    file << "{ not json";
  }
  absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
      RetargetModel::Load(version_dir_, torch::kCPU);
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), absl::StatusCode::kInvalidArgument) << model.status();
  EXPECT_EQ(model.status(), LoadNetworkCheckpoint(version_dir_).status());
}

TEST_F(RetargetModelTest, NetworkConfigThatDoesNotFitTheWeightsIsFailedPrecondition) {
  const std::string manifest_path = version_dir_ + "/manifest.json";
  nlohmann::json manifest;
  {
    std::ifstream in(manifest_path);
    in >> manifest;
  }
  manifest["network_config"]["hidden_size"] = 32;
  {
    std::ofstream out(manifest_path, std::ios::trunc);
    out << manifest.dump(2);
  }
  absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
      RetargetModel::Load(version_dir_, torch::kCPU);
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), absl::StatusCode::kFailedPrecondition) << model.status();
}

}  // namespace
}  // namespace retarget
