#include "model/nn/nkn_network.h"

#include <algorithm>
#include <cmath>
#include <ctime>
#include <limits>
#include <optional>
#include <string>
#include <tuple>
#include <utility>

#include <torch/torch.h>

#include "model/core/body_ratios.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/copy_prior.h"
#include "model/nn/batch_gather.h"
#include "model/nn/fk_layer.h"
#include "model/nn/packed_linear.h"
#include "model/nn/packed_linear_bf16.h"

namespace retarget {
namespace {

constexpr int kJ = kCanonicalJointCount;
constexpr int kRootOutputs = kVelocityFeatureSize + 1;  // v_t and the root height
constexpr int kRootHeightIndex = 1;                     // y of the root's entry in p_t and s
// Residual variant: tan(half angle) bound of the rotation correction (0.6: 62
// degrees) and the bound of the relative root-velocity correction (+-50 %).
constexpr double kMaxResidualHalfTangent = 0.6;
constexpr double kMaxVelocityScale = 0.5;

torch::Tensor ToTensor(const std::vector<double>& values) {
  return torch::tensor(values, torch::kFloat64).to(torch::kFloat32);
}

// One frame of a GRU at float32 on the CPU for any batch, through weights
// packed once (packed_linear.h) instead of torch's GRU, whose addmm packs every
// weight into OpenBLAS's layout on every call (and whose sgemm for a single row
// did little but that: 0.28 ms for a 1536 x 512 weight where sgemv took 0.05).
// Each row's products are summed in input order whatever the batch, so a
// stream steps to the same numbers alone (`retarget apply`, a clip) as in any
// batch of live streams. The gate arithmetic is torch's GRU cell's, with its
// ops in its order: r and z from the summed gates, n = tanh(i_n + r * h_n),
// h' = (h - n) * z + n.
// With bf16 GRUs where the CPU has AVX512-BF16, the same frame runs through
// weights packed in bfloat16 (packed_linear_bf16.h): only the products'
// operands rounded, the gates and state float32.
template <typename Linear>
struct PackedGruOf {
  std::vector<Linear> input_weights, hidden_weights;  // per layer: W_ih, W_hh
  int64_t hidden_size = 0;
};
using PackedGru = PackedGruOf<PackedLinear>;
using PackedGruBf16 = PackedGruOf<PackedLinearBf16>;

// Whether `w` can be packed: float32, CPU, contiguous.
bool Packable(const torch::Tensor& w) {
  return w.device().is_cpu() && w.scalar_type() == torch::kFloat32 && w.is_contiguous();
}

template <typename Linear = PackedLinear>
Linear PackLinear(const torch::Tensor& weight, const torch::Tensor& bias) {
  return Linear(weight.data_ptr<float>(), bias.defined() ? bias.data_ptr<float>() : nullptr,
                static_cast<int>(weight.size(0)), static_cast<int>(weight.size(1)));
}

template <typename Linear>
PackedGruOf<Linear> PackGru(const torch::nn::GRU& gru) {
  // all_weights(): per layer weight_ih, weight_hh, bias_ih, bias_hh (MakeGru: biased).
  const std::vector<torch::Tensor> weights = gru->all_weights();
  PackedGruOf<Linear> packed;
  packed.hidden_size = gru->options.hidden_size();
  for (size_t l = 0; 4 * l + 3 < weights.size(); ++l) {
    packed.input_weights.push_back(PackLinear<Linear>(weights[4 * l], weights[4 * l + 2]));
    packed.hidden_weights.push_back(PackLinear<Linear>(weights[4 * l + 1], weights[4 * l + 3]));
  }
  return packed;
}

template <typename Linear>
std::tuple<torch::Tensor, torch::Tensor> PackedGruFrame(const PackedGruOf<Linear>& gru,
                                                        const torch::Tensor& input,
                                                        const torch::Tensor& hidden) {
  const int64_t batch = input.size(0), hidden_size = gru.hidden_size;
  const int64_t layers = static_cast<int64_t>(gru.input_weights.size());
  torch::Tensor x = input.reshape({batch, -1}).contiguous();
  const torch::Tensor h_all = hidden.contiguous();
  const int64_t gates = 3 * hidden_size;  // r, z, n
  torch::Tensor next = torch::empty({layers, batch, hidden_size}, input.options());
  torch::Tensor i_gates = torch::empty({batch, gates}, input.options());
  torch::Tensor h_gates = torch::empty_like(i_gates);
  float* const i_data = i_gates.data_ptr<float>();
  float* const h_data = h_gates.data_ptr<float>();
  for (int64_t l = 0; l < layers; ++l) {
    const torch::Tensor h = h_all.select(0, l);
    const float* const h_in = h.data_ptr<float>();
    torch::Tensor out = next.select(0, l);
    float* const h_out = out.data_ptr<float>();
    gru.input_weights[l].Apply(x.data_ptr<float>(), batch, x.size(1), i_data, gates);
    gru.hidden_weights[l].Apply(h_in, batch, hidden_size, h_data, gates);
    // Plain loops for the sums and products (each one rounding, as torch's
    // ops), torch's vectorised sigmoid and tanh over whole gate blocks: two
    // LibTorch ops a layer instead of eight.
    for (int64_t b = 0; b < batch; ++b) {
      for (int64_t j = 0; j < 2 * hidden_size; ++j) h_data[b * gates + j] += i_data[b * gates + j];
    }
    h_gates.narrow(1, 0, 2 * hidden_size).sigmoid_();  // r, z
    for (int64_t b = 0; b < batch; ++b) {
      const float* r = h_data + b * gates;
      const float* h_n = h_data + b * gates + 2 * hidden_size;
      float* i_n = i_data + b * gates + 2 * hidden_size;
      for (int64_t j = 0; j < hidden_size; ++j) i_n[j] += h_n[j] * r[j];
    }
    i_gates.narrow(1, 2 * hidden_size, hidden_size).tanh_();  // n
    for (int64_t b = 0; b < batch; ++b) {
      const float* z = h_data + b * gates + hidden_size;
      const float* n = i_data + b * gates + 2 * hidden_size;
      for (int64_t j = 0; j < hidden_size; ++j) {
        const int64_t k = b * hidden_size + j;
        h_out[k] = (h_in[k] - n[j]) * z[j] + n[j];
      }
    }
    x = out;
  }
  return {x.unsqueeze(1), next};
}

// `head`(h) for h (B, H): through `packed` when given, else the Linear.
torch::Tensor ApplyHead(torch::nn::Linear& head, const PackedLinear* packed,
                        const torch::Tensor& h) {
  if (packed == nullptr) return head->forward(h);
  const torch::Tensor in = h.contiguous();
  torch::Tensor out = torch::empty({in.size(0), packed->outputs()}, in.options());
  packed->Apply(in.data_ptr<float>(), in.size(0), in.size(1), out.data_ptr<float>(),
                packed->outputs());
  return out;
}

// The residual variant's rotations, root velocity and height (and the
// velocity normalised, for the next frame's input) from its heads' outputs:
// DecodeFrame's LibTorch arithmetic below (what training differentiates) as
// loops over each stream's numbers, for inference on the CPU (PackedFor's
// conditions), where those ~35 ops on a few numbers each cost as much as the
// GRUs' products at the server's batches. The same formulas in the same order,
// std::tanh and std::sqrt where torch has its vectorised ones: equal to the ops
// up to float32 rounding (BodyTermsTest.ResidualInferenceOnTheCpuStepsAsTorchsOpsToRounding).
struct ResidualHeadInputs {
  const torch::Tensor& raw_q;           // (B, 22, 4) the rotation head's output
  const torch::Tensor& root;            // (B, 5) the root head's output
  const torch::Tensor& x_raw;           // (B, 70)
  const torch::Tensor& copy_rotations;  // (B, 22, 4)
  const Conditioning& cond;
  const torch::Tensor& correction_mask;  // (22, 1) or undefined
  const torch::Tensor& pose_std;
  const torch::Tensor& velocity_mean;
  const torch::Tensor& velocity_std;
  bool height_head;  // the root head's height term is served
};
struct ResidualHeadOutputs {
  torch::Tensor rotations, velocity, height, v_norm;
};

ResidualHeadOutputs ResidualHeadsOnCpu(const ResidualHeadInputs& in) {
  const int64_t batch = in.raw_q.size(0);
  const auto rows = [](const torch::Tensor& t) { return t.defined() ? t.contiguous() : t; };
  const auto data = [](const torch::Tensor& t) -> const float* {
    return t.defined() ? t.data_ptr<float>() : nullptr;
  };
  const torch::Tensor raw_q = rows(in.raw_q), root = rows(in.root), x = rows(in.x_raw),
                      copy = rows(in.copy_rotations), ratio = rows(in.cond.ratio),
                      source_hips = rows(in.cond.source_hips),
                      target_hips = rows(in.cond.target_hips),
                      root_scale = rows(in.cond.root_scale),
                      weight = rows(in.cond.correction_weight), mask = rows(in.correction_mask),
                      v_mean = rows(in.velocity_mean), v_std = rows(in.velocity_std);
  const torch::TensorOptions options = raw_q.options();
  ResidualHeadOutputs out{
      torch::empty({batch, kJ, 4}, options), torch::empty({batch, kVelocityFeatureSize}, options),
      torch::empty({batch}, options), torch::empty({batch, kVelocityFeatureSize}, options)};
  const float *rq = data(raw_q), *rt = data(root), *xr = data(x), *cq = data(copy),
              *ra = data(ratio), *sh = data(source_hips), *th = data(target_hips),
              *rs = data(root_scale), *cw = data(weight), *mk = data(mask), *vm = data(v_mean),
              *vs = data(v_std);
  float *q_out = out.rotations.data_ptr<float>(), *v_out = out.velocity.data_ptr<float>(),
        *h_out = out.height.data_ptr<float>(), *n_out = out.v_norm.data_ptr<float>();
  const float height_std = in.pose_std[kRootHeightIndex].item<float>();
  const float half_tangent = static_cast<float>(kMaxResidualHalfTangent);
  const float velocity_scale = static_cast<float>(kMaxVelocityScale);
  for (int64_t b = 0; b < batch; ++b) {
    for (int j = 0; j < kJ; ++j) {
      const float* r = rq + (b * kJ + j) * 4;
      float c[4] = {1.f, 0.f, 0.f, 0.f};  // the correction (1, axis), then normalised
      for (int k = 1; k < 4; ++k) {
        c[k] = half_tangent * std::tanh(r[k]);
        if (mk != nullptr) c[k] = c[k] * mk[j];
        if (cw != nullptr) c[k] = c[k] * cw[b];
      }
      const float c_norm = std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2] + c[3] * c[3]);
      for (float& v : c) v = v / c_norm;
      const float* p = cq + (b * kJ + j) * 4;  // copy's rotation, times c (Hamilton)
      const float q[4] = {p[0] * c[0] - p[1] * c[1] - p[2] * c[2] - p[3] * c[3],
                          p[0] * c[1] + p[1] * c[0] + p[2] * c[3] - p[3] * c[2],
                          p[0] * c[2] - p[1] * c[3] + p[2] * c[0] + p[3] * c[1],
                          p[0] * c[3] + p[1] * c[2] - p[2] * c[1] + p[3] * c[0]};
      const float q_norm =
          std::max(std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]), 1e-8f);
      for (int k = 0; k < 4; ++k) q_out[(b * kJ + j) * 4 + k] = q[k] / q_norm;
    }
    const float* v_source = xr + b * kFrameFeatureSize + kPoseFeatureSize;
    const float* head = rt + b * kRootOutputs;
    const float v_copy[4] = {v_source[0] * ra[b], v_source[1] * ra[b], v_source[2] * ra[b],
                             v_source[3]};
    float* velocity = v_out + b * kVelocityFeatureSize;
    float vertical = ra[b];
    if (rs != nullptr) {
      const float factor[4] = {rs[2 * b], rs[2 * b + 1], rs[2 * b], 1.f};
      for (int k = 0; k < 4; ++k) velocity[k] = v_copy[k] * factor[k];
      vertical = vertical * rs[2 * b + 1];
    } else {
      for (int k = 0; k < 4; ++k) {
        float correction = velocity_scale * std::tanh(head[k]);
        if (cw != nullptr) correction = correction * cw[b];
        velocity[k] = v_copy[k] * (1.f + correction);
      }
    }
    float height = th[b] + vertical * (xr[b * kFrameFeatureSize + kRootHeightIndex] - sh[b]);
    if (in.height_head) {
      float term = height_std * head[kVelocityFeatureSize];
      if (cw != nullptr) term = term * cw[b];
      height = height + term;
    }
    h_out[b] = height;
    for (int k = 0; k < 4; ++k) n_out[b * 4 + k] = (velocity[k] - vm[k]) / vs[k];
  }
  return out;
}

