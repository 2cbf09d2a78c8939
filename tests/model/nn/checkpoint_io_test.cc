#include "model/nn/checkpoint_io.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include "model/checkpoint/sha256.h"
#include "model/nn/network_config.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

class CheckpointIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::set_num_threads(1);
    torch::manual_seed(7);
    models_dir_ = (fs::path(::testing::TempDir()) /
                   ("ckpt_io_" +
                    std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) +
                    "_" + std::to_string(::getpid())))
                      .string();
    fs::remove_all(models_dir_);
    fs::create_directories(models_dir_);
    for (size_t i = 0; i < normalization_.pose_mean.size(); ++i) {
      normalization_.pose_mean[i] = 0.1 * static_cast<double>(i);
      normalization_.pose_std[i] = 1.0 + 0.05 * static_cast<double>(i);
    }
    normalization_.velocity_mean = {0.1, -0.2, 0.3, 0.01};
    normalization_.velocity_std = {1.5, 0.5, 2.0, 0.25};
    config_.hidden_size = 16;
    config_.layers = 2;
  }
  void TearDown() override { fs::remove_all(models_dir_); }

  std::shared_ptr<NknNetwork> MakeTrainedLookingNetwork() {
    auto net = std::make_shared<NknNetwork>(config_, normalization_);
    // Heads start near zero; perturb everything so a wrong load shows.
    torch::NoGradGuard guard;
    for (auto& p : net->parameters()) p.add_(torch::randn_like(p) * 0.3);
    net->eval();
    return net;
  }

  static Manifest BaseManifest() {
    Manifest m;
    m.training_step = 5000;
    m.data = {{"characters", {"a", "b"}}, {"fps", 30}};
    m.validation_scores = {{"mse", 0.25}};
    return m;
  }

  std::string models_dir_;
  NetworkConfig config_;
  Normalization normalization_;
};

TEST_F(CheckpointIoTest, LoadedNetworkGivesIdenticalOutputs) {
  auto net = MakeTrainedLookingNetwork();
  absl::StatusOr<std::string> dir =
      SaveNetworkCheckpoint(models_dir_, "nkn", std::nullopt, *net, BaseManifest());
  ASSERT_TRUE(dir.ok()) << dir.status();
  EXPECT_EQ(*dir, models_dir_ + "/nkn/1");

  absl::StatusOr<LoadedNetwork> loaded = LoadNetworkCheckpoint(models_dir_ + "/nkn");
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->checkpoint.manifest.variant, "nkn");
  EXPECT_EQ(loaded->checkpoint.manifest.network_config, NetworkConfigToJson(config_));
  EXPECT_EQ(loaded->checkpoint.manifest.training_step, 5000);
  EXPECT_EQ(loaded->network->config().hidden_size, 16);
  EXPECT_FALSE(loaded->network->is_training());

  const torch::Tensor x = torch::randn({2, 7, kFrameFeatureSize}) * 2;
  const torch::Tensor s = torch::randn({2, kPoseFeatureSize}) + 1;
  torch::NoGradGuard guard;
  const NknOutput a = net->Forward(x, s, s);
  const NknOutput b = loaded->network->Forward(x, s, s);
  EXPECT_TRUE(torch::equal(a.positions, b.positions));
  EXPECT_TRUE(torch::equal(a.velocity, b.velocity));
  EXPECT_TRUE(torch::equal(a.rotations, b.rotations));
  EXPECT_TRUE(torch::equal(a.height, b.height));
  // A fresh network differs (the load really replaced the weights).
  auto fresh = std::make_shared<NknNetwork>(config_, normalization_);
  fresh->eval();
  EXPECT_FALSE(torch::equal(fresh->Forward(x, s, s).positions, a.positions));
  // The statistics came along.
  const Normalization n = loaded->network->normalization();
  EXPECT_NEAR(n.velocity_std[3], 0.25, 1e-7);
}

TEST_F(CheckpointIoTest, CorruptWeightsAreDataLoss) {
  auto net = MakeTrainedLookingNetwork();
  absl::StatusOr<std::string> dir =
      SaveNetworkCheckpoint(models_dir_, "nkn", 1, *net, BaseManifest());
  ASSERT_TRUE(dir.ok()) << dir.status();
  {
    std::fstream f(*dir + "/weights.pt", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(100);
    f.put('\x5a');
  }
  EXPECT_EQ(LoadNetworkCheckpoint(*dir).status().code(), absl::StatusCode::kDataLoss);
  fs::resize_file(*dir + "/weights.pt", 10);
  EXPECT_EQ(LoadNetworkCheckpoint(*dir).status().code(), absl::StatusCode::kDataLoss);
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST_F(CheckpointIoTest, IncompatibleManifestsAreRefused) {
  auto net = MakeTrainedLookingNetwork();
  absl::StatusOr<std::string> dir =
      SaveNetworkCheckpoint(models_dir_, "nkn", 1, *net, BaseManifest());
  ASSERT_TRUE(dir.ok()) << dir.status();
  const std::string manifest_path = *dir + "/manifest.json";
  const nlohmann::json original = nlohmann::json::parse(ReadText(manifest_path));
  auto rewrite = [&](const nlohmann::json& j) { std::ofstream(manifest_path) << j.dump(); };

  nlohmann::json j = original;
  j["variant"] = "other";
  rewrite(j);
  absl::Status status = LoadNetworkCheckpoint(*dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(status.message(), HasSubstr("variant"));

  // A manifest that says "residual" over an "nkn" network_config.
  j = original;
  j["variant"] = "residual";
  rewrite(j);
  status = LoadNetworkCheckpoint(*dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition) << status;
  EXPECT_THAT(status.message(), HasSubstr("network_config.variant 'nkn'"));

  j = original;
  j["network_config"]["hidden_size"] = 32;  // weights are 16 wide
  rewrite(j);
  status = LoadNetworkCheckpoint(*dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition) << status;

  j = original;
  j["network_config"]["layers"] = 3;  // a tensor the weights lack
  rewrite(j);
  status = LoadNetworkCheckpoint(*dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition) << status;

  j = original;
  j["network_config"]["hidden_size"] = "wide";
  rewrite(j);
  status = LoadNetworkCheckpoint(*dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("network_config"));

  j = original;
  j["normalization"]["velocity_std"][0] = 9.0;
  rewrite(j);
  status = LoadNetworkCheckpoint(*dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kDataLoss) << status;

  // Not a torch archive, but with a matching checksum.
  j = original;
  const std::string junk = "not a zip archive";
  std::ofstream(*dir + "/weights.pt", std::ios::binary) << junk;
  j["weights_sha256"] = Sha256Hex(junk);
  j["weights_size_bytes"] = junk.size();
  rewrite(j);
  status = LoadNetworkCheckpoint(*dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition) << status;
}

}  // namespace
}  // namespace retarget
