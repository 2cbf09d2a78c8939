#include "model/train/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <set>
#include <sstream>

#include <torch/serialize.h>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "model/checkpoint/checkpoint_store.h"
#include "model/core/copy_prior.h"
#include "model/core/status_macros.h"
#include "model/nn/checkpoint_io.h"
#include "model/nn/cpu_threads.h"
#include "model/nn/device.h"
#include "model/nn/joint_weights.h"
#include "model/core/body_ratios.h"
#include "model/nn/network_config.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;

torch::Tensor ToTensor(const std::vector<double>& values, torch::Device device) {
  std::vector<float> f(values.begin(), values.end());
  return torch::tensor(f, torch::dtype(torch::kFloat)).to(device);
}

bool Contains(const std::vector<std::string>& names, const std::string& name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

std::string FormatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--:--";
  const int64_t s = static_cast<int64_t>(seconds + 0.5);
  if (s >= 3600) return absl::StrFormat("%d:%02d:%02d", s / 3600, (s / 60) % 60, s % 60);
  return absl::StrFormat("%02d:%02d", s / 60, s % 60);
}

// Short names for the progress line.
std::string ShortName(const std::string& name) {
  if (name == "adversarial") return "adv";
  if (name == "identity") return "ident";
  if (name == "smoothing") return "smooth";
  if (name == "discriminator") return "disc";
  if (name == "fake_score") return "D(fake)";
  if (name == "discriminator_updated") return "D-upd";
  if (name == "same_fraction") return "A=B";
  if (name == "learning_rate") return "lr";
  return name;
}

double NowSeconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

nlohmann::json ValidationScores::ToJson() const {
  return nlohmann::json{{"position_mse", position_mse},
                        {"velocity_mse", velocity_mse},
                        {"windows", windows},
                        {"pairs", pairs}};
}

std::string FormatProgress(int64_t step, int64_t steps, double steps_per_second,
                           const std::vector<std::pair<std::string, double>>& terms,
                           int bar_width) {
  const double fraction = steps > 0 ? std::clamp(double(step) / double(steps), 0.0, 1.0) : 1.0;
  const int filled = static_cast<int>(fraction * bar_width);
  std::string line = absl::StrFormat(
      "step %d/%d [%s%s] %.1f steps/s ETA %s", step, steps, std::string(filled, '#'),
      std::string(bar_width - filled, '.'), steps_per_second,
      FormatDuration(steps_per_second > 0 ? double(steps - step) / steps_per_second : -1.0));
  for (const auto& [name, value] : terms) {
    absl::StrAppendFormat(&line, " %s %.3f", ShortName(name), value);
  }
  return line;
}

absl::StatusOr<std::unique_ptr<Trainer>> Trainer::Create(const TrainingConfig& config,
                                                         const TrainerPaths& paths,
                                                         std::ostream* out, std::ostream* err) {
  RETURN_IF_ERROR(config.Validate());
  std::unique_ptr<Trainer> trainer(new Trainer());
  trainer->config_ = config;
  trainer->paths_ = paths;
  trainer->out_ = out;
  trainer->err_ = err;
  ASSIGN_OR_RETURN(trainer->device_, ParseDevice(config.device));
  // OpenBLAS's own pool too: left at one thread per core it busy-waits beside
  // LibTorch's (40 % of a step's CPU in sched_yield, measured with perf), and
  // two trainings side by side would run four spinning pools on two cores.
  ApplyCpuThreads({config.threads, config.threads});
  RETURN_IF_ERROR(trainer->LoadData());
  RETURN_IF_ERROR(trainer->BuildOrResume());
  return trainer;
}