// One call of a GRU, float32 in and out: when `bf16`, through `packed_bf16`
// when given (one frame, CPU inference), else of its bfloat16 copy (input and
// state cast to bf16, outputs back); else of `gru` itself, through `packed`
// when given (one frame, float32, CPU inference).
std::tuple<torch::Tensor, torch::Tensor> RunGru(torch::nn::GRU& gru, torch::nn::GRU& bf16_copy,
                                                bool bf16, const torch::Tensor& input,
                                                const torch::Tensor& hidden,
                                                const PackedGru* packed = nullptr,
                                                const PackedGruBf16* packed_bf16 = nullptr) {
  if (!bf16) {
    if (packed != nullptr) return PackedGruFrame(*packed, input, hidden);
    return gru->forward(input, hidden);
  }
  if (packed_bf16 != nullptr) return PackedGruFrame(*packed_bf16, input, hidden);
  auto [out, h] = bf16_copy->forward(input.to(torch::kBFloat16), hidden.to(torch::kBFloat16));
  return {out.to(torch::kFloat32), h.to(torch::kFloat32)};
}

torch::nn::GRU MakeGru(int input_size, const NetworkConfig& config) {
  return torch::nn::GRU(torch::nn::GRUOptions(input_size, config.hidden_size)
                            .num_layers(config.layers)
                            .dropout(config.layers > 1 ? config.dropout : 0.0)
                            .batch_first(true));
}

}  // namespace

