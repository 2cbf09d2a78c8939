#include "server/model_repository.h"

#include <pthread.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <set>

#include <torch/torch.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "model/checkpoint/checkpoint_store.h"
#include "model/core/features.h"
#include "model/core/joint_map.h"
#include "model/core/procedural.h"
#include "model/nn/device.h"
#include "model/nn/retarget_model.h"
#include "server/thread_policy.h"

namespace retarget {

struct ModelRepository::DeviceHolder {
  torch::Device device;
};

namespace {

std::string SpecLabel(const SkeletonSpec& spec) {
  if (spec.any) return "any";
  return spec.name.empty() ? "fixed" : spec.name;
}

// The skeleton vector of the procedural average humanoid: a real body (the
// residual variant's body ratios need hips above the feet; zeros have none).
std::vector<float> CheckSkeleton() {
  const Skeleton skeleton = MakeHumanoid(HumanoidProportions{});
  absl::StatusOr<JointMap> map = MapToCanonical(skeleton);
  if (!map.ok()) return std::vector<float>(kCanonicalJointCount * 3, 0.0f);
  return SkeletonVector(CanonicalRestTransforms(skeleton, *map));
}

// One step on zero features (identity rotations) for a real body must give
// finite outputs of the expected shapes.
absl::Status CheckModel(const RetargetModel& model) {
  try {
    torch::NoGradGuard no_grad;
    const auto options = torch::TensorOptions().dtype(torch::kFloat32).device(model.device());
    const torch::Tensor x = torch::zeros({1, kFrameFeatureSize}, options);
    std::vector<float> body = CheckSkeleton();
    const torch::Tensor s =
        torch::from_blob(body.data(), {1, kCanonicalJointCount * 3}, torch::kFloat32).to(options);
    // Identity copy rotations: what the residual variant also needs (nkn ignores them).
    torch::Tensor copy_rotations = torch::zeros({1, kCanonicalJointCount, 4}, options);
    copy_rotations.select(2, 0).fill_(1.0);
    StepResult result = model.Step(x, s, model.InitialState(1), s, copy_rotations);
    if (result.rotations.size(0) != 1 || !torch::isfinite(result.rotations).all().item<bool>() ||
        !torch::isfinite(result.velocity).all().item<bool>() ||
        !torch::isfinite(result.height).all().item<bool>()) {
      return absl::FailedPreconditionError("check step gave non-finite or misshaped outputs");
    }
  } catch (const std::exception& e) {
    return absl::FailedPreconditionError(absl::StrCat("check step threw: ", e.what()));
  }
  return absl::OkStatus();
}

// A version folder's files as "name size mtime;" each, in name order: what
// tells a folder fixed in place from the one that failed.
std::string FolderStamp(const std::string& path) {
  std::error_code ec;
  std::set<std::string> rows;
  for (std::filesystem::directory_iterator it(path, ec), end; !ec && it != end;
       it.increment(ec)) {
    std::error_code size_ec, time_ec;
    const auto size = it->file_size(size_ec);
    const auto time = it->last_write_time(time_ec);
    rows.insert(absl::StrCat(it->path().filename().string(), " ", size_ec ? 0 : size, " ",
                             time_ec ? 0 : time.time_since_epoch().count(), ";"));
  }
  std::string stamp = ec ? "unreadable" : "";
  for (const std::string& row : rows) stamp += row;
  return stamp;
}

// What a model loaded for bf16 runs its GRUs in (the load measured it), for
// the load's log line; empty for float32.
std::string Bf16Note(const RetargetModel& model) {
  if (model.precision() != Precision::kBFloat16) return "";
  const int64_t from = model.bf16_from_batch();
  if (from == NknNetwork::kBf16Never) {
    return " (GRUs in float32: bf16 measured no faster by a batch of 16 on this CPU)";
  }
  const char* path = model.bf16_through_kernel() ? "the AVX512-BF16 kernel" : "LibTorch's GRU";
  return from == 1 ? absl::StrCat(" (GRUs in bf16: ", path, ")")
                   : absl::StrCat(" (bf16 GRUs from a batch of ", from, ": ", path, ")");
}

}  // namespace

absl::StatusOr<std::unique_ptr<ModelRepository>> ModelRepository::Create(
    ModelRepositoryOptions options) {
  absl::StatusOr<torch::Device> device = ParseDevice(options.device);
  if (!device.ok()) return device.status();
  absl::StatusOr<Precision> precision = ParsePrecision(options.precision, device->is_cuda());
  if (!precision.ok()) return precision.status();
  const std::string name = device->str();
  auto repository = std::unique_ptr<ModelRepository>(new ModelRepository(
      std::move(options), std::make_unique<DeviceHolder>(DeviceHolder{*device}), name));
  repository->precision_ = *precision;
  return repository;
}

ModelRepository::ModelRepository(ModelRepositoryOptions options,
                                 std::unique_ptr<DeviceHolder> device, std::string device_name)
    : options_(std::move(options)),
      device_(std::move(device)),
      device_name_(std::move(device_name)) {}

ModelRepository::~ModelRepository() { Stop(); }

void ModelRepository::ScanOnce() {
  std::lock_guard<std::mutex> scan_lock(scan_mu_);
  ScanLocked();
  if (scan_listener_) scan_listener_();
}

void ModelRepository::ScanLocked() {
  std::map<std::string, std::vector<int64_t>> on_disk;
  std::set<std::string> unreadable;  // models whose folder could not be listed: left as they are
  absl::StatusOr<std::vector<std::string>> names = ListModels(options_.models_dir);
  {
    std::lock_guard<std::mutex> lock(mu_);
    const std::string error = names.ok() ? "" : std::string(names.status().ToString());
    if (error != scan_error_ && !error.empty()) {
      std::cerr << "retarget-server: cannot list the models folder (" << error
                << "); the loaded versions go on serving\n";
    }
    scan_error_ = error;
  }
  if (!names.ok()) return;  // a failed listing is not a removal
  for (const std::string& name : *names) {
    absl::StatusOr<std::vector<int64_t>> versions = ListVersions(options_.models_dir, name);
    if (versions.ok()) {
      on_disk[name] = *versions;
    } else {
      unreadable.insert(name);
    }
  }
  // Drop versions that left the disk; note the new ones as loading.
  std::vector<std::pair<std::string, int64_t>> to_load;
  struct Failed {
    std::string name;
    int64_t version;
    std::string stamp;
    Clock::time_point at;
    int failures;
  };
  std::vector<Failed> failed;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto model = models_.begin(); model != models_.end();) {
      if (unreadable.count(model->first) != 0) {
        ++model;
        continue;
      }
      auto disk = on_disk.find(model->first);
      for (auto version = model->second.begin(); version != model->second.end();) {
        const bool present = disk != on_disk.end() &&
                             std::find(disk->second.begin(), disk->second.end(), version->first) !=
                                 disk->second.end();
        if (!present && version->second.info.state != VersionState::kLoading) {
          std::cerr << "retarget-server: model " << model->first << " version " << version->first
                    << " removed; unloaded when its last stream ends\n";
          version = model->second.erase(version);
        } else {
          ++version;
        }
      }
      model = model->second.empty() ? models_.erase(model) : std::next(model);
    }
    for (const auto& [name, versions] : on_disk) {
      for (const int64_t version : versions) {
        auto& entries = models_[name];
        if (auto known = entries.find(version); known != entries.end()) {
          if (known->second.info.state == VersionState::kFailed) {
            failed.push_back({name, version, known->second.failed_stamp, known->second.failed_at,
                              known->second.failures});
          }
          continue;
        }
        Entry entry;
        entry.info.version = version;
        entries.emplace(version, std::move(entry));
        to_load.emplace_back(name, version);
      }
    }
  }
  // A failed version is tried again once its folder has changed, or, the same
  // folder, after options_.failed_retry doubling per failure (up to 20 times
  // it). The folders are read here, not under mu_: a stamp is directory I/O.
  const Clock::time_point now = Clock::now();
  for (const Failed& f : failed) {
    const auto backoff = std::min(options_.failed_retry * (1 << std::min(f.failures - 1, 5)),
                                  options_.failed_retry * 20);
    const bool changed =
        FolderStamp(absl::StrCat(options_.models_dir, "/", f.name, "/", f.version)) != f.stamp;
    if (!changed && now - f.at < backoff) continue;
    std::lock_guard<std::mutex> lock(mu_);
    auto entries = models_.find(f.name);
    if (entries == models_.end()) continue;
    auto entry = entries->second.find(f.version);
    if (entry == entries->second.end() || entry->second.info.state != VersionState::kFailed) {
      continue;
    }
    entry->second.info.state = VersionState::kLoading;
    entry->second.info.failure_reason.clear();
    if (changed) entry->second.failures = 0;
    to_load.emplace_back(f.name, f.version);
  }
  for (const auto& [name, version] : to_load) {
    if (stopping()) break;  // a shutdown does not wait for the loads still to come
    const std::string path = absl::StrCat(options_.models_dir, "/", name, "/", version);
    const std::string stamp = FolderStamp(path);
    absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
        RetargetModel::Load(path, device_->device, precision_);
    absl::Status status = model.status();
    if (status.ok()) status = CheckModel(**model);
    {
      std::lock_guard<std::mutex> lock(mu_);
      auto entries = models_.find(name);
      if (entries == models_.end()) continue;
      auto entry = entries->second.find(version);
      if (entry == entries->second.end()) continue;
      VersionInfo& info = entry->second.info;
      if (status.ok()) {
        info.state = VersionState::kReady;
        info.source_skeleton = SpecLabel((*model)->manifest().source);
        info.target_skeleton = SpecLabel((*model)->manifest().target);
        info.training_step = (*model)->manifest().training_step;
        info.trust_region = (*model)->config().trust();
        entry->second.model = *model;
      } else {
        info.state = VersionState::kFailed;
        // Said to any client (ListModels): the server's own paths left out.
        info.failure_reason = absl::StrReplaceAll(
            status.ToString(), {{absl::StrCat(options_.models_dir, "/"), ""}});
        entry->second.failed_stamp = stamp;
        entry->second.failed_at = Clock::now();
        ++entry->second.failures;
      }
    }
    if (status.ok()) {
      std::cerr << "retarget-server: loaded model " << name << " version " << version << " on "
                << device_name_ << Bf16Note(**model) << "\n";
    } else {
      std::cerr << "retarget-server: model " << name << " version " << version
                << " failed to load: " << status << "\n";
    }
    if (listener_) listener_(name, version, status.ok());
  }
}

