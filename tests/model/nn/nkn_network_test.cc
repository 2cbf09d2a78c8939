#include "model/nn/nkn_network.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
#include <sstream>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include "model/core/features.h"
#include "model/core/joint_map.h"
#include "model/core/procedural.h"
#include "model/nn/device.h"
#include "model/nn/fk_layer.h"
#include "model/nn/network_config.h"
#include "tests/float_bounds.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;

constexpr int kJ = kCanonicalJointCount;

double MaxAbsDiff(const torch::Tensor& a, const torch::Tensor& b) {
  return (a - b).abs().max().item<double>();
}

// Tolerances (everything here is float32; u = 2^-24 = 6.0e-8, tests/float_bounds.h):
// - Exact by construction: the FK layer copies the root's (0, height, 0); a
//   trust region that contains both bodies changes nothing. EXPECT_EQ.
// - Two runs of the recurrence whose GEMMs may sum in other orders (another
//   batch size, the whole sequence at once; the CPU's BLAS picks blocking and
//   vector width): RecurrenceBound, relative to each output's magnitude.
//   Where both runs have the same shapes they agree to the bit here; the bound
//   is what another kernel may do.
// - Unit quaternions and copy's rotations kept: a dozen roundings of values
//   of size 1 (UnitBound).
// - Copy's root rule, which the test evaluates again (CopyRootOf): the same
//   formula on the same tensors is equal to the bit, a rearranged one (the
//   height over the hips instead of the grounds) differs by a few roundings
//   of its terms (CopyHeightError); factors read back as a quotient by a few
//   roundings of the factor.
// - Freshly initialised heads (not rounding): bounded by their weights, since
//   the GRU's output h is within (-1, 1): |W h|_i <= |W_i|_1.
// - Lower bounds (EXPECT_GT ... 1e-3, 1e-2) say that a term does move the
//   output; each is 100 times or more the rounding bound of its quantity.

// The float32 difference allowed between two runs of the network over `steps`
// frames that differ only in the order their GEMMs sum (relative to each
// output's magnitude, Scaled). One dot product of K terms of similar size
// rounds to about sqrt(K) u of its magnitude (Higham and Mary's probabilistic
// bound; K is the decoder's input, the longest); 2u per sqrt(K) leaves a
// factor 2 for two runs. Each step adds such a difference to the GRU states
// and the recurrence carries it on without growth (checked on the fixture's
// weights: a perturbation of the states shrinks by about 0.6 per step in the
// encoder and by 0.3 to 3 % per step in the decoder), so over `steps` frames
// they add up, here linearly, where independent errors would add as
// sqrt(steps). The heads pass a state difference on to the outputs damped (by
// 0.04 or less here), and the FK layer adds 4 roundings per joint of its
// depth-7 chains. Not for chaotic weights (ResidualNetworkTest's noise 0.1).
double RecurrenceBound(int64_t steps, const NetworkConfig& config) {
  const double k =
      kFrameFeatureSize + config.hidden_size + kPoseFeatureSize * (config.residual() ? 2 : 1);
  return (steps * std::sqrt(k) * 2 + 7 * 4 * 2) * testing::kFloat32Roundoff;
}

// |got - want| relative to want's magnitude (at least 1: rotations, states).
double Scaled(const torch::Tensor& got, const torch::Tensor& want) {
  return MaxAbsDiff(got, want) / std::max(1.0, want.abs().max().item<double>());
}

// A unit quaternion q / |q| and its norm or its dot product with another unit
// quaternion, in float32: the norm of 4 squares is off by 3u, the division by
// u, the test's own norm or dot product by 4u more, and q itself (normalised by
// RandomRotations) by 4u: 12 roundings of 1 at most, doubled.
constexpr double UnitBound() { return 24 * testing::kFloat32Roundoff; }

// ---------------------------------------------------------------- NetworkConfig

TEST(NetworkConfigTest, DefaultsArePaperSizeAndValid) {
  NetworkConfig config;
  EXPECT_EQ(config.hidden_size, 512);
  EXPECT_EQ(config.layers, 2);
  EXPECT_DOUBLE_EQ(config.dropout, 0.1);
  EXPECT_TRUE(config.Validate().ok());
}

TEST(NetworkConfigTest, ValidateNamesTheField) {
  NetworkConfig c;
  c.hidden_size = 0;
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("hidden_size"));
  c = NetworkConfig();
  c.layers = 0;
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("layers"));
  c = NetworkConfig();
  c.dropout = 1.0;
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("dropout"));
  c = NetworkConfig();
  c.head_init_std = -1;
  EXPECT_EQ(c.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("head_init_std"));
}

TEST(NetworkConfigTest, JsonRoundTrip) {
  NetworkConfig c;
  c.hidden_size = 256;
  c.layers = 3;
  c.dropout = 0.25;
  c.head_init_std = 0.01;
  const nlohmann::json j = NetworkConfigToJson(c);
  EXPECT_EQ(j["hidden_size"], 256);
  const auto back = NetworkConfigFromJson(nlohmann::json::parse(j.dump()));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->hidden_size, 256);
  EXPECT_EQ(back->layers, 3);
  EXPECT_DOUBLE_EQ(back->dropout, 0.25);
  EXPECT_DOUBLE_EQ(back->head_init_std, 0.01);
  // Absent fields keep their defaults.
  const auto partial = NetworkConfigFromJson(nlohmann::json::parse(R"({"layers": 1})"));
  ASSERT_TRUE(partial.ok());
  EXPECT_EQ(partial->hidden_size, 512);
  EXPECT_EQ(partial->layers, 1);
}

TEST(NetworkConfigTest, JsonErrorsNameTheField) {
  auto error = [](const char* text) {
    return std::string(NetworkConfigFromJson(nlohmann::json::parse(text)).status().message());
  };
  EXPECT_THAT(error(R"({"hidden_size": "big"})"), HasSubstr("hidden_size"));
  EXPECT_THAT(error(R"({"layers": 1.5})"), HasSubstr("layers"));
  EXPECT_THAT(error(R"({"dropout": null})"), HasSubstr("dropout"));
  EXPECT_THAT(error(R"({"dropout": 2})"), HasSubstr("dropout"));
  EXPECT_THAT(error(R"({"hiden_size": 5})"), HasSubstr("hiden_size"));
  EXPECT_THAT(error(R"({"hidden_size": 99999999999})"), HasSubstr("hidden_size"));
  EXPECT_FALSE(NetworkConfigFromJson(nlohmann::json::array()).ok());
}

// ---------------------------------------------------------------- Device

TEST(DeviceTest, ParsesCpuAndAuto) {
  auto cpu = ParseDevice("cpu");
  ASSERT_TRUE(cpu.ok());
  EXPECT_TRUE(cpu->is_cpu());
  auto autodevice = ParseDevice("auto");
  ASSERT_TRUE(autodevice.ok());
  EXPECT_EQ(autodevice->is_cuda(), torch::cuda::is_available());
}

// Every spelling ParseDeviceSpec refuses (device_spec_test.cc) is refused here too.
TEST(DeviceTest, RejectsUnknownSpellings) {
  for (const char* spec : {"gpu", "cuda:-1"}) {
    auto d = ParseDevice(spec);
    EXPECT_EQ(d.status().code(), absl::StatusCode::kInvalidArgument) << spec;
    EXPECT_THAT(std::string(d.status().message()), HasSubstr(spec));
  }
}