namespace {

// Rows along `dim`: a stream's own CPU rows (contiguous float32, size 1 in
// `dim`, one shape) with a memcpy each (batch_gather.h: no LibTorch op per
// stream); anything else (views, a GPU) with torch::cat. The same numbers.
torch::Tensor StackRows(const std::vector<const torch::Tensor*>& rows, int64_t dim) {
  if (GatherableRows(rows, dim)) return GatherRows(rows, dim);
  std::vector<torch::Tensor> parts;
  parts.reserve(rows.size());
  for (const torch::Tensor* row : rows) parts.push_back(*row);
  return torch::cat(parts, dim);
}

}  // namespace

RecurrentState StackStates(const std::vector<RecurrentState>& states) {
  TORCH_CHECK(!states.empty(), "StackStates: no states");
  std::vector<const torch::Tensor*> rows(states.size());
  auto stack = [&](torch::Tensor RecurrentState::*field, int64_t dim) {
    for (size_t i = 0; i < states.size(); ++i) rows[i] = &(states[i].*field);
    return StackRows(rows, dim);
  };
  return {stack(&RecurrentState::encoder_hidden, 1), stack(&RecurrentState::decoder_hidden, 1),
          stack(&RecurrentState::previous_output, 0)};
}

Conditioning StackConditionings(const std::vector<const Conditioning*>& rows) {
  TORCH_CHECK(!rows.empty(), "StackConditionings: no rows");
  if (rows.size() == 1) return *rows.front();
  std::vector<const torch::Tensor*> parts(rows.size());
  auto stack = [&](torch::Tensor Conditioning::*field) {
    for (size_t i = 0; i < rows.size(); ++i) parts[i] = &(rows[i]->*field);
    // Every row of one model has the same fields defined.
    return parts.front()->defined() ? StackRows(parts, 0) : torch::Tensor();
  };
  Conditioning stacked;
  for (torch::Tensor Conditioning::*field : kConditioningFields) stacked.*field = stack(field);
  return stacked;
}

torch::Tensor SkeletonRow(const std::vector<float>& s) {
  TORCH_CHECK(s.size() == static_cast<size_t>(kPoseFeatureSize), "SkeletonRow: ", kPoseFeatureSize,
              " floats expected, got ", s.size());
  return torch::from_blob(const_cast<float*>(s.data()), {1, kPoseFeatureSize}, torch::kFloat32)
      .clone();
}