absl::Status Trainer::LoadData() {
  const std::string& root = paths_.data_dir;
  std::error_code ec;
  if (root.empty() || !fs::is_directory(root, ec)) {
    return absl::NotFoundError(absl::StrCat("data folder '", root, "' does not exist"));
  }
  for (const std::string& c : config_.characters) {
    if (!fs::is_directory(fs::path(root) / c, ec)) {
      return absl::NotFoundError(absl::StrCat("unknown character '", c, "': no folder '",
                                              (fs::path(root) / c).string(), "'"));
    }
  }
  ASSIGN_OR_RETURN(validation_motions_, ReadValidationMotions(root));
  training_characters_ = config_.TrainingCharacters();

  DatasetSpec spec;
  spec.root = root;
  spec.characters = training_characters_;
  spec.motions = config_.motions;
  spec.exclude_motions = config_.held_out_motions;
  spec.fps = config_.fps;
  spec.train_window = config_.window;
  spec.train_stride = std::max(1, config_.window / 2);
  spec.test_window = config_.validation_window;
  absl::StatusOr<Dataset> dataset = LoadDataset(spec);
  if (!dataset.ok()) {
    return absl::Status(dataset.status().code(),
                        absl::StrCat("loading the training data: ", dataset.status().message()));
  }
  dataset_ = *std::move(dataset);

  const int characters = static_cast<int>(training_characters_.size());
  character_clips_.assign(characters, {});
  clip_character_.assign(dataset_.clips.size(), -1);
  clip_x_.assign(dataset_.clips.size(), torch::Tensor());
  clip_s_.assign(dataset_.clips.size(), torch::Tensor());
  clip_q_.assign(dataset_.clips.size(), torch::Tensor());
  std::vector<std::vector<double>> clip_weights(characters);
  std::vector<ClipFeatures> train_features;
  for (size_t i = 0; i < dataset_.clips.size(); ++i) {
    const Clip& clip = dataset_.clips[i];
    const int character = static_cast<int>(
        std::find(training_characters_.begin(), training_characters_.end(), clip.character) -
        training_characters_.begin());
    const bool validation = Contains(validation_motions_, clip.motion);
    if (validation) {
      validation_clips_.push_back(static_cast<int>(i));
    } else if (clip.frame_count >= config_.window && character < characters) {
      train_clips_.push_back(static_cast<int>(i));
      character_clips_[character].push_back(static_cast<int>(i));
      clip_weights[character].push_back(clip.frame_count - config_.window + 1);
      clip_character_[i] = character;
      train_features.push_back(clip.features);
    } else {
      continue;
    }
    std::vector<float> x = clip.features.x;
    std::vector<float> s = clip.features.s;
    clip_x_[i] = torch::from_blob(x.data(), {clip.frame_count, kFrameFeatureSize}, torch::kFloat)
                     .clone()
                     .to(device_);
    clip_s_[i] = torch::from_blob(s.data(), {kPoseFeatureSize}, torch::kFloat).clone().to(device_);
    if (config_.network.residual()) {
      ASSIGN_OR_RETURN(std::vector<float> q, ClipCopyRotations(clip.canonical_world,
                                                               clip.canonical_rest,
                                                               clip.features.facing));
      clip_q_[i] = torch::from_blob(q.data(), {clip.frame_count, kCanonicalJointCount, 4},
                                    torch::kFloat)
                       .clone()
                       .to(device_);
    }
  }
  for (int c = 0; c < characters; ++c) {
    if (character_clips_[c].empty()) {
      return absl::FailedPreconditionError(
          absl::StrCat("empty training set: character '", training_characters_[c],
                       "' has no training clip of at least ", config_.window,
                       " frames (validation_motions.txt and held_out_motions are excluded)"));
    }
    character_clip_choice_.emplace_back(clip_weights[c].begin(), clip_weights[c].end());
  }
  ASSIGN_OR_RETURN(normalization_, ComputeNormalization(train_features));
  if (config_.network.trust_region) {
    // The trust region's span: the training characters' body ratios (one rest
    // skeleton each), recorded in the manifest with the network config.
    std::vector<BodyRatios> bodies;
    for (int c = 0; c < characters; ++c) {
      const torch::Tensor s = clip_s_[character_clips_[c].front()].to(torch::kCPU).contiguous();
      absl::StatusOr<BodyRatios> ratios = BodyRatiosFromSkeletonVector(s.data_ptr<float>());
      if (!ratios.ok()) {
        return absl::InvalidArgumentError(absl::StrCat("character '", training_characters_[c],
                                                       "': ", ratios.status().message()));
      }
      bodies.push_back(*ratios);
    }
    ASSIGN_OR_RETURN(config_.network.trust_region->span, SpanOf(bodies));
  }

  // The fixed validation set: pairs (character i, character i + 1) on each
  // validation motion, windows taken round-robin over the pairs.
  std::vector<std::vector<ValidationItem>> per_pair;
  std::vector<std::string> motions;
  for (int i : validation_clips_) {
    if (!Contains(motions, dataset_.clips[i].motion)) motions.push_back(dataset_.clips[i].motion);
  }
  std::sort(motions.begin(), motions.end());
  for (const std::string& motion : motions) {
    for (int i = 0; i < characters; ++i) {
      const int a = dataset_.Find(training_characters_[i], motion);
      const int b = dataset_.Find(training_characters_[(i + 1) % characters], motion);
      if (a < 0 || b < 0 || a == b) continue;
      if (dataset_.clips[a].frame_count != dataset_.clips[b].frame_count ||
          dataset_.clips[a].frame_count < 2) {
        continue;
      }
      std::vector<ValidationItem> items;
      for (const WindowRange& range :
           TestWindowRanges(dataset_.clips[a].frame_count, config_.validation_window)) {
        items.push_back({a, b, range});
      }
      per_pair.push_back(std::move(items));
    }
  }
  for (size_t j = 0; static_cast<int>(validation_items_.size()) < config_.validation_windows; ++j) {
    bool any = false;
    for (const auto& items : per_pair) {
      if (j < items.size() &&
          static_cast<int>(validation_items_.size()) < config_.validation_windows) {
        validation_items_.push_back(items[j]);
        any = true;
      }
    }
    if (!any) break;
  }
  if (out_) {
    std::set<std::pair<int, int>> pairs;
    for (const ValidationItem& item : validation_items_) pairs.insert({item.a, item.b});
    *out_ << "data: " << training_characters_.size() << " training characters, "
          << train_clips_.size() << " training clips, " << validation_clips_.size()
          << " validation clips (" << validation_items_.size() << " validation windows over "
          << pairs.size() << " pairs)\n";
  }
  return absl::OkStatus();
}

