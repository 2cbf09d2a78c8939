// The NKN retargeting network (method.md, "Network"): an encoder GRU over the
// source features x_t, a decoder GRU run in lockstep, quaternion and root heads
// and the FK layer. One input frame in, one output frame out, so the same
// module serves whole clips (Forward) and live streams (Step) with the same
// numbers.
//
// Inputs are RAW features (model/core/features.h): x (.., 70) = [p_t (66),
// v_t (4)], s (.., 66). The module holds the normalisation statistics as
// buffers (pose_mean, pose_std, velocity_mean, velocity_std; saved with the
// module's parameters) and normalises inside.
//
// Per frame t:
//   h_enc_t = EncoderGRU(norm(x_t), h_enc_{t-1})
//   h_dec_t = DecoderGRU([x_hat_{t-1} (normalised, 70), h_enc_t top layer (H),
//                         norm(s_target) (66)], h_dec_{t-1}),   x_hat_0 = 0
//   q_hat_t = normalise_each_joint(W^p h_dec_t)                    (22 x 4)
//   r_t     = W^v h_dec_t                                          (5)
//   v_hat_t = velocity_mean + velocity_std * r_t[0..3]   (raw v_t convention)
//   height_t = s_target[root y] + pose_std[root y] * r_t[4]
//   p_hat_t = FK(q_hat_t, s_target offsets, height_t)
//   x_hat_t = [norm(p_hat_t), r_t[0..3]]  (what the next frame's decoder sees)
// Root height: the FK layer needs the root's height above the ground (the p_t
// root entry is (0, height, 0)) and v_t carries no absolute height, so the root
// head has a fifth output, read as a residual from the target's rest root
// height in units of the data's root-height std: a fresh network (head weights
// ~0) stands the target at its rest hip height.
// The "residual" variant (NetworkConfig::variant) also takes copy's rotations
// q_copy (model/core/copy_prior.h) and the source skeleton:
//   encoder input  [norm(x_t), q_copy_t (88)]
//   decoder input  [x_hat_{t-1}, h_enc_t top, norm(s_target), norm(s_source)]
//   q_hat_t  = normalise(q_copy_t * normalise(1, 0.6 tanh(W^p h_dec_t [x y z])))
//              (a correction of at most 62 degrees per joint; the head's w unused)
//   v_hat_t  = [ratio v_t[0..2], v_t[3]] * (1 + 0.5 tanh(r_t[0..3]))
//              (relative, so a standing source does not drift)
//   height_t = hips_tgt + ratio (x_t root height - hips_src) + pose_std[root y] * r_t[4]
// with copy's ratio ((hips - ground) of target over source) and rest hip
// heights from the skeleton vectors (RestRootPlacement), so zero head weights
// give copy's pose and root exactly. Options (NetworkConfig): corrected_joints
// zeroes the correction of the other joints; root_scale_from_skeletons replaces
// the (1 + 0.5 tanh r) velocity factor by per-pair factors (k_h, k_v, k_h, 1)
// and multiplies the height's ratio by k_v; root_scale_from_body_ratios makes
// the factors exp(b tanh(W d / b)) of the body-ratio difference d (zero between
// bodies of the same proportions); same_body_width and trust_region scale the
// rotation correction (and the trust region the log factors) toward copy:
// zero on a body of the source's own proportions, zero far outside the
// training bodies (NetworkConfig).
// Dropout (NetworkConfig::dropout) acts between stacked GRU layers in training
// mode only; call eval() for inference.
#pragma once

#include <array>
#include <limits>
#include <memory>
#include <mutex>
#include <vector>

#include <torch/nn/module.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/modules/rnn.h>
#include <torch/types.h>

#include "model/core/normalization.h"
#include "model/nn/network_config.h"
#include "model/nn/precision.h"