NknNetwork::NknNetwork(const NetworkConfig& config, const Normalization& normalization)
    : config_(config) {
  const absl::Status config_status = config.Validate();
  TORCH_CHECK(config_status.ok(), "NknNetwork: ", std::string(config_status.message()));
  const absl::Status norm_status = normalization.Validate();
  TORCH_CHECK(norm_status.ok(), "NknNetwork: ", std::string(norm_status.message()));
  const int hidden = config.hidden_size;
  const bool residual = config.residual();
  encoder_ = register_module(
      "encoder", MakeGru(kFrameFeatureSize + (residual ? kCopyRotationSize : 0), config));
  decoder_ = register_module(
      "decoder", MakeGru(kFrameFeatureSize + hidden + kPoseFeatureSize * (residual ? 2 : 1), config));
  rotation_head_ = register_module("rotation_head", torch::nn::Linear(hidden, 4 * kJ));
  root_head_ = register_module("root_head", torch::nn::Linear(hidden, kRootOutputs));
  {
    torch::NoGradGuard no_grad;
    rotation_head_->weight.normal_(0.0, config.head_init_std);
    rotation_head_->bias.zero_();
    rotation_head_->bias.view({kJ, 4}).select(1, 0).fill_(1.0);  // identity quaternions
    root_head_->weight.normal_(0.0, config.head_init_std);
    root_head_->bias.zero_();
  }
  if (config.root_scale_from_skeletons) {
    root_scale_head_ =
        register_module("root_scale_head", torch::nn::Linear(2 * kPoseFeatureSize, 2));
    torch::NoGradGuard no_grad;
    root_scale_head_->weight.normal_(0.0, config.head_init_std);
    root_scale_head_->bias.zero_();
  } else if (config.root_scale_from_body_ratios) {
    // No bias: the factor is 1 between bodies of the same proportions.
    root_scale_head_ = register_module(
        "root_scale_head",
        torch::nn::Linear(torch::nn::LinearOptions(kBodyRatioCount, 2).bias(false)));
    torch::NoGradGuard no_grad;
    root_scale_head_->weight.normal_(0.0, config.head_init_std);
  }
  pose_mean_ = register_buffer("pose_mean", ToTensor(normalization.pose_mean));
  pose_std_ = register_buffer("pose_std", ToTensor(normalization.pose_std));
  velocity_mean_ = register_buffer("velocity_mean", ToTensor(normalization.velocity_mean));
  velocity_std_ = register_buffer("velocity_std", ToTensor(normalization.velocity_std));
  if (!config.corrected_joints.empty()) {
    // Not a buffer: it follows from the config (saved in the manifest), and
    // checkpoints without it keep loading.
    correction_mask_ = torch::zeros({kJ, 1});
    for (const std::string& joint : config.corrected_joints) {
      correction_mask_[CanonicalIndex(joint)] = 1.0;
    }
  }
}

void NknNetwork::SetRecurrentPrecision(Precision precision, int64_t bf16_from_batch) {
  recurrent_precision_ = precision;
  encoder_bf16_ = decoder_bf16_ = nullptr;
  bf16_from_batch_ = kBf16Never;
  {
    // The packing holds bf16 GRUs or not by the precision: pack again.
    std::lock_guard<std::mutex> lock(packed_mutex_);
    packed_ = nullptr;
    bf16_kernel_ = PackedLinearBf16::Supported();
  }
  if (precision != Precision::kBFloat16) return;
  const auto bf16_copy = [](const torch::nn::GRU& gru) {
    auto copy = std::dynamic_pointer_cast<torch::nn::GRUImpl>(gru->clone());
    copy->to(torch::kBFloat16);
    return torch::nn::GRU(copy);
  };
  encoder_bf16_ = bf16_copy(encoder_);
  decoder_bf16_ = bf16_copy(decoder_);
  bf16_from_batch_ = bf16_from_batch == kMeasureBf16FromBatch
                         ? MeasureBf16FromBatch()
                         : std::max<int64_t>(1, bf16_from_batch);
}

Normalization NknNetwork::normalization() const {
  auto to_vector = [](const torch::Tensor& t) {
    const torch::Tensor cpu = t.detach().to(torch::kCPU, torch::kFloat64).contiguous();
    return std::vector<double>(cpu.data_ptr<double>(), cpu.data_ptr<double>() + cpu.numel());
  };
  Normalization n;
  n.pose_mean = to_vector(pose_mean_);
  n.pose_std = to_vector(pose_std_);
  n.velocity_mean = to_vector(velocity_mean_);
  n.velocity_std = to_vector(velocity_std_);
  return n;
}

torch::Tensor NknNetwork::NormalizePose(const torch::Tensor& p) const {
  return (p - pose_mean_) / pose_std_;
}

torch::Tensor NknNetwork::NormalizeFrames(const torch::Tensor& x) const {
  return torch::cat(
      {NormalizePose(x.narrow(-1, 0, kPoseFeatureSize)),
       (x.narrow(-1, kPoseFeatureSize, kVelocityFeatureSize) - velocity_mean_) / velocity_std_},
      -1);
}

RecurrentState NknNetwork::InitialState(int64_t batch) const {
  const torch::TensorOptions options = pose_mean_.options();
  const int64_t layers = config_.layers, hidden = config_.hidden_size;
  return {torch::zeros({layers, batch, hidden}, options),
          torch::zeros({layers, batch, hidden}, options),
          torch::zeros({batch, kFrameFeatureSize}, options)};
}

Conditioning NknNetwork::Condition(const torch::Tensor& s_source,
                                   const torch::Tensor& s_target) const {
  Conditioning cond;
  cond.s_target_raw = s_target;
  cond.s_target_norm = NormalizePose(s_target);
  if (config_.residual()) {
    cond.s_source_norm = NormalizePose(s_source);
    const RootPlacementTensors source = RestRootPlacement(s_source);
    const RootPlacementTensors target = RestRootPlacement(s_target);
    cond.ratio = (target.hips_height - target.ground) /
                 (source.hips_height - source.ground).clamp_min(1e-6);
    cond.source_hips = source.hips_height;
    cond.target_hips = target.hips_height;
    if (config_.root_scale_from_skeletons) {
      // F::linear: Condition is const and Linear::forward is not.
      const torch::Tensor skeletons = torch::cat({cond.s_source_norm, cond.s_target_norm}, -1);
      cond.root_scale = 1.0 + kMaxVelocityScale *
                                  torch::tanh(torch::nn::functional::linear(
                                      skeletons, root_scale_head_->weight, root_scale_head_->bias));
    }
    const bool trust_region = config_.trust().has_value();
    if (config_.root_scale_from_body_ratios || config_.same_body_width > 0.0 || trust_region) {
      ConditionOnBodies(s_source, s_target, &cond);
      if (config_.root_scale_from_skeletons) {
        cond.root_scale = 1.0 + (cond.root_scale - 1.0) * cond.correction_weight.unsqueeze(1);
      }
    }
    if (cond.root_scale.defined() && !config_.serve_root_scale && !is_training()) {
      cond.root_scale = torch::ones_like(cond.root_scale);  // copy's root rule when served
    }
  }
  return cond;
}