TEST(DeviceTest, CudaNeedsCudaAndAValidIndex) {
  auto out_of_range = ParseDevice("cuda:99");
  EXPECT_EQ(out_of_range.status().code(), absl::StatusCode::kFailedPrecondition);
  if (!torch::cuda::is_available()) {
    auto cuda = ParseDevice("cuda");
    EXPECT_EQ(cuda.status().code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_THAT(std::string(cuda.status().message()), HasSubstr("CUDA is not available"));
    EXPECT_EQ(ParseDevice("cuda:0").status().code(), absl::StatusCode::kFailedPrecondition);
  } else {
    auto cuda = ParseDevice("cuda:0");
    ASSERT_TRUE(cuda.ok());
    EXPECT_TRUE(cuda->is_cuda());
    EXPECT_EQ(cuda->index(), 0);
  }
}

// ---------------------------------------------------------------- NknNetwork

class NknNetworkTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::set_num_threads(1);
    torch::manual_seed(1);
    // Non-trivial statistics so that normalisation matters.
    const torch::Tensor pm = torch::randn({kPoseFeatureSize}, torch::kFloat64) * 20;
    const torch::Tensor ps = torch::rand({kPoseFeatureSize}, torch::kFloat64) * 10 + 0.5;
    const torch::Tensor vm = torch::randn({kVelocityFeatureSize}, torch::kFloat64) * 0.1;
    const torch::Tensor vs = torch::rand({kVelocityFeatureSize}, torch::kFloat64) + 0.2;
    auto vec = [](const torch::Tensor& t) {
      return std::vector<double>(t.data_ptr<double>(), t.data_ptr<double>() + t.numel());
    };
    normalization_.pose_mean = vec(pm);
    normalization_.pose_std = vec(ps);
    normalization_.velocity_mean = vec(vm);
    normalization_.velocity_std = vec(vs);
    config_.hidden_size = 48;
    config_.layers = 2;
    config_.dropout = 0.1;
  }

  std::shared_ptr<NknNetwork> MakeNetwork() {
    auto net = std::make_shared<NknNetwork>(config_, normalization_);
    net->eval();
    return net;
  }

  // Raw-looking inputs drawn around the statistics.
  torch::Tensor RandomFrames(int64_t batch, int64_t frames) {
    const torch::Tensor mean = torch::cat({torch::tensor(normalization_.pose_mean),
                                           torch::tensor(normalization_.velocity_mean)})
                                   .to(torch::kFloat32);
    const torch::Tensor std = torch::cat({torch::tensor(normalization_.pose_std),
                                          torch::tensor(normalization_.velocity_std)})
                                  .to(torch::kFloat32);
    return mean + std * torch::randn({batch, frames, kFrameFeatureSize});
  }
  torch::Tensor RandomSkeletons(int64_t batch) {
    return torch::tensor(normalization_.pose_mean).to(torch::kFloat32) +
           torch::tensor(normalization_.pose_std).to(torch::kFloat32) *
               torch::randn({batch, kPoseFeatureSize});
  }

  NetworkConfig config_;
  Normalization normalization_;
};

TEST_F(NknNetworkTest, ForwardShapesUnitQuaternionsAndFkConsistency) {
  auto net = MakeNetwork();
  torch::NoGradGuard no_grad;
  const torch::Tensor x = RandomFrames(2, 5);
  const torch::Tensor s = RandomSkeletons(2);
  const NknOutput out = net->Forward(x, s, s);
  EXPECT_EQ(out.positions.sizes(), (std::vector<int64_t>{2, 5, kJ, 3}));
  EXPECT_EQ(out.velocity.sizes(), (std::vector<int64_t>{2, 5, 4}));
  EXPECT_EQ(out.rotations.sizes(), (std::vector<int64_t>{2, 5, kJ, 4}));
  EXPECT_EQ(out.height.sizes(), (std::vector<int64_t>{2, 5}));
  EXPECT_LT(MaxAbsDiff(out.rotations.norm(2, -1), torch::ones({2, 5, kJ})), UnitBound());
  // Root at (0, height, 0): the FK layer copies it.
  EXPECT_EQ(out.positions.select(2, 0).select(-1, 0).abs().max().item<double>(), 0.0);
  EXPECT_EQ(MaxAbsDiff(out.positions.select(2, 0).select(-1, 1), out.height), 0.0);
  // Freshly initialised heads (std 0.002): near-identity rotations, rest root
  // height. A quaternion (1 + e0, e1, e2, e3) with |e_i| <= e (the weights'
  // largest row sum, |h| < 1; the bias is the identity) has
  // |w| >= (1 - e) / sqrt((1 - e)^2 + 3 e^2), and the height head moves the
  // rest height by pose_std[1] times its row sum at most.
  const auto row_sum = [&](const char* name) {
    return net->named_parameters()[name].abs().sum(1).max().item<double>();
  };
  const double e = row_sum("rotation_head.weight");
  const double min_w = (1 - e) / std::sqrt((1 - e) * (1 - e) + 3 * e * e);
  EXPECT_LT(MaxAbsDiff(out.rotations.select(-1, 0).abs(), torch::ones({2, 5, kJ})),
            1 - min_w + UnitBound());
  const torch::Tensor rest_height = s.select(1, 1).unsqueeze(1).expand({2, 5});
  const double root_row = net->named_parameters()["root_head.weight"]
                              .select(0, kVelocityFeatureSize)
                              .abs()
                              .sum()
                              .item<double>();
  EXPECT_LT(MaxAbsDiff(out.height, rest_height),
            normalization_.pose_std[1] * root_row +
                testing::OpsBound(4, rest_height.abs().max().item<double>()));
  // Zero-length input.
  const NknOutput empty = net->Forward(RandomFrames(2, 0), s, s);
  EXPECT_EQ(empty.positions.sizes(), (std::vector<int64_t>{2, 0, kJ, 3}));
  EXPECT_THROW(net->Forward(RandomFrames(2, 5).narrow(2, 0, 69), s, s), c10::Error);
  EXPECT_THROW(net->Forward(x, s, RandomSkeletons(3)), c10::Error);
}

TEST_F(NknNetworkTest, StepMatchesForwardOverSixtyFrames) {
  auto net = MakeNetwork();
  torch::NoGradGuard no_grad;
  const int64_t batch = 3, frames = 60;
  const torch::Tensor x = RandomFrames(batch, frames);
  const torch::Tensor s_source = RandomSkeletons(batch);
  const torch::Tensor s_target = RandomSkeletons(batch);
  const NknOutput whole = net->Forward(x, s_source, s_target);
  RecurrentState state = net->InitialState(batch);
  double worst = 0.0;
  for (int64_t t = 0; t < frames; ++t) {
    StepResult r = net->Step(x.select(1, t), s_target, state);
    worst = std::max({worst, Scaled(r.positions, whole.positions.select(1, t)),
                      Scaled(r.velocity, whole.velocity.select(1, t)),
                      Scaled(r.rotations, whole.rotations.select(1, t)),
                      Scaled(r.height, whole.height.select(1, t))});
    state = r.state;
  }
  // The same code on the same shapes (equal to the bit here); a BLAS that
  // orders a GEMM differently between calls stays within the recurrence's
  // bound (positions reach ~100 in these raw units, previous_output ~40).
  const double bound = RecurrenceBound(frames, config_);
  EXPECT_LT(worst, bound) << "relative to each output's magnitude";
  EXPECT_LT(Scaled(state.encoder_hidden, whole.final_state.encoder_hidden), bound);
  EXPECT_LT(Scaled(state.decoder_hidden, whole.final_state.decoder_hidden), bound);
  EXPECT_LT(Scaled(state.previous_output, whole.final_state.previous_output), bound);
  std::cout << "max |Step - Forward| / magnitude over " << frames << " frames, B=" << batch << ": "
            << worst << "\n";
}

// Stream i of a batched state, as a batch of one (views, no copy: StackStates
// then takes its torch::cat path, where the server's own rows take a memcpy).
RecurrentState SliceState(const RecurrentState& state, int64_t i) {
  return {state.encoder_hidden.narrow(1, i, 1), state.decoder_hidden.narrow(1, i, 1),
          state.previous_output.narrow(0, i, 1)};
}