absl::Status Trainer::BuildOrResume() {
  torch::manual_seed(config_.seed);
  rng_.seed(config_.seed);
  weights_.lambda = config_.lambda;
  weights_.omega = config_.omega;
  weights_.adversarial = config_.adversarial_weight;
  weights_.identity = config_.identity_weight;
  weights_.cycle = config_.cycle_weight;
  weights_.paired = config_.paired_weight;
  weights_.trajectory = config_.trajectory_weight;
  RETURN_IF_ERROR(weights_.Validate());
  JointWeightConfig mask_config;
  mask_config.n = config_.n;
  mask_config.weighted_joints = config_.weighted_joints;
  RETURN_IF_ERROR(mask_config.Validate());
  mask_ = JointWeightMask(mask_config).to(device_);

  std::string resume_dir;
  absl::StatusOr<std::vector<int64_t>> versions =
      ListVersions(paths_.models_dir, config_.model_name);
  if (versions.ok() && !versions->empty()) {
    ASSIGN_OR_RETURN(resume_dir,
                     ResolveModel(paths_.models_dir, config_.model_name, versions->back()));
  } else if (!versions.ok() && !absl::IsNotFound(versions.status())) {
    return versions.status();
  }

  try {
    if (!resume_dir.empty()) {
      ASSIGN_OR_RETURN(LoadedNetwork loaded, LoadNetworkCheckpoint(resume_dir, device_));
      if (NetworkConfigToJson(loaded.network->config()) != NetworkConfigToJson(config_.network)) {
        return absl::FailedPreconditionError(
            absl::StrCat(resume_dir, ": cannot resume: its network config ",
                         NetworkConfigToJson(loaded.network->config()).dump(),
                         " differs from the config's ", NetworkConfigToJson(config_.network).dump(),
                         " (use another model_name or MODELS_DIR)"));
      }
      network_ = loaded.network;
      normalization_ = network_->normalization();
      last_version_dir_ = resume_dir;
    } else {
      network_ = std::make_shared<NknNetwork>(config_.network, normalization_);
      network_->to(device_);
    }
    network_->train();
    discriminator_ = Discriminator(DiscriminatorOptions{});
    discriminator_->to(device_);
    discriminator_->train();
    generator_optimizer_ = std::make_unique<torch::optim::Adam>(
        network_->parameters(), torch::optim::AdamOptions(config_.learning_rate)
                                    .betas({config_.adam_beta1, config_.adam_beta2}));
    discriminator_optimizer_ = std::make_unique<torch::optim::Adam>(
        discriminator_->parameters(), torch::optim::AdamOptions(config_.learning_rate)
                                          .betas({config_.adam_beta1, config_.adam_beta2}));
    pose_mean_ = ToTensor(normalization_.pose_mean, device_).view({kCanonicalJointCount, 3});
    pose_std_ = ToTensor(normalization_.pose_std, device_).view({kCanonicalJointCount, 3});
    velocity_mean_ = ToTensor(normalization_.velocity_mean, device_);
    velocity_std_ = ToTensor(normalization_.velocity_std, device_);
    scale_.positions = pose_std_;
    scale_.velocity = velocity_std_;
    if (!resume_dir.empty()) {
      RETURN_IF_ERROR(LoadTrainingState((fs::path(resume_dir) / kTrainingStateFile).string()));
      resumed_ = true;
      resumed_from_step_ = step_;
      // Dropout's stream continues from a seed tied to the step.
      torch::manual_seed(config_.seed + static_cast<uint64_t>(step_));
      if (out_) {
        *out_ << "resumed from " << resume_dir << " at step " << step_ << "\n";
      }
    }
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat("building the networks failed: ", e.what_without_backtrace()));
  }
  return absl::OkStatus();
}