void NknNetwork::ConditionOnBodies(const torch::Tensor& s_source, const torch::Tensor& s_target,
                                   Conditioning* cond) const {
  // A handful of numbers per stream, on the CPU (the skeletons are inputs: no
  // gradient flows into them).
  const torch::Tensor source = s_source.detach().to(torch::kCPU, torch::kFloat).contiguous();
  const torch::Tensor target = s_target.detach().to(torch::kCPU, torch::kFloat).contiguous();
  const int64_t batch = source.size(0);
  std::vector<float> difference(batch * kBodyRatioCount), weight(batch);
  const double width2 = config_.same_body_width * config_.same_body_width;
  const std::optional<TrustRegion> region = config_.trust();
  for (int64_t b = 0; b < batch; ++b) {
    absl::StatusOr<BodyRatios> rs =
        BodyRatiosFromSkeletonVector(source.data_ptr<float>() + b * kPoseFeatureSize);
    absl::StatusOr<BodyRatios> rt =
        BodyRatiosFromSkeletonVector(target.data_ptr<float>() + b * kPoseFeatureSize);
    for (const absl::Status& status : {rs.status(), rt.status()}) {
      TORCH_CHECK(status.ok(), "NknNetwork: ", std::string(status.message()));
    }
    // TrustOfPair's rule on the ratios just computed (it would compute them again).
    const double trust = region ? std::min(region->Trust(*rs), region->Trust(*rt)) : 1.0;
    double distance2 = 0.0;
    for (int i = 0; i < kBodyRatioCount; ++i) {
      const double d = (*rt)[i] - (*rs)[i];
      difference[b * kBodyRatioCount + i] = static_cast<float>(d);
      distance2 += d * d;
    }
    const double gate = width2 > 0.0 ? distance2 / (distance2 + width2) : 1.0;
    weight[b] = static_cast<float>(gate * trust);
  }
  const torch::TensorOptions options = s_target.options();
  auto to_tensor = [&](std::vector<float>& values, std::vector<int64_t> shape) {
    return torch::from_blob(values.data(), shape, torch::kFloat).to(options, /*non_blocking=*/false,
                                                                    /*copy=*/true);
  };
  cond->correction_weight = to_tensor(weight, {batch});
  if (config_.root_scale_from_body_ratios) {
    // log k = b tanh(W d / b), times the weight: bounded, 0 for d = 0.
    const double bound = config_.root_scale_bound;
    const torch::Tensor log_scale =
        bound * torch::tanh(torch::nn::functional::linear(
                                to_tensor(difference, {batch, kBodyRatioCount}),
                                root_scale_head_->weight) /
                            bound) *
        cond->correction_weight.unsqueeze(1);
    cond->root_scale = torch::exp(log_scale);
  }
}

torch::Tensor NknNetwork::EncoderInput(const torch::Tensor& x_norm,
                                       const torch::Tensor& copy_rotations) const {
  if (!config_.residual()) return x_norm;
  return torch::cat({x_norm, copy_rotations.flatten(-2)}, -1);
}

struct NknNetwork::PackedWeights {
  PackedGru encoder, decoder;
  PackedLinear rotation_head, root_head;
  // The GRUs in bfloat16 where they run so (bf16 precision, an AVX512-BF16 CPU).
  std::optional<PackedGruBf16> encoder_bf16, decoder_bf16;
  // Each packed tensor's storage and version counter when packed: a load, an
  // optimiser step or a move changes one of them, and the packing is redone.
  std::vector<std::pair<const void*, int64_t>> packed_from;
};

std::shared_ptr<const NknNetwork::PackedWeights> NknNetwork::PackedFor(const torch::Tensor& frame) {
  if (is_training() || torch::GradMode::is_enabled() || !frame.device().is_cpu() ||
      frame.scalar_type() != torch::kFloat32 || frame.dim() != 2) {
    return nullptr;
  }
  std::vector<torch::Tensor> weights = encoder_->all_weights();
  for (const torch::Tensor& w : decoder_->all_weights()) weights.push_back(w);
  for (const torch::nn::Linear& head : {rotation_head_, root_head_}) {
    weights.push_back(head->weight);
    weights.push_back(head->bias);
  }
  std::vector<std::pair<const void*, int64_t>> keys;
  keys.reserve(weights.size());
  for (const torch::Tensor& w : weights) keys.emplace_back(w.data_ptr(), w._version());
  std::lock_guard<std::mutex> lock(packed_mutex_);
  if (packed_ != nullptr && packed_->packed_from == keys) return packed_;
  if (!std::all_of(weights.begin(), weights.end(), Packable)) return nullptr;
  auto packed = std::make_shared<PackedWeights>(
      PackedWeights{PackGru<PackedLinear>(encoder_), PackGru<PackedLinear>(decoder_),
                    PackLinear(rotation_head_->weight, rotation_head_->bias),
                    PackLinear(root_head_->weight, root_head_->bias), std::nullopt, std::nullopt,
                    std::move(keys)});
  if (recurrent_precision_ == Precision::kBFloat16 && bf16_kernel_) {
    packed->encoder_bf16 = PackGru<PackedLinearBf16>(encoder_);
    packed->decoder_bf16 = PackGru<PackedLinearBf16>(decoder_);
  }
  packed_ = std::move(packed);
  return packed_;
}