TEST_F(NknNetworkTest, StackedStreamsAtDifferentTimesMatchEachAlone) {
  auto net = MakeNetwork();
  torch::NoGradGuard no_grad;
  const std::vector<int64_t> start = {0, 3, 7, 12};
  const std::vector<int64_t> length = {20, 15, 18, 10};
  const int streams = 4;
  std::vector<torch::Tensor> x, s_target;
  std::vector<NknOutput> alone;
  for (int i = 0; i < streams; ++i) {
    x.push_back(RandomFrames(1, length[i]));
    s_target.push_back(RandomSkeletons(1));
    alone.push_back(net->Forward(x[i], RandomSkeletons(1), s_target[i]));
  }
  std::vector<RecurrentState> state;
  for (int i = 0; i < streams; ++i) state.push_back(net->InitialState(1));
  // Batched and single-row float32 GEMMs sum in different orders (blocking,
  // vector width: the CPU's kernels decide), so the two differ by rounding:
  // RecurrenceBound over the <= 30 steps of a stream, relative to each
  // output's own magnitude (positions reach ~100 in these raw units, where one
  // ulp is already 7.6e-6: an absolute 1e-5 failed on a Zen 4 at 1.53e-5).
  const double relative = RecurrenceBound(30, config_);
  double worst = 0.0;
  int stacked_steps = 0;
  for (int64_t tick = 0; tick < 30; ++tick) {
    std::vector<int> active;
    for (int i = 0; i < streams; ++i) {
      if (tick >= start[i] && tick < start[i] + length[i]) active.push_back(i);
    }
    if (active.empty()) continue;
    std::vector<RecurrentState> states;
    std::vector<torch::Tensor> frames, skeletons;
    for (int i : active) {
      states.push_back(state[i]);
      frames.push_back(x[i].select(1, tick - start[i]));
      skeletons.push_back(s_target[i]);
    }
    StepResult r = net->Step(torch::cat(frames), torch::cat(skeletons), StackStates(states));
    stacked_steps += active.size() > 1;
    for (size_t k = 0; k < active.size(); ++k) {
      const int i = active[k];
      const int64_t t = tick - start[i];
      state[i] = SliceState(r.state, k);
      worst = std::max({worst, Scaled(r.positions[k], alone[i].positions[0][t]),
                        Scaled(r.velocity[k], alone[i].velocity[0][t]),
                        Scaled(r.rotations[k], alone[i].rotations[0][t]),
                        Scaled(r.height[k], alone[i].height[0][t])});
    }
  }
  EXPECT_GT(stacked_steps, 10);
  EXPECT_LT(worst, relative) << "relative to each output's magnitude";
  std::cout << "[ stacked vs alone, worst relative difference: " << worst << " ]\n";
}

// Inference (eval, no autograd, float32 CPU) steps through packed weights
// (packed_linear.h); with autograd on the same network runs torch's GRU and
// Linear: the same function, products summed in other orders.
TEST_F(NknNetworkTest, PackedInferenceStepsAsTorchsOpsToRounding) {
  auto net = MakeNetwork();
  const int64_t batch = 5, frames = 30;
  const torch::Tensor x = RandomFrames(batch, frames);
  const torch::Tensor s = RandomSkeletons(batch);
  RecurrentState packed = net->InitialState(batch), reference = packed;
  double worst = 0.0;
  for (int64_t t = 0; t < frames; ++t) {
    StepResult p, r;
    {
      torch::NoGradGuard no_grad;
      p = net->Step(x.select(1, t), s, packed);
    }
    r = net->Step(x.select(1, t), s, reference);
    ASSERT_TRUE(r.positions.requires_grad()) << "the reference must be torch's autograd path";
    worst = std::max(
        {worst, Scaled(p.positions, r.positions.detach()), Scaled(p.velocity, r.velocity.detach()),
         Scaled(p.rotations, r.rotations.detach()), Scaled(p.height, r.height.detach())});
    packed = p.state;
    reference = {r.state.encoder_hidden.detach(), r.state.decoder_hidden.detach(),
                 r.state.previous_output.detach()};
  }
  EXPECT_LT(worst, RecurrenceBound(frames, config_)) << "relative to each output's magnitude";
  EXPECT_GT(worst, 0.0) << "both runs took the same path";
  std::cout << "[ packed vs torch's ops over " << frames << " frames: " << worst << " ]\n";
}

// The packing is redone when a weight changes in place (an optimiser step, a
// load into the module): the changed network steps as one built with those
// weights.
TEST_F(NknNetworkTest, PackedInferenceFollowsAWeightChange) {
  auto net = MakeNetwork();
  auto other = MakeNetwork();  // other random weights
  torch::NoGradGuard no_grad;
  const torch::Tensor x = RandomFrames(2, 1).squeeze(1);
  const torch::Tensor s = RandomSkeletons(2);
  const StepResult before = net->Step(x, s, net->InitialState(2));
  const auto source = other->named_parameters();
  for (auto& item : net->named_parameters()) item.value().copy_(source[item.key()]);
  const StepResult after = net->Step(x, s, net->InitialState(2));
  const StepResult want = other->Step(x, s, other->InitialState(2));
  EXPECT_FALSE(after.rotations.equal(before.rotations));
  EXPECT_TRUE(after.rotations.equal(want.rotations));
  EXPECT_TRUE(after.positions.equal(want.positions));
  EXPECT_TRUE(after.state.decoder_hidden.equal(want.state.decoder_hidden));
}

TEST_F(NknNetworkTest, WholeSequenceEncoderMatchesPerFrameToRounding) {
  auto net = MakeNetwork();
  torch::NoGradGuard no_grad;
  const torch::Tensor x = RandomFrames(3, 60);
  const torch::Tensor s = RandomSkeletons(3);
  const NknOutput exact = net->Forward(x, s, s);
  const NknOutput fast = net->Forward(x, s, s, EncoderPass::kWholeSequence);
  // The encoder's input GEMM over all 180 rows at once instead of 3 per frame:
  // the recurrence's rounding over 60 frames.
  const double bound = RecurrenceBound(60, config_);
  EXPECT_LT(Scaled(fast.positions, exact.positions), bound);
  EXPECT_LT(Scaled(fast.velocity, exact.velocity), bound);
  EXPECT_LT(Scaled(fast.rotations, exact.rotations), bound);
  EXPECT_LT(Scaled(fast.final_state.encoder_hidden, exact.final_state.encoder_hidden), bound);
  EXPECT_EQ(net->Forward(RandomFrames(3, 0), s, s, EncoderPass::kWholeSequence).height.size(1), 0);
}

TEST_F(NknNetworkTest, ForwardThenStepContinuesTheSequence) {
  auto net = MakeNetwork();
  torch::NoGradGuard no_grad;
  const torch::Tensor x = RandomFrames(2, 12);
  const torch::Tensor s = RandomSkeletons(2);
  const NknOutput whole = net->Forward(x, s, s);
  const NknOutput head = net->Forward(x.narrow(1, 0, 8), s, s);
  RecurrentState state = head.final_state;
  for (int64_t t = 8; t < 12; ++t) {
    StepResult r = net->Step(x.select(1, t), s, state);
    // Same shapes as the whole run (equal to the bit here); see StepMatchesForward.
    EXPECT_LT(Scaled(r.positions, whole.positions.select(1, t)), RecurrenceBound(t + 1, config_));
    state = r.state;
  }
}

TEST_F(NknNetworkTest, GradientsReachEveryParameter) {
  auto net = MakeNetwork();
  net->train();
  const torch::Tensor x = RandomFrames(2, 6);
  const torch::Tensor s = RandomSkeletons(2);
  const NknOutput out = net->Forward(x, s, RandomSkeletons(2));
  const torch::Tensor loss =
      out.positions.square().mean() + out.velocity.square().mean() + out.height.square().mean();
  loss.backward();
  for (const auto& p : net->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0.0) << p.key();
  }
  // The statistics are buffers, not parameters.
  EXPECT_EQ(net->named_buffers().size(), 4u);
  EXPECT_EQ(net->named_parameters().find("pose_mean"), nullptr);
}

TEST_F(NknNetworkTest, DropoutOnlyInTrainingMode) {
  auto net = MakeNetwork();
  torch::NoGradGuard no_grad;
  const torch::Tensor x = RandomFrames(2, 10);
  const torch::Tensor s = RandomSkeletons(2);
  net->train();
  const double train_diff =
      MaxAbsDiff(net->Forward(x, s, s).positions, net->Forward(x, s, s).positions);
  net->eval();
  const double eval_diff =
      MaxAbsDiff(net->Forward(x, s, s).positions, net->Forward(x, s, s).positions);
  EXPECT_GT(train_diff, 0.0);
  EXPECT_EQ(eval_diff, 0.0);
}