absl::Status Trainer::SaveTrainingState(const std::string& path) {
  try {
    torch::serialize::OutputArchive archive;
    torch::serialize::OutputArchive generator_optimizer, discriminator_optimizer, discriminator;
    generator_optimizer_->save(generator_optimizer);
    discriminator_optimizer_->save(discriminator_optimizer);
    discriminator_->save(discriminator);
    archive.write("generator_optimizer", generator_optimizer);
    archive.write("discriminator_optimizer", discriminator_optimizer);
    archive.write("discriminator", discriminator);
    archive.write("step", c10::IValue(step_));
    archive.write("discriminator_fake_score", c10::IValue(fake_score_));
    archive.write("seed", c10::IValue(static_cast<int64_t>(config_.seed)));
    std::ostringstream rng;
    rng << rng_;
    archive.write("sampler_rng", c10::IValue(rng.str()));
    return SaveArchive(archive, path, "the training state");
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat(path, ": saving the training state failed: ", e.what_without_backtrace()));
  }
}

absl::Status Trainer::LoadTrainingState(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, " is missing: the checkpoint has no training state to resume from"));
  }
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path, device_);
    torch::serialize::InputArchive generator_optimizer, discriminator_optimizer, discriminator;
    archive.read("generator_optimizer", generator_optimizer);
    archive.read("discriminator_optimizer", discriminator_optimizer);
    archive.read("discriminator", discriminator);
    discriminator_->load(discriminator);
    discriminator_->to(device_);
    generator_optimizer_->load(generator_optimizer);
    discriminator_optimizer_->load(discriminator_optimizer);
    c10::IValue step, rng;
    archive.read("step", step);
    archive.read("sampler_rng", rng);
    step_ = step.toInt();
    // States written before the margin gating have no running score: its start.
    c10::IValue fake_score;
    if (archive.try_read("discriminator_fake_score", fake_score)) {
      fake_score_ = fake_score.toDouble();
    }
    std::istringstream in(rng.toStringRef());
    in >> rng_;
    if (!in) return absl::DataLossError(absl::StrCat(path, ": bad sampler_rng state"));
  } catch (const c10::Error& e) {
    return absl::DataLossError(
        absl::StrCat(path, ": cannot read the training state: ", e.what_without_backtrace()));
  }
  return absl::OkStatus();
}

int Trainer::SampleCharacter() {
  std::uniform_int_distribution<int> pick(0, static_cast<int>(training_characters_.size()) - 1);
  return pick(rng_);
}

std::pair<int, int> Trainer::SampleWindow(int character) {
  const int k = character_clip_choice_[character](rng_);
  const int clip = character_clips_[character][k];
  std::uniform_int_distribution<int> start(0, dataset_.clips[clip].frame_count - config_.window);
  return {clip, start(rng_)};
}

torch::Tensor Trainer::Window(int clip, int start, int length) const {
  return clip_x_[clip].narrow(0, start, length);
}

torch::Tensor Trainer::CopyWindow(int clip, int start, int length) const {
  if (!clip_q_[clip].defined()) return torch::Tensor();
  return clip_q_[clip].narrow(0, start, length);
}

int Trainer::PairedClip(int a, int b_character) const {
  const Clip& clip_a = dataset_.clips[a];
  const int b = dataset_.Find(training_characters_[b_character], clip_a.motion);
  if (b < 0 || b == a || clip_character_[b] != b_character ||
      dataset_.clips[b].frame_count != clip_a.frame_count) {
    return -1;
  }
  return b;
}

torch::Tensor Trainer::NormalizePose(const torch::Tensor& p) const {
  return (p - pose_mean_) / pose_std_;
}
torch::Tensor Trainer::NormalizeVelocity(const torch::Tensor& v) const {
  return (v - velocity_mean_) / velocity_std_;
}
torch::Tensor Trainer::NormalizeSkeleton(const torch::Tensor& s) const {
  return (s - pose_mean_.reshape({kPoseFeatureSize})) / pose_std_.reshape({kPoseFeatureSize});
}

