// A real retarget-server child process for the benchmarks: started on
// loopback ports it picks itself (port 0), watched through /proc and its
// /metrics endpoint, stopped with SIGTERM. No LibTorch, no gRPC here.
#pragma once

#include <sys/types.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace retarget::bench {

// /proc/PID/status, in KiB.
struct MemoryUsage {
  long rss_kb = 0;  // VmRSS
  long hwm_kb = 0;  // VmHWM (peak RSS)
};

// Runs this process (its threads created from now on) on `cpus` only; false
// with errno set when the kernel refuses (e.g. a CPU that is not there).
bool PinTo(const std::vector<int>& cpus);

class ServerProcess {
 public:
  // Runs `binary --models MODELS_DIR --listen 127.0.0.1:0 --metrics-listen
  // 127.0.0.1:0 EXTRA_ARGS...` with stderr in `log_path` and waits (up to
  // `timeout_s`) for its "listening on port" line. Unavailable with the log's
  // tail when it exits or does not start in time. Non-empty `cpus`: the child
  // runs on those CPUs only (sched_setaffinity before exec).
  static absl::StatusOr<std::unique_ptr<ServerProcess>> Start(
      const std::string& binary, const std::string& models_dir,
      const std::vector<std::string>& extra_args, const std::string& log_path,
      double timeout_s = 30.0, const std::vector<int>& cpus = {});
  ~ServerProcess();  // Stop()

  pid_t pid() const { return pid_; }
  int port() const { return port_; }
  std::string address() const;

  absl::StatusOr<MemoryUsage> Memory() const;
  // User + system CPU seconds of the server so far (/proc/PID/stat): read by
  // the bench itself, so any server binary can be compared.
  absl::StatusOr<double> CpuSeconds() const;
  // Context switches of all the server's threads so far, voluntary and not
  // (/proc/PID/task/*/status): what a frame's thread hand-offs cost, counted
  // in a unit the host's speed does not change.
  absl::StatusOr<int64_t> ContextSwitches() const;
  // GET /metrics: every unlabelled sample ("name value") by name.
  absl::StatusOr<std::map<std::string, double>> Metrics() const;

  // SIGTERM and wait; the exit status (0 = a clean drain), -1 when killed.
  int Stop(double grace_s = 20.0);

 private:
  ServerProcess() = default;

  pid_t pid_ = -1;
  int port_ = 0;
  int metrics_port_ = 0;
  std::string log_path_;
};

// The last `max_bytes` of a file (a log, for error messages).
std::string FileTail(const std::string& path, size_t max_bytes = 2000);

}  // namespace retarget::bench