TEST_F(NknNetworkTest, SaveLoadCarriesWeightsAndStatistics) {
  auto net = MakeNetwork();
  std::stringstream stream;
  {
    torch::serialize::OutputArchive archive;
    net->save(archive);
    archive.save_to(stream);
  }
  // A fresh network with other weights and default statistics.
  torch::manual_seed(99);
  auto loaded = std::make_shared<NknNetwork>(config_, Normalization());
  {
    torch::serialize::InputArchive archive;
    archive.load_from(stream);
    loaded->load(archive);
  }
  loaded->eval();
  const Normalization n = loaded->normalization();
  // Stored as float32 buffers: each value rounded once (u relative), doubled.
  for (int i = 0; i < kPoseFeatureSize; ++i) {
    EXPECT_NEAR(n.pose_mean[i], normalization_.pose_mean[i],
                2 * testing::kFloat32Roundoff * std::abs(normalization_.pose_mean[i]));
    EXPECT_NEAR(n.pose_std[i], normalization_.pose_std[i],
                2 * testing::kFloat32Roundoff * std::abs(normalization_.pose_std[i]));
  }
  torch::NoGradGuard no_grad;
  const torch::Tensor x = RandomFrames(1, 8);
  const torch::Tensor s = RandomSkeletons(1);
  EXPECT_EQ(MaxAbsDiff(net->Forward(x, s, s).positions, loaded->Forward(x, s, s).positions), 0.0);
}

TEST_F(NknNetworkTest, RejectsInvalidConfigAndBadStepShapes) {
  NetworkConfig bad = config_;
  bad.layers = 0;
  EXPECT_THROW(NknNetwork(bad, normalization_), c10::Error);
  auto net = MakeNetwork();
  torch::NoGradGuard no_grad;
  const RecurrentState state = net->InitialState(2);
  EXPECT_EQ(state.encoder_hidden.sizes(), (std::vector<int64_t>{2, 2, 48}));
  EXPECT_EQ(state.previous_output.sizes(), (std::vector<int64_t>{2, kFrameFeatureSize}));
  EXPECT_THROW(net->Step(RandomFrames(3, 1).squeeze(1), RandomSkeletons(3), state), c10::Error);
}

}  // namespace
}  // namespace retarget

