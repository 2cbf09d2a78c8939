// Every hyperparameter of one training run of the NKN retargeter
// (method.md, "Network" and "Losses"), read from a JSON file:
//   retarget-train --config CONFIG.json --data DATA --out MODELS_DIR
// Plain data, no LibTorch. Keys (all optional, defaults = the paper's setup):
//   model_name, the network's keys (NetworkConfigFromJson: variant, hidden_size,
//   layers, dropout, head_init_std, corrected_joints, root_scale_from_skeletons,
//   root_height_head, serve_root_height_head, root_scale_from_body_ratios,
//   root_scale_bound, same_body_width, trust_region), learning_rate, adam_beta1, adam_beta2, grad_clip, warmup_steps,
//   learning_rate_decay_step, learning_rate_decay_factor, batch_size, window, steps,
//   lambda, omega, adversarial_weight, identity_weight, cycle_weight,
//   paired_weight, trajectory_weight, root_scale_prior_weight, same_skeleton_probability,
//   same_skeleton_draw, loss_reduction, discriminator_margin, n, weighted_joints (J_E), characters, held_out_characters, motions,
//   held_out_motions, fps, seed, device, checkpoint_interval, log_interval,
//   threads, validation_windows, validation_window.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/nn/network_config.h"

namespace retarget {

struct TrainingConfig {
  // Folder name under MODELS_DIR (model/checkpoint/model_name.h rules).
  std::string model_name = "nkn";
  // variant, hidden_size, layers, dropout, head_init_std (paper: "nkn",
  // 2 x 512 GRU, 0.1).
  NetworkConfig network;

  // Optimiser (paper / NKN code: Adam lr 1e-4, beta1 0.5, clip 25).
  double learning_rate = 1e-4;
  double adam_beta1 = 0.5;
  double adam_beta2 = 0.999;
  double grad_clip = 25.0;  // global gradient norm; 0 = no clipping
  // Linear warm-up of the learning rate over the first warmup_steps steps (both
  // optimisers; 0 = none, the paper). Adam's first steps move every weight by
  // about the rate whatever its gradient, and a fresh rotation head then turns
  // every joint at once: at 1e-3 without warm-up the A = B loss of a small
  // procedural set went from 80 to ~20,000 in 25 steps before recovering.
  int64_t warmup_steps = 0;
  // A step decay: the rate times learning_rate_decay_factor from step
  // learning_rate_decay_step on (0 = none, the paper). Measured: after 9,000
  // steps at 1e-3 on cpu.json, 2,000 more at 1e-4 took the held-out body's
  // global MSE from 1,561 to 899 (docs/RESULTS.md).
  int64_t learning_rate_decay_step = 0;
  double learning_rate_decay_factor = 0.1;

  int batch_size = 16;
  int window = 60;  // frames per training window
  int64_t steps = 50000;

  // Loss weights: Loss = L_C + L_A + lambda L_T + omega L_S.
  double lambda = 10.0;
  double omega = 0.01;
  double adversarial_weight = 0.001;
  double identity_weight = 1.0;  // the A = B branch's self-reconstruction
  // Weight of L_C (the paper: 1). 0 skips the B -> A pass (half the cost).
  double cycle_weight = 1.0;
  // Weight of the paired term (not in the paper; 0 = unpaired as the paper):
  // where B has its own clip of A's motion with the same frame count (the
  // Mixamo data is paired), the A -> B output's masked squared error against
  // it, in the same units as L_C.
  double paired_weight = 0.0;
  // Weight of the trajectory term (needs paired_weight > 0): the root path
  // integrated from the A -> B velocities over the whole window against the
  // paired clip's, in root-height std units. The per-frame velocity error of
  // the paired term hardly sees a small constant scale error, which the
  // scored global MSE sums over 120 frames.
  double trajectory_weight = 0.0;
  // Weight of a prior that pulls the body-ratio root scale toward copy's rule
  // (root_scale_from_body_ratios): this times the sum of the squared weights
  // of its 2 x 7 matrix, added to the loss. With 5-6 training bodies the
  // matrix is fitted on a handful of points; the prior keeps a new body's
  // factor near 1 unless the data insists.
  double root_scale_prior_weight = 0.0;
  double same_skeleton_probability = 0.2;
  // "sample" (NKN's code): each sample is A = B with that probability; the A = B
  // loss is averaged over the A = B samples of a batch, the adversarial term
  // over the others. "batch" (this project's earlier draw, kept to measure the
  // difference): one draw makes the whole batch A = B or not.
  std::string same_skeleton_draw = "sample";
  // "frame": the squared-error terms sum one frame's features and average over
  // frames and samples (NKN's code); "element": they average over every element
  // (what this project did before; the residual configs were tuned with it).
  std::string loss_reduction = "frame";
  // NKN's balancing: the discriminator is updated only while the running mean
  // of D's score on retargeted windows (sigmoid, decay 0.99, starting at 0.5)
  // is above this margin; 0 updates it every step.
  double discriminator_margin = 0.3;

  // The joint-weight mask: J_E weighted n times (n = 1: no weighting).
  double n = 2.0;
  std::vector<std::string> weighted_joints = {"Hips",      "Head",        "LeftHand",
                                              "RightHand", "LeftToeBase", "RightToeBase"};

  // Data: character folders under --data; those in held_out_characters are
  // not trained on (the new-character split). `motions` restricts the motions
  // loaded (empty = all); held_out_motions are never trained on (besides the
  // data's validation_motions.txt, which are always held out).
  std::vector<std::string> characters = {"Aj",   "BigVegas",   "Goblin_m",
                                         "Kaya", "Mremireh_m", "Vampire_m"};
  std::vector<std::string> held_out_characters;
  std::vector<std::string> motions;
  std::vector<std::string> held_out_motions;
  double fps = 30.0;  // 0 = each file's native rate

  uint64_t seed = 1;
  std::string device = "auto";  // model/nn/device.h spelling
  int64_t checkpoint_interval = 5000;
  int64_t log_interval = 100;
  int threads = 1;  // LibTorch's and OpenBLAS's threads (cpu_threads.h)

  // Validation at each checkpoint: at most this many windows of this length.
  int validation_windows = 64;
  int validation_window = 120;

  // The characters trained on: `characters` minus `held_out_characters`.
  std::vector<std::string> TrainingCharacters() const;

  // InvalidArgument naming the key for any bad value: a bad model name or
  // network field, non-positive sizes or steps, lr <= 0, betas outside [0, 1),
  // negative weights, a probability outside [0, 1], n < 1, a J_E name that is
  // not a canonical joint, duplicate or unknown held-out characters, fewer
  // than two training characters (one is enough when every sample is A = B),
  // an unknown same_skeleton_draw or loss_reduction, a margin outside [0, 1), a bad device spelling.
  absl::Status Validate() const;
  // The rate of both optimisers at `step` (0-based): warm-up, then the decay.
  double LearningRateAt(int64_t step) const;
};

nlohmann::json TrainingConfigToJson(const TrainingConfig& config);
// `source` labels errors ("<source>: key 'n': ..."). Unknown keys, values of the
// wrong type and values failing Validate() are InvalidArgument naming the key.
absl::StatusOr<TrainingConfig> TrainingConfigFromJson(const nlohmann::json& json,
                                                      const std::string& source);
// Reads and parses the file; NotFound when it cannot be opened, InvalidArgument
// (naming the file) for malformed JSON and everything TrainingConfigFromJson rejects.
absl::StatusOr<TrainingConfig> LoadTrainingConfig(const std::string& path);

}  // namespace retarget