bool ModelRepository::stopping() {
  std::lock_guard<std::mutex> lock(watcher_mu_);
  return stop_;
}

std::string ModelRepository::scan_error() const {
  std::lock_guard<std::mutex> lock(mu_);
  return scan_error_;
}

void ModelRepository::Start() {
  std::lock_guard<std::mutex> lock(watcher_mu_);
  if (watcher_.joinable()) return;
  stop_ = false;
  watcher_ = std::thread([this] {
    // Loading runs here, off the gRPC threads; one intra-op thread keeps it
    // from fighting the inference thread for the cores, and a nice value
    // below theirs lets them go first (Linux: per thread).
    torch::set_num_threads(1);
    pthread_setname_np(pthread_self(), "model-loader");
    LowerThisThreadsPriority("loader", options_.loader_nice);
    std::unique_lock<std::mutex> lock(watcher_mu_);
    while (!stop_) {
      lock.unlock();
      ScanOnce();
      lock.lock();
      watcher_cv_.wait_for(lock, options_.poll_interval, [this] { return stop_; });
    }
  });
}

void ModelRepository::Stop() {
  {
    std::lock_guard<std::mutex> lock(watcher_mu_);
    stop_ = true;
  }
  watcher_cv_.notify_all();
  if (watcher_.joinable()) watcher_.join();
}