absl::StatusOr<std::vector<std::pair<std::string, double>>> Trainer::TrainStep() {
  const int batch = config_.batch_size;
  const int window = config_.window;
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const bool residual = config_.network.residual();
  const bool paired = config_.paired_weight > 0.0;
  const Reduction reduction =
      config_.loss_reduction == "element" ? Reduction::kElementMean : Reduction::kFrameSum;
  std::vector<torch::Tensor> xa, qa, sa, sb, xreal, xpair;
  std::vector<int64_t> paired_rows, same_rows, other_rows;
  const int characters = static_cast<int>(training_characters_.size());
  const bool per_sample = config_.same_skeleton_draw == "sample";
  const bool batch_same = !per_sample && unit(rng_) < config_.same_skeleton_probability;
  for (int i = 0; i < batch; ++i) {
    const int a = SampleCharacter();
    const auto [clip_a, start_a] = SampleWindow(a);
    // A = B drawn per sample (NKN's code), so every batch mixes both branches.
    const bool same = characters < 2 ||
                      (per_sample ? unit(rng_) < config_.same_skeleton_probability : batch_same);
    int b = a;
    int pair_clip = -1;
    if (!same) {
      std::vector<int> others, paired_others;
      for (int c = 0; c < characters; ++c) {
        if (c == a) continue;
        others.push_back(c);
        if (paired && PairedClip(clip_a, c) >= 0) paired_others.push_back(c);
      }
      const std::vector<int>& choice = paired_others.empty() ? others : paired_others;
      std::uniform_int_distribution<int> pick(0, static_cast<int>(choice.size()) - 1);
      b = choice[pick(rng_)];
      if (paired) pair_clip = PairedClip(clip_a, b);
    } else if (paired) {
      pair_clip = clip_a;  // A = B: its own clip is the answer
    }
    (same ? same_rows : other_rows).push_back(i);
    const auto [clip_b, start_b] = SampleWindow(b);
    xa.push_back(Window(clip_a, start_a, window));
    if (residual) qa.push_back(CopyWindow(clip_a, start_a, window));
    sa.push_back(clip_s_[clip_a]);
    sb.push_back(clip_s_[clip_b]);
    xreal.push_back(Window(clip_b, start_b, window));
    if (pair_clip >= 0) {
      paired_rows.push_back(i);
      xpair.push_back(Window(pair_clip, start_a, window));
    }
  }
  std::vector<std::pair<std::string, double>> scalars;
  try {
    network_->train();
    discriminator_->train();
    const double learning_rate = config_.LearningRateAt(step_);
    for (torch::optim::Optimizer* optimizer :
         {static_cast<torch::optim::Optimizer*>(generator_optimizer_.get()),
          static_cast<torch::optim::Optimizer*>(discriminator_optimizer_.get())}) {
      for (torch::optim::OptimizerParamGroup& group : optimizer->param_groups()) {
        static_cast<torch::optim::AdamOptions&>(group.options()).lr(learning_rate);
      }
    }
    const torch::Tensor x_a = torch::stack(xa);
    const torch::Tensor q_a = residual ? torch::stack(qa) : torch::Tensor();
    const torch::Tensor s_a = torch::stack(sa);
    const torch::Tensor s_b = torch::stack(sb);
    const torch::Tensor x_real = torch::stack(xreal);
    const torch::Tensor p_a = x_a.narrow(-1, 0, kPoseFeatureSize).reshape({batch, window, 22, 3});
    const torch::Tensor v_a = x_a.narrow(-1, kPoseFeatureSize, kVelocityFeatureSize);
    const torch::Tensor s_b_norm = NormalizeSkeleton(s_b);
    auto rows_of = [this](const std::vector<int64_t>& rows) {
      return torch::tensor(rows, torch::kLong).to(device_);
    };

    // Generator: A -> B, then (cycle) B -> A on its own outputs.
    NknOutput ab = network_->Forward(x_a, s_a, s_b, EncoderPass::kWholeSequence, q_a);
    NknOutput ba;
    if (config_.cycle_weight > 0.0) {
      const torch::Tensor x_hat_b = torch::cat({ab.positions.flatten(2), ab.velocity}, -1);
      ba = network_->Forward(x_hat_b, s_b, s_a, EncoderPass::kWholeSequence,
                             residual ? ab.rotations : torch::Tensor());
    }

    LossTerms terms;
    if (ba.positions.defined()) {
      terms.cycle = CycleLoss(ba.positions, ba.velocity, p_a, v_a, mask_, scale_, reduction);
    }
    if (!paired_rows.empty()) {
      const torch::Tensor rows = rows_of(paired_rows);
      const torch::Tensor x_pair = torch::stack(xpair);
      const int64_t n = x_pair.size(0);
      const torch::Tensor v_pair_out = ab.velocity.index_select(0, rows);
      const torch::Tensor v_pair = x_pair.narrow(-1, kPoseFeatureSize, kVelocityFeatureSize);
      terms.paired = SelfReconstructionLoss(
          ab.positions.index_select(0, rows), v_pair_out,
          x_pair.narrow(-1, 0, kPoseFeatureSize).reshape({n, window, 22, 3}), v_pair, mask_,
          scale_, reduction);
      if (config_.trajectory_weight > 0.0) {
        // In root-height std units (pose_std's entry 1: the root's y).
        terms.trajectory =
            TrajectoryLoss(v_pair_out, v_pair, normalization_.pose_std[1], reduction);
      }
    }
    if (!same_rows.empty()) {
      const torch::Tensor rows = rows_of(same_rows);
      terms.identity = SelfReconstructionLoss(
          ab.positions.index_select(0, rows), ab.velocity.index_select(0, rows),
          p_a.index_select(0, rows), v_a.index_select(0, rows), mask_, scale_, reduction);
    }
    const bool adversarial = config_.adversarial_weight > 0.0;
    torch::Tensor fake_logits;  // D on every A -> B output (A = B ones too, as NKN)
    if (adversarial) {
      fake_logits = discriminator_->Score(NormalizePose(ab.positions),
                                          NormalizeVelocity(ab.velocity), s_b_norm);
      if (!other_rows.empty()) {
        terms.adversarial = GeneratorAdversarialLoss(fake_logits.index_select(0, rows_of(other_rows)));
      }
    }
    terms.twist = TwistLoss(ba.rotations.defined() ? torch::cat({ab.rotations, ba.rotations}, 0)
                                                   : ab.rotations);
    // Both passes' root outputs, as NKN's code (the mean of the two).
    terms.smoothing = ba.velocity.defined()
                          ? 0.5 * (SmoothingLoss(ab.velocity, reduction) +
                                   SmoothingLoss(ba.velocity, reduction))
                          : SmoothingLoss(ab.velocity, reduction);
    terms = CombineLosses(std::move(terms), weights_);
    if (config_.root_scale_prior_weight > 0.0) {
      // The prior of the body-ratio root scale: its weights pulled to 0 (factor 1, copy's rule).
      const torch::Tensor w = network_->named_parameters()["root_scale_head.weight"];
      terms.total = terms.total + config_.root_scale_prior_weight * w.pow(2).sum();
    }
    if (!std::isfinite(terms.total.item<double>())) {
      return absl::InternalError(absl::StrCat("the loss is not finite at step ", step_ + 1));
    }
    generator_optimizer_->zero_grad();
    terms.total.backward();
    if (config_.grad_clip > 0) {
      torch::nn::utils::clip_grad_norm_(network_->parameters(), config_.grad_clip);
    }
    generator_optimizer_->step();

    // Discriminator: real windows of B's clips vs the detached A -> B outputs,
    // skipped when its verdict has no weight, and (NKN's balancing) while the
    // running score of the fakes is at or below the margin: D is then winning.
    torch::Tensor d_loss = torch::zeros({});
    bool d_updated = false;
    if (adversarial) {
      fake_score_ = 0.99 * fake_score_ + 0.01 * torch::sigmoid(fake_logits.detach()).mean().item<double>();
    }
    if (adversarial && (config_.discriminator_margin == 0.0 || fake_score_ > config_.discriminator_margin)) {
      const torch::Tensor p_real =
          x_real.narrow(-1, 0, kPoseFeatureSize).reshape({batch, window, 22, 3});
      const torch::Tensor v_real = x_real.narrow(-1, kPoseFeatureSize, kVelocityFeatureSize);
      discriminator_optimizer_->zero_grad();
      torch::Tensor real_logits =
          discriminator_->Score(NormalizePose(p_real), NormalizeVelocity(v_real), s_b_norm);
      torch::Tensor fake_logits_d = discriminator_->Score(
          NormalizePose(ab.positions.detach()), NormalizeVelocity(ab.velocity.detach()), s_b_norm);
      d_loss = DiscriminatorLoss(real_logits, fake_logits_d);
      d_loss.backward();
      if (config_.grad_clip > 0) {
        torch::nn::utils::clip_grad_norm_(discriminator_->parameters(), config_.grad_clip);
      }
      discriminator_optimizer_->step();
      d_updated = true;
    }

    scalars = terms.Scalars();
    scalars.emplace_back("discriminator", d_loss.item<double>());
    scalars.emplace_back("fake_score", fake_score_);
    scalars.emplace_back("discriminator_updated", d_updated ? 1.0 : 0.0);
    scalars.emplace_back("same_fraction", double(same_rows.size()) / double(batch));
    scalars.emplace_back("learning_rate", learning_rate);
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat("training step ", step_ + 1, " failed: ", e.what_without_backtrace()));
  }
  ++step_;
  return scalars;
}