namespace retarget {

// The per-stream recurrent state between frames.
struct RecurrentState {
  torch::Tensor encoder_hidden;   // (layers, B, H)
  torch::Tensor decoder_hidden;   // (layers, B, H)
  torch::Tensor previous_output;  // (B, 70): normalised x_hat_{t-1}; zeros before frame 0
};

// Concatenates single- or multi-stream states along the batch (in order).
// Streams' own CPU rows (contiguous, batch of one: what RetargetStream keeps)
// are gathered with a memcpy each, anything else with torch::cat; the same
// numbers either way.
RecurrentState StackStates(const std::vector<RecurrentState>& states);

// What stays fixed over a stream: the skeletons and (residual) copy's root
// placement and body-ratio terms, one row per stream. NknNetwork::Condition
// computes it; a stream keeps its own and a batch stacks its streams'
// (StackConditionings), so a step does not recompute it every frame.
struct Conditioning {
  torch::Tensor s_target_raw, s_target_norm, s_source_norm;  // (B, 66)
  // (B), residual only: copy's hip-height ratio and the rest hip heights.
  torch::Tensor ratio, source_hips, target_hips;
  // (B, 2) horizontal and vertical travel factors (root_scale_from_skeletons
  // or root_scale_from_body_ratios).
  torch::Tensor root_scale;
  // (B): the factor of every correction (rotations, root scale or velocity
  // term, height term) from same_body_width and the trust region; undefined
  // when the config has neither. 0 = copy.
  torch::Tensor correction_weight;

  int64_t batch() const { return s_target_raw.defined() ? s_target_raw.size(0) : 0; }
};

// Every field of a Conditioning, for code that treats them alike (stacking,
// moving between devices).
inline constexpr std::array<torch::Tensor Conditioning::*, 8> kConditioningFields = {
    &Conditioning::s_target_raw, &Conditioning::s_target_norm,    &Conditioning::s_source_norm,
    &Conditioning::ratio,        &Conditioning::source_hips,      &Conditioning::target_hips,
    &Conditioning::root_scale,   &Conditioning::correction_weight};

// Concatenates conditionings along the batch (in order; CPU rows as StackStates's);
// one is returned as is.
Conditioning StackConditionings(const std::vector<const Conditioning*>& rows);

// A skeleton vector (SkeletonVector: 66 floats) as the network's (1, 66)
// float32 CPU input row, its own copy.
torch::Tensor SkeletonRow(const std::vector<float>& s);

// Outputs of the network, raw units.
struct NknOutput {
  torch::Tensor positions;     // p_hat (B, T, 22, 3)
  torch::Tensor velocity;      // v_hat (B, T, 4)
  torch::Tensor rotations;     // q_hat (B, T, 22, 4), unit quaternions (w, x, y, z)
  torch::Tensor height;        // (B, T) root height used by the FK layer
  RecurrentState final_state;  // state after the last frame (continue with Step)
};

// One frame of outputs for B streams, raw units.
struct StepResult {
  torch::Tensor positions;  // (B, 22, 3)
  torch::Tensor velocity;   // (B, 4)
  torch::Tensor rotations;  // (B, 22, 4)
  torch::Tensor height;     // (B)
  RecurrentState state;     // the new state
};

// How Forward runs the encoder. kPerFrame: one GRU call per frame, the same
// code as Step (bit-identical to streaming). kWholeSequence: one GRU call over
// all T frames; the same function up to float rounding (~1e-7 relative) and,
// measured here (B 16, T 60, 2 x 512, CPU, 1 thread, encoder forward +
// backward), 0.69 s instead of 1.20 s: for training.
enum class EncoderPass { kPerFrame, kWholeSequence };

class NknNetwork : public torch::nn::Module {
 public:
  // `config` and `normalization` must be valid (checked; throws c10::Error
  // otherwise — validate them first at a Status boundary).
  NknNetwork(const NetworkConfig& config, const Normalization& normalization);