int64_t NknNetwork::MeasureBf16FromBatch() {
  // The step's other work is the same on both paths, so the encoder's GRU
  // decides. One path for every batch, not a switch at the crossover: for a
  // paper-size network switching made the steps at 48 streams 50 % slower
  // (the packed float32 weights, 24 MB, and the bf16 copies, 12 MB, evicting
  // each other from the cache as small and large batches alternate;
  // docs/BENCHMARKS.md). So bf16 throughout when it pays by a batch of
  // kServingBatch (a live server's batches are mostly larger), else never.
  constexpr int64_t kServingBatch = 16;
  constexpr int64_t kLargestBatch = 2 * kServingBatch;
  constexpr int kRuns = 3;  // the fastest of three, after one to warm up
  torch::NoGradGuard no_grad;
  // As the inference thread runs it (--torch-threads 1, the server's default).
  const int threads = at::get_num_threads();
  at::set_num_threads(1);
  const auto cpu_seconds = [](const auto& call) {
    double best = std::numeric_limits<double>::infinity();
    for (int run = 0; run <= kRuns; ++run) {
      timespec start{}, end{};
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &start);
      call();
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &end);
      const double seconds = (end.tv_sec - start.tv_sec) + 1e-9 * (end.tv_nsec - start.tv_nsec);
      if (run > 0) best = std::min(best, seconds);
    }
    return best;
  };
  const torch::TensorOptions options = pose_mean_.options();
  const int64_t inputs = encoder_->options.input_size();
  const auto frame_of = [&](int64_t batch) {
    return std::make_pair(torch::randn({batch, inputs}, options),
                          torch::zeros({config_.layers, batch, config_.hidden_size}, options));
  };
  {
    // Which bf16: the packed kernel unless LibTorch's GRU (oneDNN, AMX where
    // the CPU has it) is faster at the serving batch.
    // Named references, not a structured binding: C++17 lambdas cannot capture one (clang).
    const auto frame = frame_of(kServingBatch);
    const torch::Tensor& x = frame.first;
    const torch::Tensor& hidden = frame.second;
    const std::shared_ptr<const PackedWeights> packed = PackedFor(x);
    if (packed != nullptr && packed->encoder_bf16) {
      const torch::Tensor step_input = x.unsqueeze(1);
      const double kernel =
          cpu_seconds([&] { PackedGruFrame(*packed->encoder_bf16, step_input, hidden); });
      const double libtorch =
          cpu_seconds([&] { RunGru(encoder_, encoder_bf16_, /*bf16=*/true, step_input, hidden); });
      if (libtorch < kernel) {
        std::lock_guard<std::mutex> lock(packed_mutex_);
        bf16_kernel_ = false;
        packed_ = nullptr;  // packed again without it
      }
    }
  }
  int64_t from = kBf16Never;
  int wins = 0;
  for (int64_t batch = 1; batch <= kLargestBatch && wins < 2; batch *= 2) {
    const auto frame = frame_of(batch);
    const torch::Tensor& x = frame.first;
    const torch::Tensor& hidden = frame.second;
    const std::shared_ptr<const PackedWeights> packed = PackedFor(x);
    if (packed == nullptr) {  // no float32 fast path here (a GPU, training): bf16 throughout
      from = 1;
      break;
    }
    const torch::Tensor step_input = x.unsqueeze(1);
    const double fp32 = cpu_seconds([&] { PackedGruFrame(packed->encoder, step_input, hidden); });
    const PackedGruBf16* packed_bf16 = packed->encoder_bf16 ? &*packed->encoder_bf16 : nullptr;
    const double bf16 = cpu_seconds([&] {
      RunGru(encoder_, encoder_bf16_, /*bf16=*/true, step_input, hidden, nullptr, packed_bf16);
    });
    if (bf16 < fp32) {
      if (wins++ == 0) from = batch;
    } else {
      from = kBf16Never;
      wins = 0;
    }
  }
  at::set_num_threads(threads);
  return from <= kServingBatch ? 1 : kBf16Never;
}