ValidationScores Trainer::Validate() { return ScoreWindows(validation_items_); }

ValidationScores Trainer::ScoreWindows(const std::vector<ScoredWindow>& windows) {
  ValidationScores scores;
  if (windows.empty()) return scores;
  torch::NoGradGuard no_grad;
  const bool was_training = network_->is_training();
  network_->eval();
  // Batches of equal window length.
  std::map<int, std::vector<const ScoredWindow*>> by_length;
  for (const ScoredWindow& w : windows) by_length[w.range.length].push_back(&w);
  std::set<std::pair<int, int>> pairs;
  double position_sum = 0.0, velocity_sum = 0.0;
  double position_count = 0.0, velocity_count = 0.0;
  constexpr size_t kMaxBatch = 32;
  for (const auto& [length, items] : by_length) {
    for (size_t begin = 0; begin < items.size(); begin += kMaxBatch) {
      const size_t end = std::min(items.size(), begin + kMaxBatch);
      std::vector<torch::Tensor> xa, qa, sa, sb, xb;
      for (size_t k = begin; k < end; ++k) {
        const ScoredWindow& item = *items[k];
        xa.push_back(Window(item.a, item.range.start, length));
        if (config_.network.residual()) qa.push_back(CopyWindow(item.a, item.range.start, length));
        xb.push_back(Window(item.b, item.range.start, length));
        sa.push_back(clip_s_[item.a]);
        sb.push_back(clip_s_[item.b]);
        pairs.insert({item.a, item.b});
      }
      const torch::Tensor x_b = torch::stack(xb);
      const int64_t n = x_b.size(0);
      NknOutput out = network_->Forward(torch::stack(xa), torch::stack(sa), torch::stack(sb),
                                        EncoderPass::kWholeSequence,
                                        qa.empty() ? torch::Tensor() : torch::stack(qa));
      const torch::Tensor p_truth = x_b.narrow(-1, 0, kPoseFeatureSize).reshape({n, length, 22, 3});
      const torch::Tensor v_truth = x_b.narrow(-1, kPoseFeatureSize, kVelocityFeatureSize);
      position_sum += (out.positions - p_truth).pow(2).sum().item<double>();
      velocity_sum += (out.velocity - v_truth).pow(2).sum().item<double>();
      position_count += static_cast<double>(p_truth.numel());
      velocity_count += static_cast<double>(v_truth.numel());
      scores.windows += static_cast<int>(n);
    }
  }
  if (was_training) network_->train();
  scores.pairs = static_cast<int>(pairs.size());
  scores.position_mse = position_sum / position_count;
  scores.velocity_mse = velocity_sum / velocity_count;
  return scores;
}

