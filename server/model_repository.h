// The server's models: watches MODELS_DIR/<name>/<version>/ (polling), loads
// each new version in a background thread, checks it with one step on zeros
// and only then makes it servable. A version that fails to load is recorded as
// FAILED (with the reason) and never replaces a good one. A version removed
// from disk is dropped from the map; streams that hold it keep it alive
// (shared_ptr<const RetargetModel>) until the last one ends.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "model/core/body_ratios.h"
#include "model/nn/precision.h"

namespace retarget {

class RetargetModel;

enum class VersionState { kLoading, kReady, kFailed };

struct VersionInfo {
  int64_t version = 0;
  VersionState state = VersionState::kLoading;
  std::string failure_reason;
  std::string source_skeleton;  // "any" or the skeleton's label
  std::string target_skeleton;
  int64_t training_step = 0;
  std::optional<TrustRegion> trust_region;  // the model's, when it has one
};

struct ModelInfo {
  std::string name;
  std::vector<VersionInfo> versions;  // ascending
};

struct ModelRepositoryOptions {
  std::string models_dir;
  std::string device = "auto";  // ParseDevice spelling
  std::string precision = "auto";  // ParsePrecision spelling, resolved for the device
  std::chrono::milliseconds poll_interval{250};
  // The loader thread's nice value (0, or below the server's own: the
  // server's). Loading a version
  // (read, SHA-256, check) competes with the gRPC and inference threads for
  // the cores; at a lower priority it takes idle time first, so a reload under
  // load moves the streams' latency less. 5 (a third of a default thread's
  // share when they compete) met both reload targets at 8 live streams on a
  // 2-core Zen 3: served in 1.1-1.5 s, swap p99 1.3-1.4x steady, where 0 gave
  // 0.6 s and 1.7-2.0x and 10 gave 2.2-2.8 s and 1.0-1.4x (docs/BENCHMARKS.md
  // "Hot reload at a lower priority").
  int loader_nice = 5;
  // A version that failed to load from a folder that has not changed since
  // (a transient failure: memory, a file still being written) is tried again
  // after this, then after twice as long each time, up to 20 times it.
  std::chrono::milliseconds failed_retry{30000};
};

class ModelRepository {
 public:
  // Called after each load attempt (on the loader thread).
  using LoadListener = std::function<void(const std::string& name, int64_t version, bool ok)>;

  // InvalidArgument / FailedPrecondition for a bad device spec.
  static absl::StatusOr<std::unique_ptr<ModelRepository>> Create(ModelRepositoryOptions options);
  ~ModelRepository();

  void set_load_listener(LoadListener listener) { listener_ = std::move(listener); }
  // Called at the end of every scan (on the scanning thread), changed or not:
  // removals and unreadable folders show in health and metrics at once.
  using ScanListener = std::function<void()>;
  void set_scan_listener(ScanListener listener) { scan_listener_ = std::move(listener); }

  // One synchronous scan: loads every new version (and a FAILED one whose
  // folder changed since), drops removed ones. A models folder that cannot be
  // listed changes nothing (scan_error says why).
  void ScanOnce();
  // Starts / stops the background watcher (ScanOnce every poll_interval).
  void Start();
  void Stop();

  // `version` 0: the newest READY version. NotFound for an unknown model or a
  // version that is not ready (the message says which, and why if it failed),
  // naming the request's field: `field`.model or `field`.version.
  absl::StatusOr<std::shared_ptr<const RetargetModel>> Get(const std::string& name,
                                                           int64_t version,
                                                           const std::string& field = "open") const;
  // The newest ready version of every model, by name.
  std::vector<std::pair<std::string, std::shared_ptr<const RetargetModel>>> NewestReady() const;

  std::vector<ModelInfo> List() const;
  bool AnyReady() const;
  // "cpu", "cuda:0".
  const std::string& device_name() const { return device_name_; }
  // The GRUs' arithmetic every version is loaded with.
  Precision precision() const { return precision_; }
  int64_t versions_loaded() const;
  // Why the last scan could not read MODELS_DIR (empty when it could): the
  // loaded versions go on serving meanwhile, none is taken for removed.
  std::string scan_error() const;

 private:
  struct Entry {
    VersionInfo info;
    std::shared_ptr<const RetargetModel> model;  // set when ready
    // FAILED: the folder's files (names, sizes, times) when the load failed; a
    // folder fixed in place differs and is loaded again.
    std::string failed_stamp;
    std::chrono::steady_clock::time_point failed_at;
    int failures = 0;  // loads failed in a row on this folder
  };
  using Clock = std::chrono::steady_clock;
  struct DeviceHolder;

  ModelRepository(ModelRepositoryOptions options, std::unique_ptr<DeviceHolder> device,
                  std::string device_name);

  ModelRepositoryOptions options_;
  std::unique_ptr<DeviceHolder> device_;
  std::string device_name_;
  Precision precision_ = Precision::kFloat32;
  LoadListener listener_;
  ScanListener scan_listener_;

  mutable std::mutex mu_;
  std::map<std::string, std::map<int64_t, Entry>> models_;  // guarded by mu_
  std::string scan_error_;                                  // guarded by mu_
  std::mutex scan_mu_;                                      // one scan at a time

  std::mutex watcher_mu_;
  std::condition_variable watcher_cv_;
  bool stop_ = false;
  std::thread watcher_;
  bool stopping();  // stop_, read under watcher_mu_
  void ScanLocked();  // ScanOnce's work, under scan_mu_
};

}  // namespace retarget
