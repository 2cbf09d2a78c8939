// The training job of the NKN retargeter (method.md, "Losses"): unpaired
// A -> B -> A cycle training with the adversarial, twist and smoothing terms,
// the A = B branch and the paper's joint-weight mask, checkpointed through
// model/checkpoint (MODELS_DIR/<model_name>/<version>/) and resumable.
//
// Per step: `batch_size` random windows of (character A, training motion). Each
// sample is, with probability same_skeleton_probability, an A = B sample
// (target skeleton = source), otherwise it gets a random other training
// character B (NKN's code draws per sample; a single training character makes
// every sample A = B). Unpaired: B's own clip of the motion is never used by
// the generator; the discriminator's real clips are random windows of B's
// training clips. Generator: A -> B (x_hat_B = [p_B, v_B]), then B -> A;
//   L = cycle L_C + identity * SelfReconstruction (mean over the A = B samples)
//     + adversarial * L_A (mean over the others)
//     + lambda L_T (rotations of both passes) + omega L_S (mean of both passes)
//     + paired L_P,
// L_P (paired_weight > 0, not in the paper): the A -> B output against B's own
// clip of the motion, for the samples whose B has it with the same length; B
// is then drawn among such characters where there are any. cycle_weight 0
// skips the B -> A pass. The residual variant's B -> A pass takes the A -> B
// rotations as its copy prior (they are B's rest-aligned local rotations).
// errors measured in normalised units (ErrorScale = normalisation std) with the
// mask M on p. Adam for generator and discriminator, global gradient-norm clip.
// Squared errors are reduced as loss_reduction says (NKN: summed over a
// frame's features). The discriminator sees normalised [p differences, v] and
// skeleton; it trains on real B windows vs the detached A -> B outputs while
// the running score of the fakes is above discriminator_margin (NKN's gating).
//
// Files: MODELS_DIR/<name>/train_log.jsonl (one JSON object per log interval
// and per validation), each version folder holds the weights, manifest.json
// and training_state.pt (optimiser states, discriminator, step, sampler RNG).
#pragma once

#include <cstdint>
#include <iosfwd>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <torch/torch.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/dataset.h"
#include "model/core/normalization.h"
#include "model/nn/discriminator.h"
#include "model/nn/losses.h"
#include "model/nn/nkn_network.h"
#include "model/train/training_config.h"

namespace retarget {

inline constexpr char kTrainingStateFile[] = "training_state.pt";
inline constexpr char kTrainLogFile[] = "train_log.jsonl";

struct TrainerPaths {
  std::string data_dir;    // e.g. build/data/mixamo
  std::string models_dir;  // MODELS_DIR
};

// Validation of A -> B against B's own clip of the same motion (raw units).
struct ValidationScores {
  double position_mse = 0.0;  // mean over windows, frames, joints, axes of (p_B - p_truth)^2
  double velocity_mse = 0.0;  // the same for v
  int windows = 0;
  int pairs = 0;
  nlohmann::json ToJson() const;
};

// The progress line: "step 1200/6000 [####....] 3.1 steps/s ETA 25:40 cycle
// 0.123 adv 0.693 ...".
std::string FormatProgress(int64_t step, int64_t steps, double steps_per_second,
                           const std::vector<std::pair<std::string, double>>& terms,
                           int bar_width = 20);

class Trainer {
 public:
  // Validates the config, loads and checks the data (clear errors before any
  // training: missing folder, unknown character, no training window), computes
  // the normalisation from the training clips, builds the networks and resumes
  // from MODELS_DIR/<name>'s newest version when there is one. `out` gets
  // human-readable notes (resumed, checkpoints), `err` the progress bar.
  static absl::StatusOr<std::unique_ptr<Trainer>> Create(const TrainingConfig& config,
                                                         const TrainerPaths& paths,
                                                         std::ostream* out, std::ostream* err);

  // Trains from step() to config.steps, logging, validating and checkpointing.
  // Returns the newest version folder written (or the resumed one when nothing
  // was left to do).
  absl::StatusOr<std::string> Run();

  // One training step; returns its unweighted terms and total.
  absl::StatusOr<std::vector<std::pair<std::string, double>>> TrainStep();
  ValidationScores Validate();