std::vector<Trainer::ScoredWindow> Trainer::TrainingWindowsOf(int a_character,
                                                               int b_character) const {
  std::vector<ScoredWindow> windows;
  for (int a : character_clips_[a_character]) {
    const int b = a_character == b_character ? a : PairedClip(a, b_character);
    if (b < 0) continue;
    for (const WindowRange& range :
         TrainingWindowRanges(dataset_.clips[a].frame_count, config_.window,
                              std::max(1, config_.window / 2))) {
      windows.push_back({a, b, range});
    }
  }
  return windows;
}

absl::StatusOr<std::string> Trainer::SaveCheckpoint(const ValidationScores& scores) {
  Manifest manifest;
  manifest.variant = network_->config().variant;
  manifest.network_config = NetworkConfigToJson(network_->config());
  manifest.normalization = network_->normalization();
  manifest.source = SkeletonSpec::Any();
  manifest.target = SkeletonSpec::Any();
  manifest.training_step = step_;
  std::vector<std::string> held_out_motions = config_.held_out_motions;
  for (const std::string& m : validation_motions_) {
    if (!Contains(held_out_motions, m)) held_out_motions.push_back(m);
  }
  manifest.data = nlohmann::json{
      {"root", paths_.data_dir},
      {"characters", training_characters_},
      {"held_out_characters", config_.held_out_characters},
      {"motions", config_.motions},
      {"held_out_motions", held_out_motions},
      {"validation_motions", validation_motions_},
      {"fps", config_.fps},
      {"facing_time_constant_s", dataset_.spec.facing_time_constant_s},
      {"window", config_.window},
      {"training_clips", train_clips_.size()},
      {"joint_map", "auto"},
      {"training_config", TrainingConfigToJson(config_)},
  };
  manifest.validation_scores = scores.ToJson();
  ASSIGN_OR_RETURN(
      std::string dir,
      CheckpointWriter::WriteVersion(
          paths_.models_dir, config_.model_name, std::nullopt, std::move(manifest),
          [this](const std::string& weights_path) -> absl::Status {
            torch::serialize::OutputArchive archive;
            network_->save(archive);
            RETURN_IF_ERROR(SaveArchive(archive, weights_path, "the network"));
            return SaveTrainingState(
                (fs::path(weights_path).parent_path() / kTrainingStateFile).string());
          }));
  last_version_dir_ = dir;
  return dir;
}