absl::StatusOr<std::shared_ptr<const RetargetModel>> ModelRepository::Get(
    const std::string& name, int64_t version, const std::string& field) const {
  std::lock_guard<std::mutex> lock(mu_);
  auto entries = models_.find(name);
  if (entries == models_.end()) {
    return absl::NotFoundError(absl::StrCat(field, ".model: unknown model '", name, "'"));
  }
  if (version == 0) {
    for (auto it = entries->second.rbegin(); it != entries->second.rend(); ++it) {
      if (it->second.model != nullptr) return it->second.model;
    }
    return absl::NotFoundError(absl::StrCat(field, ".model: model '", name, "' has no ready version"));
  }
  auto entry = entries->second.find(version);
  if (entry == entries->second.end()) {
    return absl::NotFoundError(
        absl::StrCat(field, ".version: model '", name, "' has no version ", version));
  }
  if (entry->second.model == nullptr) {
    return absl::NotFoundError(
        absl::StrCat(field, ".version: model '", name, "' version ", version, " is not ready",
                     entry->second.info.state == VersionState::kFailed
                         ? absl::StrCat(" (failed: ", entry->second.info.failure_reason, ")")
                         : std::string(" (loading)")));
  }
  return entry->second.model;
}

std::vector<std::pair<std::string, std::shared_ptr<const RetargetModel>>>
ModelRepository::NewestReady() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<std::pair<std::string, std::shared_ptr<const RetargetModel>>> out;
  for (const auto& [name, entries] : models_) {
    for (auto it = entries.rbegin(); it != entries.rend(); ++it) {
      if (it->second.model != nullptr) {
        out.emplace_back(name, it->second.model);
        break;
      }
    }
  }
  return out;
}

std::vector<ModelInfo> ModelRepository::List() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<ModelInfo> out;
  for (const auto& [name, entries] : models_) {
    ModelInfo info;
    info.name = name;
    for (const auto& [version, entry] : entries) info.versions.push_back(entry.info);
    out.push_back(std::move(info));
  }
  return out;
}

bool ModelRepository::AnyReady() const {
  std::lock_guard<std::mutex> lock(mu_);
  for (const auto& [name, entries] : models_) {
    for (const auto& [version, entry] : entries) {
      if (entry.model != nullptr) return true;
    }
  }
  return false;
}

int64_t ModelRepository::versions_loaded() const {
  std::lock_guard<std::mutex> lock(mu_);
  int64_t n = 0;
  for (const auto& [name, entries] : models_) {
    for (const auto& [version, entry] : entries) n += entry.model != nullptr;
  }
  return n;
}

}  // namespace retarget