  // Whole sequences: x (B, T, 70) raw features of the source clip, s_source
  // and s_target (B, 66) raw skeleton vectors. The "nkn" variant does not see
  // s_source (checked for shape, otherwise unused) and ignores
  // copy_rotations; "residual" needs copy_rotations (B, T, 22, 4). Starts
  // from InitialState(B). With kPerFrame it runs the same per-frame code as
  // Step, so the two agree bit for bit on the same device.
  NknOutput Forward(const torch::Tensor& x, const torch::Tensor& s_source,
                    const torch::Tensor& s_target,
                    EncoderPass encoder_pass = EncoderPass::kPerFrame,
                    const torch::Tensor& copy_rotations = torch::Tensor());

  // One frame for B independent streams: x_t (B, 70) raw, s_target (B, 66)
  // raw, `state` batched the same way (InitialState, StackStates); "residual"
  // also needs s_source (B, 66) and copy_rotations (B, 22, 4). Step-by-step
  // over a sequence gives Forward's numbers.
  StepResult Step(const torch::Tensor& x_t, const torch::Tensor& s_target,
                  const RecurrentState& state, const torch::Tensor& s_source = torch::Tensor(),
                  const torch::Tensor& copy_rotations = torch::Tensor());
  // Step with the skeletons' terms already computed: Condition(s_source,
  // s_target), or StackConditionings of the streams' own. The same numbers.
  StepResult Step(const torch::Tensor& x_t, const Conditioning& cond, const RecurrentState& state,
                  const torch::Tensor& copy_rotations = torch::Tensor());
  // The terms Step derives from s_source and s_target (B, 66) raw (s_source
  // unused by "nkn"); in eval mode they are what a served stream keeps.
  Conditioning Condition(const torch::Tensor& s_source, const torch::Tensor& s_target) const;

  // Zeros for `batch` streams, on the module's device and dtype.
  RecurrentState InitialState(int64_t batch) const;

  // SetRecurrentPrecision's default: measure where bf16 starts to pay.
  static constexpr int64_t kMeasureBf16FromBatch = 0;
  // No batch steps in bf16 (float32 was faster at every batch measured).
  static constexpr int64_t kBf16Never = std::numeric_limits<int64_t>::max();

  // Inference only (training stays float32), after the weights are loaded:
  // for bf16, a step of `bf16_from_batch` streams or more runs the encoder's
  // and decoder's GRUs in bfloat16 (model/nn/precision.h): on a CPU with
  // AVX512-BF16 through their weights packed in bf16 (packed_linear_bf16.h;
  // the gates and state float32), elsewhere through bfloat16 copies of the
  // GRUs (each call casting its input and state to bf16 and its outputs back
  // to float32); smaller batches keep float32's packed path.
  // kMeasureBf16FromBatch times both on this CPU (the encoder's GRU at
  // batches 1, 2, 4, ... 32; for bf16 the kernel, or LibTorch's GRU where
  // that was faster at a batch of 16) and runs bf16 at every batch (1) when it is
  // faster twice in a row by a batch of 16, else at none (kBf16Never): where
  // only LibTorch's bf16 GRU runs it, a small network's float32 packed path
  // can be the faster one (a 2 x 128 network on a Zen 5 before the bf16
  // kernel: 4x at a batch of one, as fast at 48; docs/BENCHMARKS.md); on a
  // GPU bf16 throughout. Weights changed afterwards are not seen by the
  // copies.
  void SetRecurrentPrecision(Precision precision, int64_t bf16_from_batch = kMeasureBf16FromBatch);
  Precision recurrent_precision() const { return recurrent_precision_; }
  // The smallest batch stepped in bf16 (kBf16Never for float32).
  int64_t bf16_from_batch() const { return bf16_from_batch_; }
  // Whether bf16 steps run through the packed AVX512-BF16 kernel, not
  // LibTorch's bf16 GRU copies (set at load, before the network is shared).
  bool bf16_through_kernel() const {
    return recurrent_precision_ == Precision::kBFloat16 && bf16_kernel_;
  }

  const NetworkConfig& config() const { return config_; }
  // The statistics the buffers were created from (the buffers are what
  // Forward/Step use; after torch::load they hold the loaded values).
  Normalization normalization() const;