namespace retarget {
namespace {

// ---------------------------------------------------------------- residual variant

class ResidualNetworkTest : public NknNetworkTest {
 protected:
  void SetUp() override {
    NknNetworkTest::SetUp();
    config_.variant = kResidualVariant;
  }
  torch::Tensor RandomRotations(int64_t batch, int64_t frames) {
    torch::Tensor q = torch::randn({batch, frames, kJ, 4});
    return q / q.norm(2, -1, true);
  }
  // Random inputs of a residual network: frames, copy rotations, skeletons.
  struct Inputs {
    torch::Tensor x, q, s_source, s_target;
  };
  Inputs RandomInputs(int64_t batch, int64_t frames) {
    return {RandomFrames(batch, frames), RandomRotations(batch, frames), RandomSkeletons(batch),
            RandomSkeletons(batch)};
  }
  // Copy's root for `in`: velocity (B, T, 3) and height (B, T), as copy places it.
  struct CopyRoot {
    torch::Tensor velocity, height;
  };
  static CopyRoot CopyRootOf(const Inputs& in) {
    const int64_t batch = in.x.size(0);
    const RootPlacementTensors src = RestRootPlacement(in.s_source);
    const RootPlacementTensors tgt = RestRootPlacement(in.s_target);
    const torch::Tensor ratio = (tgt.hips_height - tgt.ground) / (src.hips_height - src.ground);
    return {in.x.narrow(2, kPoseFeatureSize, 3) * ratio.view({batch, 1, 1}),
            tgt.ground.unsqueeze(1) +
                ratio.unsqueeze(1) * (in.x.select(2, 1) - src.ground.unsqueeze(1))};
  }
  // Copy's root velocity is the same products on the same tensors in the
  // network (times an exact 1 where no correction applies): equal to the bit;
  // one rounding of each side, doubled, relative to its magnitude (Scaled).
  static constexpr double kCopyVelocityBound = 4 * testing::kFloat32Roundoff;
  // A root height against copy's, relative to the size of the rule's terms,
  // M = |hips_t| + |ground_t| + ratio (|h| + |hips_s| + |ground_s|): the
  // network places the root over the hips, CopyRootOf over the grounds (equal
  // in exact arithmetic). Each side rounds 3 times (3u M), and the ratio's own
  // 3 roundings move one against the other by 3u M: 9u M at most, doubled.
  static constexpr double kCopyHeightBound = 18 * testing::kFloat32Roundoff;
  static double CopyHeightError(const torch::Tensor& height, const Inputs& in) {
    const int64_t batch = in.x.size(0);
    const RootPlacementTensors src = RestRootPlacement(in.s_source);
    const RootPlacementTensors tgt = RestRootPlacement(in.s_target);
    const torch::Tensor ratio = (tgt.hips_height - tgt.ground) / (src.hips_height - src.ground);
    const torch::Tensor terms =
        (tgt.hips_height.abs() + tgt.ground.abs()).view({batch, 1}) +
        ratio.abs().view({batch, 1}) *
            (in.x.select(2, 1).abs() + (src.hips_height.abs() + src.ground.abs()).view({batch, 1}));
    return ((height - CopyRootOf(in).height).abs() / terms).max().item<double>();
  }
  // A factor f read back as fl(fl(v f) / v): 2 roundings of f, and 2 more of
  // the factor it is compared with; doubled.
  static double FactorBound(double f) { return testing::OpsBound(8, f); }
};

TEST_F(ResidualNetworkTest, StepMatchesForwardAndNeedsTheCopyPrior) {
  auto net = MakeNetwork();
  {
    torch::NoGradGuard no_grad;
    for (auto& p : net->parameters()) p.add_(torch::randn_like(p) * 0.1);
  }
  torch::NoGradGuard no_grad;
  const int64_t batch = 3, frames = 40;
  const auto [x, q, s_source, s_target] = RandomInputs(batch, frames);
  const NknOutput whole = net->Forward(x, s_source, s_target, EncoderPass::kPerFrame, q);
  RecurrentState state = net->InitialState(batch);
  double worst = 0.0;
  for (int64_t t = 0; t < frames; ++t) {
    StepResult r = net->Step(x.select(1, t), s_target, state, s_source, q.select(1, t));
    worst = std::max({worst, Scaled(r.positions, whole.positions.select(1, t)),
                      Scaled(r.velocity, whole.velocity.select(1, t)),
                      Scaled(r.rotations, whole.rotations.select(1, t))});
    state = r.state;
  }
  // The same code on the same shapes, so equal to the bit (Forward's promise).
  // No rounding bound would do here: with these weights (noise 0.1) the
  // recurrence is chaotic, and a difference of one rounding in the states
  // grows 3,500-fold in 36 frames, where a bug could not be told from it.
  EXPECT_EQ(worst, 0.0);
  EXPECT_THROW(net->Forward(x, s_source, s_target), c10::Error);
  EXPECT_THROW(net->Step(x.select(1, 0), s_target, net->InitialState(batch)), c10::Error);
}

TEST_F(ResidualNetworkTest, ZeroHeadsGiveCopysRotationsVelocityAndHeight) {
  config_.head_init_std = 0.0;
  auto net = MakeNetwork();
  torch::NoGradGuard no_grad;
  const int64_t batch = 2, frames = 6;
  const Inputs in = RandomInputs(batch, frames);
  const NknOutput out =
      net->Forward(in.x, in.s_source, in.s_target, EncoderPass::kPerFrame, in.q);
  // q and -q are one rotation. A zero correction is exactly (1, 0, 0, 0), so
  // copy's rotation is only normalised again.
  EXPECT_LT(MaxAbsDiff((out.rotations * in.q).sum(-1).abs(), torch::ones({batch, frames, kJ})),
            UnitBound());
  const CopyRoot copy = CopyRootOf(in);
  EXPECT_LT(Scaled(out.velocity.narrow(2, 0, 3), copy.velocity), kCopyVelocityBound);
  EXPECT_LT(Scaled(out.velocity.select(2, 3), in.x.select(2, kPoseFeatureSize + 3)),
            kCopyVelocityBound);
  EXPECT_LT(CopyHeightError(out.height, in), kCopyHeightBound);
}

TEST_F(ResidualNetworkTest, GradientsReachEveryParameter) {
  config_.dropout = 0.0;
  auto net = MakeNetwork();
  net->train();
  const torch::Tensor x = RandomFrames(2, 8);
  const torch::Tensor s = RandomSkeletons(2);
  const NknOutput out =
      net->Forward(x, s, s, EncoderPass::kWholeSequence, RandomRotations(2, 8));
  (out.positions.square().mean() + out.velocity.square().mean()).backward();
  for (const auto& item : net->named_parameters()) {
    ASSERT_TRUE(item.value().grad().defined()) << item.key();
    EXPECT_GT(item.value().grad().abs().sum().item<double>(), 0.0) << item.key();
  }
}

// root_scale_from_skeletons: zero heads are copy's root; trained (random) heads
// scale copy's travel by one horizontal and one vertical factor per stream,
// constant over time, within 1 +- 0.5, and leave the facing rate alone.
TEST_F(ResidualNetworkTest, RootScaleFromSkeletonsIsOneFactorPairPerStream) {
  config_.root_scale_from_skeletons = true;
  config_.head_init_std = 0.0;
  const int64_t batch = 2, frames = 7;
  const auto [x, q, s_source, s_target] = RandomInputs(batch, frames);
  const CopyRoot copy = CopyRootOf({x, q, s_source, s_target});
  const torch::Tensor& v_copy = copy.velocity;
  torch::NoGradGuard no_grad;
  {
    auto zero = MakeNetwork();
    const NknOutput out = zero->Forward(x, s_source, s_target, EncoderPass::kPerFrame, q);
    EXPECT_LT(Scaled(out.velocity.narrow(2, 0, 3), v_copy), kCopyVelocityBound);
    EXPECT_LT(CopyHeightError(out.height, {x, q, s_source, s_target}), kCopyHeightBound);
  }
  auto net = MakeNetwork();
  for (auto& p : net->parameters()) p.add_(torch::randn_like(p) * 0.3);
  const NknOutput out = net->Forward(x, s_source, s_target, EncoderPass::kPerFrame, q);
  const torch::Tensor factor = out.velocity.narrow(2, 0, 3) / v_copy;  // (B, T, 3)
  for (int64_t b = 0; b < batch; ++b) {
    const double h = factor[b][0][0].item<double>(), v = factor[b][0][1].item<double>();
    EXPECT_GE(h, 0.5);
    EXPECT_LE(h, 1.5);
    EXPECT_NE(h, 1.0);
    EXPECT_LT((factor[b].select(1, 0) - h).abs().max().item<double>(), FactorBound(h));
    EXPECT_LT((factor[b].select(1, 2) - h).abs().max().item<double>(), FactorBound(h));
    EXPECT_LT((factor[b].select(1, 1) - v).abs().max().item<double>(), FactorBound(v));
  }
  EXPECT_LT(Scaled(out.velocity.select(2, 3), x.select(2, kPoseFeatureSize + 3)),
            kCopyVelocityBound);
}

// root_height_head = false: whatever the weights, the root height is copy's
// rule (here without root scale factors: exactly copy's height); with the head
// the same weights move it.
TEST_F(ResidualNetworkTest, WithoutHeightHeadTheRootHeightIsCopysRule) {
  const int64_t batch = 2, frames = 6;
  const auto [x, q, s_source, s_target] = RandomInputs(batch, frames);
  const CopyRoot copy = CopyRootOf({x, q, s_source, s_target});
  torch::NoGradGuard no_grad;
  for (const bool head : {false, true}) {
    config_.root_height_head = head;
    torch::manual_seed(7);
    auto net = MakeNetwork();
    for (auto& p : net->parameters()) p.add_(torch::randn_like(p) * 0.3);
    const NknOutput out = net->Forward(x, s_source, s_target, EncoderPass::kPerFrame, q);
    if (head) {
      EXPECT_GT(MaxAbsDiff(out.height, copy.height), 1e-2);
    } else {
      EXPECT_LT(CopyHeightError(out.height, {x, q, s_source, s_target}), kCopyHeightBound);
    }
  }
}

// serve_root_height_head = false: the term moves the height in training mode
// (where its gradients flow) and is left out in eval mode, the serving path.
TEST_F(ResidualNetworkTest, HeightHeadForTrainingOnlyIsLeftOutInEvalMode) {
  config_.serve_root_height_head = false;
  config_.dropout = 0.0;  // train and eval then differ only by the height term
  const int64_t batch = 2, frames = 6;
  const auto [x, q, s_source, s_target] = RandomInputs(batch, frames);
  const CopyRoot copy = CopyRootOf({x, q, s_source, s_target});
  auto net = MakeNetwork();
  {
    torch::NoGradGuard no_grad;
    for (auto& p : net->parameters()) p.add_(torch::randn_like(p) * 0.3);
  }
  net->train();
  const NknOutput trained = net->Forward(x, s_source, s_target, EncoderPass::kPerFrame, q);
  EXPECT_GT(MaxAbsDiff(trained.height, copy.height), 1e-2);
  trained.height.sum().backward();
  bool root_head_has_gradient = false;
  for (const auto& item : net->named_parameters()) {
    if (item.key().find("root_head") != std::string::npos && item.value().grad().defined() &&
        item.value().grad().abs().sum().item<double>() > 0.0) {
      root_head_has_gradient = true;
    }
  }
  EXPECT_TRUE(root_head_has_gradient);
  net->eval();
  torch::NoGradGuard no_grad;
  const NknOutput served = net->Forward(x, s_source, s_target, EncoderPass::kPerFrame, q);
  EXPECT_LT(CopyHeightError(served.height, {x, q, s_source, s_target}), kCopyHeightBound);
  // Frame 0 sees the same (zero) previous output in both modes; later frames
  // are fed back a pose at the other height, so they may differ. One step, to
  // the bit here; a training-mode kernel may order its GEMMs otherwise.
  EXPECT_LT(MaxAbsDiff(served.rotations.select(1, 0), trained.rotations.detach().select(1, 0)),
            RecurrenceBound(1, config_));
}

// With corrected_joints the other joints keep copy's rotation whatever the
// weights, and the listed ones do get corrected.
TEST_F(ResidualNetworkTest, OnlyCorrectedJointsLeaveCopysRotation) {
  config_.corrected_joints = {"LeftUpLeg", "LeftLeg", "RightFoot"};
  auto net = MakeNetwork();
  torch::NoGradGuard no_grad;
  for (auto& p : net->parameters()) p.add_(torch::randn_like(p) * 0.3);
  const int64_t batch = 2, frames = 5;
  const torch::Tensor q = RandomRotations(batch, frames);
  const torch::Tensor s = RandomSkeletons(batch);
  const NknOutput out = net->Forward(RandomFrames(batch, frames), s, s, EncoderPass::kPerFrame, q);
  const torch::Tensor same = (out.rotations * q).sum(-1).abs();  // 1 where q_out = +-q
  for (int j = 0; j < kJ; ++j) {
    const bool corrected = j == kLeftUpLeg || j == kLeftLeg || j == kRightFoot;
    const double worst = (same.select(2, j) - 1.0).abs().max().item<double>();
    if (corrected) {
      EXPECT_GT(worst, 1e-3) << kCanonicalNames[j];
    } else {
      EXPECT_LT(worst, UnitBound()) << kCanonicalNames[j];  // copy's, normalised again
    }
  }
}

TEST(NetworkConfigVariantTest, CorrectedJointsAreCheckedAndRoundTrip) {
  NetworkConfig c;
  c.variant = kResidualVariant;
  c.corrected_joints = {"LeftLeg", "Tail"};
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("'Tail'"));
  c.corrected_joints = {"LeftLeg"};
  ASSERT_TRUE(c.Validate().ok());
  absl::StatusOr<NetworkConfig> back = NetworkConfigFromJson(NetworkConfigToJson(c));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->corrected_joints, c.corrected_joints);
  c.variant = kNknVariant;
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("corrected_joints"));
  EXPECT_THAT(std::string(NetworkConfigFromJson(nlohmann::json{{"corrected_joints", "LeftLeg"}})
                              .status()
                              .message()),
              HasSubstr("corrected_joints"));
  // A model saved without the key (all joints corrected) has none.
  EXPECT_FALSE(NetworkConfigToJson(NetworkConfig{}).contains("corrected_joints"));
  c.variant = kNknVariant;
  c.corrected_joints.clear();
  c.root_scale_from_skeletons = true;
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("root_scale_from_skeletons"));
  c.variant = kResidualVariant;
  absl::StatusOr<NetworkConfig> scaled = NetworkConfigFromJson(NetworkConfigToJson(c));
  ASSERT_TRUE(scaled.ok()) << scaled.status();
  EXPECT_TRUE(scaled->root_scale_from_skeletons);
  EXPECT_FALSE(NetworkConfigFromJson(nlohmann::json{{"variant", "residual"},
                                                    {"root_scale_from_skeletons", 1}})
                   .ok());
}