NknNetwork::Frame NknNetwork::DecodeFrame(const torch::Tensor& encoder_top, const FrameInput& in,
                                          const Conditioning& cond,
                                          const torch::Tensor& previous_output,
                                          torch::Tensor* decoder_hidden,
                                          const PackedWeights* packed) {
  const int64_t batch = encoder_top.size(0);
  const bool residual = config_.residual();
  std::vector<torch::Tensor> parts = {previous_output, encoder_top, cond.s_target_norm};
  if (residual) parts.push_back(cond.s_source_norm);
  const torch::Tensor input = torch::cat(parts, -1).unsqueeze(1);
  const bool bf16 = Bf16At(batch);
  auto [out, hidden] =
      RunGru(decoder_, decoder_bf16_, bf16, input, *decoder_hidden,
             packed != nullptr ? &packed->decoder : nullptr,
             packed != nullptr && packed->decoder_bf16 ? &*packed->decoder_bf16 : nullptr);
  *decoder_hidden = hidden;
  const torch::Tensor h = out.squeeze(1);  // (B, H)
  Frame f;
  const torch::Tensor raw_q =
      ApplyHead(rotation_head_, packed != nullptr ? &packed->rotation_head : nullptr, h)
          .view({batch, kJ, 4});
  const torch::Tensor root =
      ApplyHead(root_head_, packed != nullptr ? &packed->root_head : nullptr, h);  // (B, 5)
  torch::Tensor v_norm;
  if (residual && packed != nullptr) {
    ResidualHeadOutputs heads =
        ResidualHeadsOnCpu({raw_q, root, in.x_raw, in.copy_rotations, cond, correction_mask_,
                            pose_std_, velocity_mean_, velocity_std_,
                            config_.root_height_head && config_.serve_root_height_head});
    f.rotations = std::move(heads.rotations);
    f.velocity = std::move(heads.velocity);
    f.height = std::move(heads.height);
    v_norm = std::move(heads.v_norm);
  } else {
    torch::Tensor q;
    if (residual) {
      // A bounded correction (at most ~62 degrees per joint): a pose far from the
      // training data (lying down, an odd facing) cannot be turned into garbage.
      torch::Tensor axis = kMaxResidualHalfTangent * torch::tanh(raw_q.narrow(-1, 1, 3));
      if (correction_mask_.defined()) axis = axis * correction_mask_.to(axis.options());
      if (cond.correction_weight.defined())
        axis = axis * cond.correction_weight.view({batch, 1, 1});
      torch::Tensor correction = torch::cat({torch::ones_like(axis.narrow(-1, 0, 1)), axis}, -1);
      correction = correction / correction.norm(2, -1, /*keepdim=*/true);
      q = QuaternionMultiply(in.copy_rotations, correction);
      q = q / q.norm(2, -1, /*keepdim=*/true).clamp_min(1e-8);
    } else {
      q = raw_q / raw_q.norm(2, -1, /*keepdim=*/true).clamp_min(1e-8);
    }
    f.rotations = q;
    const torch::Tensor head_velocity = root.narrow(1, 0, kVelocityFeatureSize);
    const torch::Tensor head_height =
        pose_std_[kRootHeightIndex] * root.select(1, kVelocityFeatureSize);
    if (residual) {
      const torch::Tensor v_source = in.x_raw.narrow(1, kPoseFeatureSize, kVelocityFeatureSize);
      const torch::Tensor v_copy = torch::cat(
          {v_source.narrow(1, 0, 3) * cond.ratio.unsqueeze(1), v_source.narrow(1, 3, 1)}, 1);
      // Copy places the root height at target_hips + ratio (h - source_hips)
      // (the same as its rule over the grounds, by the definition of ratio).
      torch::Tensor vertical = cond.ratio;
      if (cond.root_scale.defined()) {
        // Copy's travel times the pair's factors: x, z horizontal; y vertical;
        // the facing rate as it is. The vertical factor also scales the height's
        // excursion from the rest hip height.
        const torch::Tensor h = cond.root_scale.select(1, 0).unsqueeze(1);
        const torch::Tensor v = cond.root_scale.select(1, 1).unsqueeze(1);
        f.velocity = v_copy * torch::cat({h, v, h, torch::ones_like(h)}, 1);
        vertical = vertical * cond.root_scale.select(1, 1);
      } else {
        // A relative correction: a standing source stays put (an additive one
        // integrates into drift over a long clip).
        torch::Tensor correction = kMaxVelocityScale * torch::tanh(head_velocity);
        if (cond.correction_weight.defined())
          correction = correction * cond.correction_weight.unsqueeze(1);
        f.velocity = v_copy * (1.0 + correction);
      }
      f.height =
          cond.target_hips + vertical * (in.x_raw.select(1, kRootHeightIndex) - cond.source_hips);
      if (config_.root_height_head && (is_training() || config_.serve_root_height_head)) {
        f.height =
            f.height +
            (cond.correction_weight.defined() ? head_height * cond.correction_weight : head_height);
      }
      v_norm = (f.velocity - velocity_mean_) / velocity_std_;
    } else {
      f.velocity = velocity_mean_ + velocity_std_ * head_velocity;
      v_norm = head_velocity;
      f.height = cond.s_target_raw.select(1, kRootHeightIndex) + head_height;
    }
  }
  f.positions = ForwardKinematicsLayer(f.rotations.unsqueeze(1),
                                       cond.s_target_raw.view({batch, kJ, 3}),
                                       f.height.unsqueeze(1))
                    .squeeze(1);  // (B, J, 3)
  f.x_hat = torch::cat({NormalizePose(f.positions.reshape({batch, kPoseFeatureSize})), v_norm}, -1);
  return f;
}

NknNetwork::Frame NknNetwork::StepFrame(const FrameInput& in, const Conditioning& cond,
                                        RecurrentState* state, const torch::Tensor& encoder_top) {
  torch::Tensor top = encoder_top;
  // The packed path, float32 or bf16 by the batch; none (not even looked
  // up) where a bf16 batch has no bf16 kernel: LibTorch's bf16 copies run,
  // and torch's heads.
  const bool bf16 = Bf16At(in.x_norm.size(0));
  const std::shared_ptr<const PackedWeights> packed =
      bf16 && !bf16_through_kernel() ? nullptr : PackedFor(in.x_norm);
  if (!top.defined()) {
    // GRU wants contiguous hidden states; stacked or sliced states may be views.
    auto [encoder_out, encoder_hidden] = RunGru(
        encoder_, encoder_bf16_, bf16, EncoderInput(in.x_norm, in.copy_rotations).unsqueeze(1),
        state->encoder_hidden.contiguous(), packed != nullptr ? &packed->encoder : nullptr,
        packed != nullptr && packed->encoder_bf16 ? &*packed->encoder_bf16 : nullptr);
    state->encoder_hidden = encoder_hidden;
    top = encoder_out.squeeze(1);
  }
  torch::Tensor decoder_hidden = state->decoder_hidden.contiguous();
  Frame f = DecodeFrame(top, in, cond, state->previous_output, &decoder_hidden, packed.get());
  state->decoder_hidden = decoder_hidden;
  state->previous_output = f.x_hat;
  return f;
}

