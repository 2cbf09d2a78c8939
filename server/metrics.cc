#include "server/metrics.h"

#include <sys/resource.h>

#include <httplib.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace retarget {

Histogram::Histogram(std::vector<double> bounds)
    : bounds_(std::move(bounds)), counts_(bounds_.size() + 1, 0) {}

void Histogram::Observe(double value) {
  std::lock_guard<std::mutex> lock(mu_);
  size_t i = 0;
  while (i < bounds_.size() && value > bounds_[i]) ++i;
  ++counts_[i];
  sum_ += value;
  ++count_;
}

void Histogram::Render(const std::string& name, const std::string& help, std::string* out) const {
  std::lock_guard<std::mutex> lock(mu_);
  absl::StrAppend(out, "# HELP ", name, " ", help, "\n# TYPE ", name, " histogram\n");
  int64_t cumulative = 0;
  for (size_t i = 0; i < bounds_.size(); ++i) {
    cumulative += counts_[i];
    absl::StrAppend(out, name, "_bucket{le=\"", bounds_[i], "\"} ", cumulative, "\n");
  }
  cumulative += counts_.back();
  absl::StrAppend(out, name, "_bucket{le=\"+Inf\"} ", cumulative, "\n", name, "_sum ", sum_, "\n",
                  name, "_count ", count_, "\n");
}

Metrics::Metrics()
    : batch_size({1, 2, 4, 8, 16, 32, 64, 128, 256}),
      queue_latency_us({50, 100, 250, 500, 1000, 2500, 5000, 10000, 25000, 100000}),
      compute_latency_us({50, 100, 250, 500, 1000, 2500, 5000, 10000, 25000, 100000}) {}

void Metrics::RecordLoad(const std::string& model, bool ok) {
  std::lock_guard<std::mutex> lock(mu_);
  auto& [loads, failures] = loads_[model];
  ++loads;
  if (!ok) ++failures;
}

std::string Metrics::Render() const {
  std::string out;
  // `value`: a count, or a number of seconds already formatted.
  auto gauge = [&out](const char* name, const char* type, const char* help, const auto& value) {
    absl::StrAppend(&out, "# HELP ", name, " ", help, "\n# TYPE ", name, " ", type, "\n", name, " ",
                    value, "\n");
  };
  gauge("retarget_open_streams", "gauge", "Streams open now.", open_streams.load());
  gauge("retarget_streams_total", "counter", "Streams opened.", streams_total.load());
  gauge("retarget_frames_in_total", "counter", "Frames received.", frames_in.load());
  gauge("retarget_frames_out_total", "counter", "Retargeted frames sent.", frames_out.load());
  gauge("retarget_frames_skipped_total", "counter",
        "Stream frames skipped: they could not be answered by their stream's deadline "
        "(--answer-deadline-periods) while a newer frame waited.",
        frames_skipped.load());
  gauge("retarget_frames_held_total", "counter",
        "Late newest stream frames held for the next frame of their stream (which was "
        "stepped in their place when it came within a period; else they were stepped).",
        frames_held.load());
  gauge("retarget_streams_stalled_total", "counter",
        "Streams cancelled because the client read no answer for --write-timeout-s.",
        streams_stalled.load());
  // Microsecond resolution: StrAppend's six significant digits would lose it.
  const auto seconds = [](double value) { return absl::StrFormat("%.6f", value); };
  gauge("retarget_step_cpu_seconds_total", "counter",
        "CPU time of the inference thread inside network steps.", seconds(step_cpu_ns.load() * 1e-9));
  rusage usage{};
  if (getrusage(RUSAGE_SELF, &usage) == 0) {
    const auto to_seconds = [](const timeval& t) { return t.tv_sec + t.tv_usec * 1e-6; };
    gauge("process_cpu_seconds_total", "counter", "User and system CPU time of the server process.",
          seconds(to_seconds(usage.ru_utime) + to_seconds(usage.ru_stime)));
  }
  gauge("retarget_versions_loaded", "gauge", "Model versions ready.", versions_loaded.load());
  gauge("retarget_models_dir_readable", "gauge",
        "1 when the last scan could list MODELS_DIR, 0 when not (loaded versions go on serving).",
        models_dir_readable.load());
  batch_size.Render("retarget_batch_size", "Streams stepped per batch.", &out);
  queue_latency_us.Render("retarget_queue_latency_us", "Frame wait before its batch, us.", &out);
  compute_latency_us.Render("retarget_compute_latency_us", "Batch step time, us.", &out);
  std::lock_guard<std::mutex> lock(mu_);
  absl::StrAppend(&out, "# HELP retarget_model_loads_total Load attempts per model.\n",
                  "# TYPE retarget_model_loads_total counter\n");
  for (const auto& [model, counts] : loads_) {
    absl::StrAppend(&out, "retarget_model_loads_total{model=\"", model, "\"} ", counts.first, "\n");
  }
  absl::StrAppend(&out, "# HELP retarget_model_load_failures_total Failed loads per model.\n",
                  "# TYPE retarget_model_load_failures_total counter\n");
  for (const auto& [model, counts] : loads_) {
    absl::StrAppend(&out, "retarget_model_load_failures_total{model=\"", model, "\"} ",
                    counts.second, "\n");
  }
  return out;
}

struct MetricsHttpServer::Impl {
  httplib::Server server;
};

MetricsHttpServer::MetricsHttpServer(const Metrics* metrics)
    : metrics_(metrics), impl_(std::make_unique<Impl>()) {}

MetricsHttpServer::~MetricsHttpServer() { Stop(); }

absl::Status MetricsHttpServer::Start(const std::string& address) {
  const size_t colon = address.rfind(':');
  int port = 0;
  if (colon == std::string::npos || !absl::SimpleAtoi(address.substr(colon + 1), &port)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--metrics-listen: '", address, "' is not HOST:PORT"));
  }
  const std::string host = address.substr(0, colon);
  // Only GET and HEAD are served, and a request body is never read: anything
  // else is answered 405 before its body (cpp-httplib would otherwise buffer
  // a body of any size before routing it), and the connection is closed, since
  // the unread body would be taken for the next request.
  impl_->server.set_payload_max_length(kMetricsPayloadMaxBytes);
  impl_->server.set_pre_routing_handler(
      [](const httplib::Request& request, httplib::Response& response) {
        if (request.method == "GET" || request.method == "HEAD") {
          return httplib::Server::HandlerResponse::Unhandled;
        }
        response.status = 405;
        response.set_header("Allow", "GET, HEAD");
        response.set_header("Connection", "close");
        return httplib::Server::HandlerResponse::Handled;
      });
  impl_->server.Get("/metrics", [this](const httplib::Request&, httplib::Response& response) {
    response.set_content(metrics_->Render(), "text/plain; version=0.0.4");
  });
  if (port == 0) {
    port_ = impl_->server.bind_to_any_port(host);
  } else {
    port_ = impl_->server.bind_to_port(host, port) ? port : -1;
  }
  if (port_ < 0) {
    return absl::UnavailableError(absl::StrCat("--metrics-listen: cannot bind ", address));
  }
  thread_ = std::thread([this] { impl_->server.listen_after_bind(); });
  return absl::OkStatus();
}

void MetricsHttpServer::Stop() {
  if (thread_.joinable()) {
    impl_->server.stop();
    thread_.join();
  }
}

}  // namespace retarget
