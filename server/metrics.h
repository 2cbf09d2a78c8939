// Server metrics in the Prometheus text format, served by a small HTTP server
// (cpp-httplib) on a port of its own.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"

namespace retarget {

class Histogram {
 public:
  explicit Histogram(std::vector<double> bounds);
  void Observe(double value);
  // Appends the _bucket/_sum/_count lines of `name`.
  void Render(const std::string& name, const std::string& help, std::string* out) const;

 private:
  std::vector<double> bounds_;
  mutable std::mutex mu_;
  std::vector<int64_t> counts_;  // one per bound, plus +Inf
  double sum_ = 0.0;
  int64_t count_ = 0;
};

class Metrics {
 public:
  Metrics();

  std::atomic<int64_t> open_streams{0};
  std::atomic<int64_t> streams_total{0};
  std::atomic<int64_t> frames_in{0};
  std::atomic<int64_t> frames_out{0};
  std::atomic<int64_t> frames_skipped{0};  // waited past their stream's queue-delay bound
  std::atomic<int64_t> frames_held{0};     // late newest frames held for their successor
  std::atomic<int64_t> streams_stalled{0};  // cancelled: answers not read (--write-timeout-s)
  std::atomic<int64_t> versions_loaded{0};
  std::atomic<int64_t> models_dir_readable{1};  // 0 while MODELS_DIR cannot be listed
  // CPU time of the inference thread inside network steps (its thread clock;
  // BLAS worker threads, with --blas-threads above 1, are not in it): with the
  // process's CPU time (process_cpu_seconds_total) it says what a frame costs
  // outside the network.
  std::atomic<int64_t> step_cpu_ns{0};
  Histogram batch_size;
  Histogram queue_latency_us;
  Histogram compute_latency_us;

  void RecordLoad(const std::string& model, bool ok);
  std::string Render() const;

 private:
  mutable std::mutex mu_;
  std::map<std::string, std::pair<int64_t, int64_t>> loads_;  // model -> (loads, failures)
};

// The most of a request body the metrics endpoint reads (a GET has none):
// a larger one is refused 413 without being buffered.
inline constexpr size_t kMetricsPayloadMaxBytes = 4096;

// GET /metrics on `address` ("127.0.0.1:9090"; port 0 picks one); any other
// method is refused 405 without reading its body.
class MetricsHttpServer {
 public:
  explicit MetricsHttpServer(const Metrics* metrics);
  ~MetricsHttpServer();
  absl::Status Start(const std::string& address);
  int port() const { return port_; }
  void Stop();

 private:
  struct Impl;
  const Metrics* metrics_;
  std::unique_ptr<Impl> impl_;
  std::thread thread_;
  int port_ = 0;
};

}  // namespace retarget