NknOutput NknNetwork::Forward(const torch::Tensor& x, const torch::Tensor& s_source,
                              const torch::Tensor& s_target, EncoderPass encoder_pass,
                              const torch::Tensor& copy_rotations) {
  TORCH_CHECK(x.dim() == 3 && x.size(2) == kFrameFeatureSize,
              "NknNetwork::Forward: x must be (B, T, 70), got ", x.sizes());
  const int64_t batch = x.size(0), frames = x.size(1);
  TORCH_CHECK(
      s_source.dim() == 2 && s_source.size(0) == batch && s_source.size(1) == kPoseFeatureSize,
      "NknNetwork::Forward: s_source must be (B, 66) with B = ", batch, ", got ", s_source.sizes());
  TORCH_CHECK(
      s_target.dim() == 2 && s_target.size(0) == batch && s_target.size(1) == kPoseFeatureSize,
      "NknNetwork::Forward: s_target must be (B, 66) with B = ", batch, ", got ", s_target.sizes());
  if (config_.residual()) {
    TORCH_CHECK(copy_rotations.defined() && copy_rotations.dim() == 4 &&
                    copy_rotations.size(0) == batch && copy_rotations.size(1) == frames &&
                    copy_rotations.size(2) == kJ && copy_rotations.size(3) == 4,
                "NknNetwork::Forward: the residual variant needs copy_rotations (B, T, 22, 4) "
                "with B = ",
                batch, ", T = ", frames);
  }
  // kPerFrame: frame by frame through the same code as Step, so a clip and a
  // stream give the same numbers bit for bit.
  RecurrentState state = InitialState(batch);
  const torch::Tensor x_norm = NormalizeFrames(x);
  const Conditioning cond = Condition(s_source, s_target);
  torch::Tensor encoder_out;  // (B, T, H) for kWholeSequence
  if (encoder_pass == EncoderPass::kWholeSequence && frames > 0) {
    const bool bf16 = Bf16At(batch);
    std::tie(encoder_out, state.encoder_hidden) = RunGru(
        encoder_, encoder_bf16_, bf16, EncoderInput(x_norm, copy_rotations), state.encoder_hidden);
  }
  std::vector<torch::Tensor> positions, velocity, rotations, height;
  for (int64_t t = 0; t < frames; ++t) {
    FrameInput in{x.select(1, t), x_norm.select(1, t),
                  config_.residual() ? copy_rotations.select(1, t) : torch::Tensor()};
    Frame f = StepFrame(in, cond, &state,
                        encoder_out.defined() ? encoder_out.select(1, t) : torch::Tensor());
    positions.push_back(f.positions);
    velocity.push_back(f.velocity);
    rotations.push_back(f.rotations);
    height.push_back(f.height);
  }
  NknOutput output;
  if (frames > 0) {
    output.positions = torch::stack(positions, 1);
    output.velocity = torch::stack(velocity, 1);
    output.rotations = torch::stack(rotations, 1);
    output.height = torch::stack(height, 1);
  } else {
    const torch::TensorOptions options = pose_mean_.options();
    output.positions = torch::zeros({batch, 0, kJ, 3}, options);
    output.velocity = torch::zeros({batch, 0, kVelocityFeatureSize}, options);
    output.rotations = torch::zeros({batch, 0, kJ, 4}, options);
    output.height = torch::zeros({batch, 0}, options);
  }
  output.final_state = state;
  return output;
}

StepResult NknNetwork::Step(const torch::Tensor& x_t, const torch::Tensor& s_target,
                            const RecurrentState& state, const torch::Tensor& s_source,
                            const torch::Tensor& copy_rotations) {
  TORCH_CHECK(s_target.dim() == 2 && s_target.size(1) == kPoseFeatureSize,
              "NknNetwork::Step: s_target must be (B, 66), got ", s_target.sizes());
  if (config_.residual()) {
    TORCH_CHECK(s_source.defined() && s_source.sizes() == s_target.sizes(),
                "NknNetwork::Step: the residual variant needs s_source (B, 66) with B = ",
                s_target.size(0));
  }
  return Step(x_t, Condition(s_source, s_target), state, copy_rotations);
}

StepResult NknNetwork::Step(const torch::Tensor& x_t, const Conditioning& cond,
                            const RecurrentState& state, const torch::Tensor& copy_rotations) {
  TORCH_CHECK(x_t.dim() == 2 && x_t.size(1) == kFrameFeatureSize,
              "NknNetwork::Step: x_t must be (B, 70), got ", x_t.sizes());
  const int64_t batch = x_t.size(0);
  TORCH_CHECK(cond.batch() == batch, "NknNetwork::Step: the conditioning holds ", cond.batch(),
              " streams, x_t ", batch);
  if (config_.residual()) {
    TORCH_CHECK(cond.s_source_norm.defined(),
                "NknNetwork::Step: the residual variant's conditioning needs s_source");
    TORCH_CHECK(copy_rotations.defined() && copy_rotations.dim() == 3 &&
                    copy_rotations.size(0) == batch && copy_rotations.size(1) == kJ &&
                    copy_rotations.size(2) == 4,
                "NknNetwork::Step: the residual variant needs copy_rotations (B, 22, 4) with B = ",
                batch);
  }
  const int64_t layers = config_.layers, hidden = config_.hidden_size;
  for (const torch::Tensor* h : {&state.encoder_hidden, &state.decoder_hidden}) {
    TORCH_CHECK(
        h->dim() == 3 && h->size(0) == layers && h->size(1) == batch && h->size(2) == hidden,
        "NknNetwork::Step: hidden states must be (", layers, ", ", batch, ", ", hidden, "), got ",
        h->sizes());
  }
  TORCH_CHECK(state.previous_output.dim() == 2 && state.previous_output.size(0) == batch &&
                  state.previous_output.size(1) == kFrameFeatureSize,
              "NknNetwork::Step: previous_output must be (B, 70), got ",
              state.previous_output.sizes());
  RecurrentState next = state;
  FrameInput in{x_t, NormalizeFrames(x_t), copy_rotations};
  Frame f = StepFrame(in, cond, &next);
  StepResult result;
  result.positions = f.positions;
  result.velocity = f.velocity;
  result.rotations = f.rotations;
  result.height = f.height;
  result.state = std::move(next);
  return result;
}

}  // namespace retarget