  // A -> B over a window of clip `a` against the same window of clip `b` (B's
  // own clip of the motion, or `a` itself for A = B), dataset() clip indices.
  struct ScoredWindow {
    int a = -1;
    int b = -1;
    WindowRange range;
  };
  // The network (in eval mode, no dropout) on these windows, in raw units as
  // Validate(); its pairs count the distinct (a, b).
  ValidationScores ScoreWindows(const std::vector<ScoredWindow>& windows);
  // The training windows (window, stride window / 2) of every training clip of
  // training character `a_character` paired with `b_character`'s clip of the
  // same motion (the same clip when they are equal); indices into the
  // training characters. Clips without such a pair are left out.
  std::vector<ScoredWindow> TrainingWindowsOf(int a_character, int b_character) const;
  // Writes the next version; returns its folder.
  absl::StatusOr<std::string> SaveCheckpoint(const ValidationScores& scores);

  // Progress updated in place ('\r', for a TTY) instead of one line per log interval.
  void set_progress_in_place(bool in_place) { progress_in_place_ = in_place; }

  int64_t step() const { return step_; }
  bool resumed() const { return resumed_; }
  int64_t resumed_from_step() const { return resumed_from_step_; }
  const Normalization& normalization() const { return normalization_; }
  // The generator being trained.
  const std::shared_ptr<NknNetwork>& network() const { return network_; }
  const Dataset& dataset() const { return dataset_; }
  int training_clip_count() const { return static_cast<int>(train_clips_.size()); }
  int validation_clip_count() const { return static_cast<int>(validation_clips_.size()); }

 private:
  Trainer() = default;
  absl::Status LoadData();
  absl::Status BuildOrResume();
  absl::Status LoadTrainingState(const std::string& path);
  absl::Status SaveTrainingState(const std::string& path);
  // A random training window of a clip of `character` (index into
  // training_characters_): clip index and start frame.
  std::pair<int, int> SampleWindow(int character);
  int SampleCharacter();
  torch::Tensor Window(int clip, int start, int length) const;    // (length, 70) on device
  // Copy's rotations of a window (length, 22, 4); undefined for the "nkn" variant.
  torch::Tensor CopyWindow(int clip, int start, int length) const;
  // B's own clip of clip `a`'s motion with the same frame count, or -1.
  int PairedClip(int a, int b_character) const;
  torch::Tensor NormalizePose(const torch::Tensor& p) const;      // (..., 22, 3)
  torch::Tensor NormalizeVelocity(const torch::Tensor& v) const;  // (..., 4)
  torch::Tensor NormalizeSkeleton(const torch::Tensor& s) const;  // (..., 66)
  void AppendLog(const nlohmann::json& line);

  TrainingConfig config_;
  TrainerPaths paths_;
  std::ostream* out_ = nullptr;
  std::ostream* err_ = nullptr;
  torch::Device device_{torch::kCPU};

  Dataset dataset_;
  std::vector<std::string> training_characters_;
  std::vector<std::string> validation_motions_;
  std::vector<int> train_clips_;       // dataset_ clip indices
  std::vector<int> validation_clips_;  // dataset_ clip indices
  // The fixed validation set: A -> B over a window of both clips of one motion.
  using ValidationItem = ScoredWindow;
  std::vector<ValidationItem> validation_items_;
  // Per training character: its training clips and their window-start weights.
  std::vector<std::vector<int>> character_clips_;
  std::vector<std::discrete_distribution<int>> character_clip_choice_;
  std::vector<int> clip_character_;    // dataset_ clip -> training character, -1 otherwise
  std::vector<torch::Tensor> clip_x_;  // dataset_ clip -> (frames, 70) on device
  std::vector<torch::Tensor> clip_s_;  // dataset_ clip -> (66) on device
  std::vector<torch::Tensor> clip_q_;  // dataset_ clip -> copy rotations (frames, 22, 4), residual
  Normalization normalization_;

  std::shared_ptr<NknNetwork> network_;
  Discriminator discriminator_{nullptr};
  std::unique_ptr<torch::optim::Adam> generator_optimizer_;
  std::unique_ptr<torch::optim::Adam> discriminator_optimizer_;
  torch::Tensor mask_;
  ErrorScale scale_;
  torch::Tensor pose_mean_, pose_std_, velocity_mean_, velocity_std_;
  LossWeights weights_;

  std::mt19937_64 rng_;
  // NKN's running mean of D's score on the A -> B outputs (margin gating).
  double fake_score_ = 0.5;
  int64_t step_ = 0;
  bool resumed_ = false;
  int64_t resumed_from_step_ = 0;
  std::string last_version_dir_;
  bool progress_in_place_ = false;
};

}  // namespace retarget