TEST(NetworkConfigVariantTest, RootHeightHeadIsCheckedAndRoundTrips) {
  NetworkConfig c;
  c.root_height_head = false;  // the nkn variant has no height rule without it
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("root_height_head"));
  c.variant = kResidualVariant;
  ASSERT_TRUE(c.Validate().ok());
  const nlohmann::json j = NetworkConfigToJson(c);
  EXPECT_EQ(j.at("root_height_head"), false);
  absl::StatusOr<NetworkConfig> back = NetworkConfigFromJson(j);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_FALSE(back->root_height_head);
  // Models saved before the key existed (and every model with the head) omit it.
  EXPECT_FALSE(NetworkConfigToJson(NetworkConfig{}).contains("root_height_head"));
  EXPECT_TRUE(NetworkConfigFromJson(nlohmann::json{{"variant", "residual"}})->root_height_head);
  EXPECT_THAT(std::string(NetworkConfigFromJson(nlohmann::json{{"variant", "residual"},
                                                               {"root_height_head", "no"}})
                              .status()
                              .message()),
              HasSubstr("'root_height_head' is not a boolean"));
  // Serving without the term needs a term (and the residual variant's rule).
  c.serve_root_height_head = false;
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("serve_root_height_head"));
  c.root_height_head = true;
  ASSERT_TRUE(c.Validate().ok());
  absl::StatusOr<NetworkConfig> served = NetworkConfigFromJson(NetworkConfigToJson(c));
  ASSERT_TRUE(served.ok()) << served.status();
  EXPECT_FALSE(served->serve_root_height_head);
  EXPECT_FALSE(NetworkConfigToJson(NetworkConfig{}).contains("serve_root_height_head"));
  c.variant = kNknVariant;
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("serve_root_height_head"));
}

TEST(NetworkConfigVariantTest, UnknownVariantIsRejectedByName) {
  NetworkConfig c;
  c.variant = "transformer";
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("variant"));
  absl::StatusOr<NetworkConfig> back =
      NetworkConfigFromJson(nlohmann::json{{"variant", "residual"}, {"hidden_size", 8}});
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(back->residual());
  EXPECT_FALSE(NetworkConfigFromJson(nlohmann::json{{"variant", 3}}).ok());
}


// ---------------------------------------------------------------- body terms

// Skeleton vectors (1, 66) of procedural bodies: real proportions (random
// vectors have no hips above their feet).
torch::Tensor BodyVector(const HumanoidProportions& p) {
  const Skeleton skeleton = MakeHumanoid(p);
  const absl::StatusOr<JointMap> map = MapToCanonical(skeleton);
  EXPECT_TRUE(map.ok()) << map.status();
  return SkeletonRow(SkeletonVector(CanonicalRestTransforms(skeleton, *map)));
}
TEST(SkeletonRowTest, IsItsOwnOneBy66CopyAndRefusesOtherSizes) {
  std::vector<float> s(kPoseFeatureSize);
  for (int i = 0; i < kPoseFeatureSize; ++i) s[i] = 0.5f * i;
  const torch::Tensor row = SkeletonRow(s);
  ASSERT_EQ(row.sizes(), torch::IntArrayRef({1, kPoseFeatureSize}));
  EXPECT_EQ(row.scalar_type(), torch::kFloat32);
  s[3] = -1.0f;  // the row is a copy
  EXPECT_EQ(row[0][3].item<float>(), 1.5f);
  EXPECT_EQ(row[0][65].item<float>(), 32.5f);
  try {
    SkeletonRow(std::vector<float>(65));
    ADD_FAILURE() << "65 floats accepted";
  } catch (const c10::Error& e) {
    EXPECT_THAT(std::string(e.what_without_backtrace()),
                ::testing::HasSubstr("66 floats expected, got 65"));
  }
}

torch::Tensor PresetVector(const char* name) {
  const absl::StatusOr<HumanoidProportions> p = HumanoidPreset(name);
  EXPECT_TRUE(p.ok()) << p.status();
  return BodyVector(*p);
}
BodyRatios RatiosOf(const torch::Tensor& s) {
  const torch::Tensor c = s.contiguous();
  absl::StatusOr<BodyRatios> r = BodyRatiosFromSkeletonVector(c.data_ptr<float>());
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? *r : BodyRatios{};
}

class BodyTermsTest : public ResidualNetworkTest {
 protected:
  // A network with random (non-zero) heads; the same seed gives the same weights.
  std::shared_ptr<NknNetwork> RandomHeadNetwork(unsigned seed = 5) {
    torch::manual_seed(seed);
    auto net = MakeNetwork();
    torch::NoGradGuard no_grad;
    for (auto& p : net->parameters()) p.add_(torch::randn_like(p) * 0.5);
    return net;
  }
  // Inputs for a source and target body: random frames and copy rotations.
  Inputs BodyInputs(const torch::Tensor& s_source, const torch::Tensor& s_target,
                    int64_t frames = 8) {
    torch::manual_seed(11);
    return {RandomFrames(1, frames), RandomRotations(1, frames), s_source, s_target};
  }
  static double RotationsOffCopy(const NknOutput& out, const Inputs& in) {
    return MaxAbsDiff((out.rotations * in.q).sum(-1).abs(), torch::ones_like(in.q.select(-1, 0)));
  }
};