 private:
  struct Frame {
    torch::Tensor positions, velocity, rotations, height, x_hat;
  };
  // One frame's inputs: raw and normalised x_t (B, 70), copy's rotations
  // (B, 22, 4; residual only).
  struct FrameInput {
    torch::Tensor x_raw, x_norm, copy_rotations;
  };
  // The body-ratio terms of `cond`: root_scale (root_scale_from_body_ratios)
  // and correction_weight.
  void ConditionOnBodies(const torch::Tensor& s_source, const torch::Tensor& s_target,
                         Conditioning* cond) const;
  // The encoder's input for x_norm (..., 70) and copy rotations (..., 22, 4).
  torch::Tensor EncoderInput(const torch::Tensor& x_norm, const torch::Tensor& copy_rotations) const;
  // The GRUs' and output heads' weights packed for float32 CPU inference
  // (packed_linear.h; defined in the .cc).
  struct PackedWeights;
  // The packing for stepping `frame` (B, F; its device and dtype count):
  // built when first needed and again after any weight changed (a load, an
  // optimiser step, a move) or the precision; with bf16 GRUs on an
  // AVX512-BF16 CPU it holds them in bf16 too. nullptr where torch's ops run
  // (training, autograd, a GPU).
  std::shared_ptr<const PackedWeights> PackedFor(const torch::Tensor& frame);
  // One decoder frame; advances *decoder_hidden (through `packed` when given).
  Frame DecodeFrame(const torch::Tensor& encoder_top, const FrameInput& in,
                    const Conditioning& cond, const torch::Tensor& previous_output,
                    torch::Tensor* decoder_hidden, const PackedWeights* packed = nullptr);
  // Encoder + decoder for one frame; advances *state. With `encoder_top`
  // given (the encoder already ran), only the decoder runs.
  Frame StepFrame(const FrameInput& in, const Conditioning& cond, RecurrentState* state,
                  const torch::Tensor& encoder_top = torch::Tensor());
  torch::Tensor NormalizeFrames(const torch::Tensor& x) const;  // (..., 70)
  torch::Tensor NormalizePose(const torch::Tensor& p) const;    // (..., 66)

  NetworkConfig config_;
  torch::nn::GRU encoder_{nullptr};
  torch::nn::GRU decoder_{nullptr};
  torch::nn::Linear rotation_head_{nullptr};
  torch::nn::Linear root_head_{nullptr};
  // root_scale_from_skeletons: (132 -> 2); root_scale_from_body_ratios: (7 -> 2), no bias.
  torch::nn::Linear root_scale_head_{nullptr};
  torch::Tensor pose_mean_, pose_std_, velocity_mean_, velocity_std_;
  Precision recurrent_precision_ = Precision::kFloat32;
  // bf16: the GRUs' bfloat16 copies (not submodules: checkpoints hold the
  // float32 weights; stepped where no bf16 kernel is, and for a whole-sequence
  // encoder pass) and the batch from which a step runs bf16.
  torch::nn::GRU encoder_bf16_{nullptr};
  torch::nn::GRU decoder_bf16_{nullptr};
  int64_t bf16_from_batch_ = kBf16Never;
  // Whether a step of `batch` streams runs the bf16 copies.
  bool Bf16At(int64_t batch) const {
    return recurrent_precision_ == Precision::kBFloat16 && batch >= bf16_from_batch_;
  }
  int64_t MeasureBf16FromBatch();
  // (22, 1): 1 for NetworkConfig::corrected_joints; undefined = all corrected.
  torch::Tensor correction_mask_;
  // PackedFor's packing; the mutex because streams and clips step one model
  // from several threads.
  std::mutex packed_mutex_;
  // Whether bf16 GRUs run through the packed bf16 kernel (an AVX512-BF16 CPU
  // where it measured no slower than LibTorch's bf16 GRU) or LibTorch's.
  bool bf16_kernel_ = false;
  std::shared_ptr<const PackedWeights> packed_;
};

}  // namespace retarget
