// The adversarial discriminator of L_A (method.md; NKN's design) and its losses.
//
// Input: DiscriminatorInput(p, v) = [p_t - p_{t-1} flattened (66), v_t (4)] for
// t = 1 .. T-1, shape (B, T-1, 70). v_t is already a backward difference
// (root_t - root_{t-1}, model/core/features.h), so it lines up with p_t - p_{t-1};
// v_0 (always 0 after a reset) is dropped. Whether p, v and s arrive raw or
// normalised is the trainer's choice; use the same for real and fake.
//
// Network: four 1-D convolutions over time with 32, 64, 128, 256 channels,
// kernel 4, stride 2, leaky ReLU 0.2; the target skeleton vector s (66) is tiled
// along time and concatenated to the channels after each of the first three
// layers; a final kernel-1 convolution to 1 channel gives one logit per output
// time position (a PatchGAN-style score: NKN's dense layer over the flattened
// features would tie the weights to one window length). Each convolution pads
// like TensorFlow's "SAME" (zeros, the odd one on the right), so each layer maps
// length L to ceil(L / 2) and any window with T >= 2 works: T = 60 -> 59 -> 30
// -> 15 -> 8 -> 4 logits, T = 120 -> 119 -> 60 -> 30 -> 15 -> 8. Each final
// position sees 46 difference frames.
//
// Losses: binary cross-entropy on logits (sigmoid inside, numerically stable),
// averaged over batch and positions. That is the paper's log r^A + beta
// log(1 - r^B) and NKN's sigmoid cross-entropy, so NKN's adversarial weight
// (0.001, LossWeights::adversarial in model/nn/losses.h) keeps its meaning; the
// generator uses the usual non-saturating form -log sigmoid(fake).
#pragma once

#include <vector>

#include <torch/torch.h>

namespace retarget {

// (B, T, 22, 3) positions and (B, T, 4) root velocity -> (B, T-1, 70). T >= 2.
torch::Tensor DiscriminatorInput(const torch::Tensor& p, const torch::Tensor& v);

struct DiscriminatorOptions {
  int64_t input_size = 70;     // 3J + 4
  int64_t skeleton_size = 66;  // 3J
  std::vector<int64_t> channels = {32, 64, 128, 256};
  // The skeleton is concatenated after this many of the first layers (NKN: 3).
  int64_t skeleton_layers = 3;
  double negative_slope = 0.2;
};

class DiscriminatorImpl : public torch::nn::Module {
 public:
  explicit DiscriminatorImpl(const DiscriminatorOptions& options = {});

  // x (B, L, input_size) from DiscriminatorInput, s (B, skeleton_size) the target
  // skeleton -> logits (B, OutputLength(L)). L >= 1.
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& s);

  // Convenience: forward(DiscriminatorInput(p, v), s).
  torch::Tensor Score(const torch::Tensor& p, const torch::Tensor& v, const torch::Tensor& s);

  // Number of logits for L input positions: L halved (rounded up) per layer.
  int64_t OutputLength(int64_t length) const;

  const DiscriminatorOptions& options() const { return options_; }

 private:
  DiscriminatorOptions options_;
  std::vector<torch::nn::Conv1d> convs_;
  torch::nn::Conv1d output_{nullptr};
};
TORCH_MODULE(Discriminator);

// Discriminator's loss: BCE(real -> 1) + BCE(fake -> 0), each averaged over
// batch and positions. Pass fake logits of detached generator outputs.
torch::Tensor DiscriminatorLoss(const torch::Tensor& real_logits, const torch::Tensor& fake_logits);

// Generator's adversarial loss (non-saturating): BCE(fake -> 1).
torch::Tensor GeneratorAdversarialLoss(const torch::Tensor& fake_logits);

}  // namespace retarget