// root_scale_from_body_ratios: a factor pair per stream within exp(+-bound)
// however large the weights, constant over time, and exactly 1 between bodies
// of the same proportions (a scaled copy).
TEST_F(BodyTermsTest, BodyRatioRootScaleIsBoundedAndOneForTheSameProportions) {
  config_.root_scale_from_body_ratios = true;
  config_.root_scale_bound = 0.1;
  config_.root_height_head = true;
  config_.serve_root_height_head = false;
  auto net = RandomHeadNetwork();
  {
    torch::NoGradGuard no_grad;
    net->named_parameters()["root_scale_head.weight"].mul_(1000.0);  // saturate the tanh
  }
  torch::NoGradGuard no_grad;
  HumanoidProportions scaled;
  scaled.scale = 1.4;
  const torch::Tensor average = PresetVector("average");
  for (const torch::Tensor& target : {PresetVector("short_legs"), BodyVector(scaled)}) {
    const Inputs in = BodyInputs(average, target);
    const CopyRoot copy = CopyRootOf(in);
    const NknOutput out = net->Forward(in.x, in.s_source, in.s_target, EncoderPass::kPerFrame, in.q);
    const torch::Tensor factor = out.velocity.narrow(2, 0, 3) / copy.velocity;  // (1, T, 3)
    const double h = factor[0][0][0].item<double>(), v = factor[0][0][1].item<double>();
    EXPECT_LT((factor.select(2, 0) - h).abs().max().item<double>(), FactorBound(h));
    EXPECT_LT((factor.select(2, 2) - h).abs().max().item<double>(), FactorBound(h));
    EXPECT_LT((factor.select(2, 1) - v).abs().max().item<double>(), FactorBound(v));
    // k = exp(0.1 tanh(.)) in float32: 0.1 rounded (u), the product (u), exp
    // (an ulp, 2u), read back as a quotient (2u): 6u of k, doubled.
    for (double k : {h, v}) {
      EXPECT_GE(k, std::exp(-0.1) - testing::OpsBound(12, std::exp(0.1)));
      EXPECT_LE(k, std::exp(0.1) + testing::OpsBound(12, std::exp(0.1)));
    }
    const double distance = BodyRatioDistance(RatiosOf(average), RatiosOf(target));
    if (target.equal(average) || distance < 1e-6) {
      // The scaled body's ratios differ from the average's by the float32
      // rounding of its skeleton vector (distance ~1e-8), which the saturating
      // weights (x 1000) turn into log k = W d at most |W_row| |d| (|tanh x| <= |x|);
      // plus k's roundings as above.
      const double row =
          net->named_parameters()["root_scale_head.weight"].norm(2, 1).max().item<double>();
      const double one = std::expm1(row * distance * (1 + 1e-6)) + testing::OpsBound(12, 1.0);
      EXPECT_NEAR(h, 1.0, one);
      EXPECT_NEAR(v, 1.0, one);
    } else {
      EXPECT_GT(std::abs(h - 1.0), 0.05);  // saturated: near the bound
    }
  }
}

// same_body_width: onto a body of the source's own proportions the model is
// copy (pose and root), whatever its weights; onto another body it corrects.
TEST_F(BodyTermsTest, SameBodyWidthLeavesBodiesOfTheSameProportionsToCopy) {
  config_.same_body_width = 0.03;
  auto net = RandomHeadNetwork();
  torch::NoGradGuard no_grad;
  HumanoidProportions scaled;
  scaled.scale = 0.8;
  const torch::Tensor average = PresetVector("average");
  const Inputs same = BodyInputs(average, BodyVector(scaled));
  const NknOutput out = net->Forward(same.x, same.s_source, same.s_target, EncoderPass::kPerFrame, same.q);
  EXPECT_LT(RotationsOffCopy(out, same), UnitBound());
  const CopyRoot copy = CopyRootOf(same);
  EXPECT_LT(Scaled(out.velocity.narrow(2, 0, 3), copy.velocity), kCopyVelocityBound);
  EXPECT_LT(CopyHeightError(out.height, same), kCopyHeightBound);
  const Inputs other = BodyInputs(average, PresetVector("short_legs"));
  const NknOutput moved =
      net->Forward(other.x, other.s_source, other.s_target, EncoderPass::kPerFrame, other.q);
  EXPECT_GT(RotationsOffCopy(moved, other), 1e-3);
}

// The trust region: bodies inside the span get the model unchanged (the same
// weights without a trust region); far outside, copy to rounding; between, a
// correction between the two.
TEST_F(BodyTermsTest, TrustRegionInsideIsTheModelAndFarOutsideIsCopy) {
  const torch::Tensor source = PresetVector("average");
  const torch::Tensor target = PresetVector("short_legs");
  const BodyRatios rs = RatiosOf(source), rt = RatiosOf(target);
  auto plain = RandomHeadNetwork();
  const Inputs in = BodyInputs(source, target);
  torch::NoGradGuard no_grad;
  const NknOutput reference = plain->Forward(in.x, in.s_source, in.s_target, EncoderPass::kPerFrame, in.q);
  ASSERT_GT(RotationsOffCopy(reference, in), 1e-3);

  auto with_span = [&](const BodySpan& span) {
    config_.trust_region = NetworkConfig::TrustRule{0.05, 0.3, span};
    auto net = RandomHeadNetwork();
    return net->Forward(in.x, in.s_source, in.s_target, EncoderPass::kPerFrame, in.q);
  };
  // Inside: the span of the two bodies themselves.
  const NknOutput inside = with_span(*SpanOf({rs, rt}));
  EXPECT_EQ(MaxAbsDiff(inside.rotations, reference.rotations), 0.0);
  EXPECT_EQ(MaxAbsDiff(inside.positions, reference.positions), 0.0);
  // Far outside: every ratio of the span 1 to 2 above the target's, so the
  // target lies more than 30 % of the span's mid value outside it.
  BodySpan far;
  for (int i = 0; i < kBodyRatioCount; ++i) {
    far.min[i] = rt[i] + 1.0;
    far.max[i] = rt[i] + 2.0;
  }
  const NknOutput outside = with_span(far);  // trust 0: every correction times an exact 0
  EXPECT_LT(RotationsOffCopy(outside, in), UnitBound());
  const CopyRoot copy = CopyRootOf(in);
  EXPECT_LT(Scaled(outside.velocity.narrow(2, 0, 3), copy.velocity), kCopyVelocityBound);
  EXPECT_LT(CopyHeightError(outside.height, in), kCopyHeightBound);
  // The stream path reports the same trust.
  NetworkConfig c = config_;
  c.trust_region = NetworkConfig::TrustRule{0.05, 0.3, far};
  const absl::StatusOr<PairTrust> trust =
      TrustOfPair(c, source.contiguous().data_ptr<float>(), target.contiguous().data_ptr<float>());
  ASSERT_TRUE(trust.ok()) << trust.status();
  EXPECT_EQ(trust->trust, 0.0);
  EXPECT_THAT(trust->outside, HasSubstr("target: leg"));
}

// serve_root_scale = false: trained with the factors, served with copy's root.
TEST_F(BodyTermsTest, ServeRootScaleFalseServesCopysRootRule) {
  config_.root_scale_from_body_ratios = true;
  config_.serve_root_scale = false;
  config_.root_height_head = false;
  config_.dropout = 0.0;
  auto net = RandomHeadNetwork();
  {
    torch::NoGradGuard no_grad;
    net->named_parameters()["root_scale_head.weight"].mul_(1000.0);
  }
  const Inputs in = BodyInputs(PresetVector("average"), PresetVector("short_legs"));
  const CopyRoot copy = CopyRootOf(in);
  torch::NoGradGuard no_grad;
  net->train();
  const NknOutput trained = net->Forward(in.x, in.s_source, in.s_target, EncoderPass::kPerFrame, in.q);
  EXPECT_GT(MaxAbsDiff(trained.velocity.narrow(2, 0, 3), copy.velocity), 1e-3);
  net->eval();
  const NknOutput served = net->Forward(in.x, in.s_source, in.s_target, EncoderPass::kPerFrame, in.q);
  EXPECT_LT(Scaled(served.velocity.narrow(2, 0, 3), copy.velocity), kCopyVelocityBound);
  EXPECT_LT(CopyHeightError(served.height, in), kCopyHeightBound);
  NetworkConfig bad;
  bad.variant = kResidualVariant;
  bad.serve_root_scale = false;
  EXPECT_THAT(std::string(bad.Validate().message()), HasSubstr("serve_root_scale"));
}