void Trainer::AppendLog(const nlohmann::json& line) {
  absl::StatusOr<std::string> dir = ModelDir(paths_.models_dir, config_.model_name);
  if (!dir.ok()) return;
  std::error_code ec;
  fs::create_directories(*dir, ec);
  std::ofstream log(fs::path(*dir) / kTrainLogFile, std::ios::app);
  log << line.dump() << "\n";
}

absl::StatusOr<std::string> Trainer::Run() {
  if (step_ >= config_.steps) {
    if (out_) {
      *out_ << "nothing to do: the model is at step " << step_ << " of " << config_.steps << "\n";
    }
    return last_version_dir_;
  }
  const int64_t start_step = step_;
  std::vector<std::pair<std::string, double>> sums;
  int64_t interval_steps = 0;
  double interval_seconds = 0.0;
  double rate = 0.0;
  const double start_time = NowSeconds();
  if (out_) {
    *out_ << "training " << config_.model_name << " from step " << step_ << " to " << config_.steps
          << " on " << device_.str() << "\n";
    out_->flush();
  }
  while (step_ < config_.steps) {
    const auto t0 = std::chrono::steady_clock::now();
    ASSIGN_OR_RETURN(auto terms, TrainStep());
    interval_seconds +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (sums.empty()) {
      sums = terms;
    } else {
      for (size_t i = 0; i < sums.size(); ++i) sums[i].second += terms[i].second;
    }
    ++interval_steps;
    std::vector<std::pair<std::string, double>> means = sums;
    for (auto& [name, value] : means) value /= double(interval_steps);
    const double current_rate = interval_seconds > 0 ? interval_steps / interval_seconds : 0.0;
    const bool log_now = step_ % config_.log_interval == 0 || step_ == config_.steps;
    if (err_ && progress_in_place_) {
      *err_ << "\r" << FormatProgress(step_, config_.steps, rate > 0 ? rate : current_rate, means)
            << "\x1b[K";
      err_->flush();
    }
    if (log_now) {
      rate = current_rate;
      if (err_ && !progress_in_place_) {
        *err_ << FormatProgress(step_, config_.steps, rate, means) << "\n";
        err_->flush();
      }
      nlohmann::json line{{"step", step_},
                          {"time", NowSeconds()},
                          {"elapsed_s", NowSeconds() - start_time},
                          {"steps_per_s", rate}};
      for (const auto& [name, value] : means) line[name] = value;
      AppendLog(line);
      sums.clear();
      interval_steps = 0;
      interval_seconds = 0.0;
    }
    if (step_ % config_.checkpoint_interval == 0 || step_ == config_.steps) {
      const ValidationScores scores = Validate();
      ASSIGN_OR_RETURN(std::string dir, SaveCheckpoint(scores));
      AppendLog({{"step", step_},
                 {"time", NowSeconds()},
                 {"validation", scores.ToJson()},
                 {"checkpoint", dir}});
      if (err_ && progress_in_place_) *err_ << "\n";
      if (out_) {
        *out_ << absl::StrFormat(
            "step %d: checkpoint %s (validation position MSE %.4g, velocity MSE %.4g over %d "
            "windows)\n",
            step_, dir, scores.position_mse, scores.velocity_mse, scores.windows);
        out_->flush();
      }
    }
  }
  if (out_) {
    *out_ << "done: " << (step_ - start_step) << " steps, now at step " << step_ << "\n";
  }
  return last_version_dir_;
}

}  // namespace retarget