// A served stream computes its skeletons' terms once (Condition) and a batch
// stacks its streams' (StackConditionings): the same step as the batched
// skeleton vectors, with every body term on (root scale, same-body gate).
TEST_F(BodyTermsTest, StreamsOwnConditioningsStackedStepLikeTheirSkeletons) {
  config_.root_scale_from_body_ratios = true;
  config_.same_body_width = 0.03;
  auto net = RandomHeadNetwork();
  net->eval();
  torch::NoGradGuard no_grad;
  HumanoidProportions scaled;
  scaled.scale = 1.4;
  const torch::Tensor source = torch::cat({PresetVector("average"), PresetVector("short_legs")});
  const torch::Tensor target = torch::cat({PresetVector("short_legs"), BodyVector(scaled)});
  torch::manual_seed(13);
  const torch::Tensor x = RandomFrames(2, 1).squeeze(1);
  const torch::Tensor q = RandomRotations(2, 1).squeeze(1);
  const RecurrentState state = net->InitialState(2);
  const StepResult batched = net->Step(x, target, state, source, q);
  // The same conditioning, computed by Step or before it: the same code.
  const StepResult given = net->Step(x, net->Condition(source, target), state, q);
  EXPECT_TRUE(given.rotations.equal(batched.rotations));
  EXPECT_TRUE(given.velocity.equal(batched.velocity));
  EXPECT_TRUE(given.height.equal(batched.height));
  // Each stream's own, stacked: the skeleton terms' small products (the rest
  // heights' chain sum, the 7 -> 2 root scale) ran at batch 1 instead of 2,
  // which may sum in another order: one step's rounding.
  const Conditioning first = net->Condition(source.narrow(0, 0, 1), target.narrow(0, 0, 1));
  const Conditioning second = net->Condition(source.narrow(0, 1, 1), target.narrow(0, 1, 1));
  const StepResult stacked = net->Step(x, StackConditionings({&first, &second}), state, q);
  const double bound = RecurrenceBound(1, config_);
  EXPECT_LT(Scaled(stacked.rotations, batched.rotations), bound);
  EXPECT_LT(Scaled(stacked.velocity, batched.velocity), bound);
  EXPECT_LT(Scaled(stacked.height, batched.height), bound);
  EXPECT_LT(Scaled(stacked.positions, batched.positions), bound);
  // A conditioning of another batch size is an error naming both.
  try {
    net->Step(x, first, state, q);
    ADD_FAILURE() << "a conditioning of 1 stream stepped a batch of 2";
  } catch (const c10::Error& e) {
    EXPECT_THAT(e.what_without_backtrace(), HasSubstr("the conditioning holds 1 streams, x_t 2"));
  }
}

// Inference on the CPU (eval, no autograd) runs the residual heads'
// arithmetic as loops (ResidualHeadsOnCpu); with autograd on, the same network
// runs it as LibTorch ops: the same function to rounding, with each option
// that changes the arithmetic (corrected joints, the same-body gate's
// correction weight, served root factors, the served height term).
TEST_F(BodyTermsTest, ResidualInferenceOnTheCpuStepsAsTorchsOpsToRounding) {
  const std::vector<std::pair<const char*, std::function<void(NetworkConfig*)>>> variants = {
      {"plain", [](NetworkConfig*) {}},
      {"corrected joints, body-ratio factors (not served), same-body gate",
       [](NetworkConfig* c) {
         c->corrected_joints = {"LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg"};
         c->root_scale_from_body_ratios = true;
         c->serve_root_scale = false;
         c->same_body_width = 0.03;
       }},
      {"served skeleton factors and height term",
       [](NetworkConfig* c) {
         c->root_scale_from_skeletons = true;
         c->serve_root_scale = true;
         c->root_height_head = true;
         c->serve_root_height_head = true;
       }},
      {"served height term, no factors",
       [](NetworkConfig* c) {
         c->root_height_head = true;
         c->serve_root_height_head = true;
       }},
  };
  HumanoidProportions scaled;
  scaled.scale = 1.3;
  const torch::Tensor source =
      torch::cat({PresetVector("average"), PresetVector("short_legs"), PresetVector("average")});
  const torch::Tensor target =
      torch::cat({PresetVector("short_legs"), BodyVector(scaled), BodyVector(scaled)});
  const int64_t batch = 3, frames = 12;
  for (const auto& [name, configure] : variants) {
    config_ = NetworkConfig();
    SetUp();
    configure(&config_);
    auto net = RandomHeadNetwork();
    torch::manual_seed(17);
    const torch::Tensor x = RandomFrames(batch, frames);
    const torch::Tensor q = RandomRotations(batch, frames);
    // Every frame from the same state (the ops'): these random heads are large
    // enough for the recurrence to amplify a rounding difference from frame to
    // frame, so each step is compared on its own.
    RecurrentState state = net->InitialState(batch);
    double worst = 0.0, off_copy = 0.0;
    for (int64_t t = 0; t < frames; ++t) {
      StepResult l;
      {
        torch::NoGradGuard no_grad;
        l = net->Step(x.select(1, t), target, state, source, q.select(1, t));
      }
      const StepResult o = net->Step(x.select(1, t), target, state, source, q.select(1, t));
      ASSERT_TRUE(o.rotations.requires_grad()) << name << ": the reference must be the ops";
      worst =
          std::max({worst, Scaled(l.positions, o.positions.detach()),
                    Scaled(l.velocity, o.velocity.detach()),
                    Scaled(l.rotations, o.rotations.detach()), Scaled(l.height, o.height.detach()),
                    Scaled(l.state.previous_output, o.state.previous_output.detach())});
      off_copy = std::max(off_copy, MaxAbsDiff((l.rotations * q.select(1, t)).sum(-1).abs(),
                                               torch::ones({batch, kJ})));
      state = {o.state.encoder_hidden.detach(), o.state.decoder_hidden.detach(),
               o.state.previous_output.detach()};
    }
    EXPECT_LT(worst, RecurrenceBound(1, config_)) << name;
    EXPECT_GT(off_copy, 1e-3) << name << ": the heads must correct copy somewhere";
    std::cout << "[ " << name << ": loops vs ops " << worst << " ]\n";
  }
}

TEST(NetworkConfigVariantTest, BodyTermsAreCheckedAndRoundTrip) {
  NetworkConfig c;
  c.variant = kResidualVariant;
  c.root_scale_from_body_ratios = true;
  c.root_scale_bound = 0.2;
  c.same_body_width = 0.03;
  BodySpan span;
  span.min.fill(0.1);
  span.max.fill(0.9);
  c.trust_region = NetworkConfig::TrustRule{0.05, 0.3, span};
  ASSERT_TRUE(c.Validate().ok()) << c.Validate();
  const nlohmann::json j = NetworkConfigToJson(c);
  absl::StatusOr<NetworkConfig> back = NetworkConfigFromJson(j);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(NetworkConfigToJson(*back), j);
  ASSERT_TRUE(back->trust().has_value());
  EXPECT_EQ(back->trust()->span.max[3], 0.9);
  // Models saved before these keys existed omit them and load unchanged.
  for (const char* key : {"root_scale_from_body_ratios", "root_scale_bound", "same_body_width",
                          "trust_region"}) {
    EXPECT_FALSE(NetworkConfigToJson(NetworkConfig{}).contains(key)) << key;
  }
  // Errors name the key.
  auto error = [](nlohmann::json j) {
    j["variant"] = "residual";
    return std::string(NetworkConfigFromJson(j).status().message());
  };
  EXPECT_THAT(error({{"root_scale_bound", 2.0}}), HasSubstr("root_scale_bound"));
  EXPECT_THAT(error({{"same_body_width", -1.0}}), HasSubstr("same_body_width"));
  EXPECT_THAT(error({{"trust_region", {{"inside", 0.3}, {"beyond", 0.1}}}}),
              HasSubstr("trust_region"));
  EXPECT_THAT(error({{"trust_region", {{"inside", 0.0}, {"beyond", 0.1}, {"span", {{"min", {1}}}}}}}),
              HasSubstr("trust_region"));
  EXPECT_THAT(error({{"trust_region", {{"width", 1}}}}), HasSubstr("unknown key 'width'"));
  EXPECT_THAT(error({{"root_scale_from_body_ratios", true}, {"root_scale_from_skeletons", true}}),
              HasSubstr("choose one root scale"));
  c.variant = kNknVariant;
  EXPECT_THAT(std::string(c.Validate().message()), HasSubstr("root_scale_from_body_ratios"));
}

}  // namespace
}  // namespace retarget
