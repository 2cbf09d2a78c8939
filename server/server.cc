#include "server/server.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/resource_quota.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "server/metrics.h"
#include "server/model_repository.h"
#include "server/retargeter_service.h"
#include "server/step_batcher.h"
#include "server/token_check.h"

namespace retarget {

struct RetargetServer::Impl {
  Metrics metrics;
  std::unique_ptr<ModelRepository> repository;
  std::unique_ptr<StepBatcher> batcher;
  std::unique_ptr<RetargeterService> service;
  std::unique_ptr<grpc::Server> server;
  std::unique_ptr<MetricsHttpServer> http;
  int port = 0;
  std::mutex health_mu;
  bool shutting_down = false;  // guarded by health_mu
  bool stopped = false;

  void UpdateHealth() {
    std::lock_guard<std::mutex> lock(health_mu);
    if (server == nullptr) return;
    const bool serving = !shutting_down && repository->AnyReady();
    grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService();
    if (health == nullptr) return;
    health->SetServingStatus(serving);
    health->SetServingStatus("retarget.v1.Retargeter", serving);
  }
};

namespace {

absl::StatusOr<std::string> ReadFile(const std::string& path, const char* flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::InvalidArgumentError(absl::StrCat(flag, ": cannot read '", path, "'"));
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

int64_t DefaultMaxMemoryBytes() {
  int64_t total = static_cast<int64_t>(sysconf(_SC_PHYS_PAGES)) * sysconf(_SC_PAGE_SIZE);
  std::ifstream cgroup("/sys/fs/cgroup/memory.max");  // "max" when unlimited
  int64_t limit = 0;
  if (cgroup >> limit && limit > 0 && limit < total) total = limit;
  return total / 4;
}

RetargetServer::RetargetServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

RetargetServer::~RetargetServer() { Shutdown(std::chrono::milliseconds(0)); }

int RetargetServer::port() const { return impl_->port; }
int RetargetServer::open_streams() const { return impl_->service->open_streams(); }

int RetargetServer::open_clips() const { return impl_->service->open_clips(); }
int RetargetServer::unsent_clip_answers() const {
  return impl_->service->unsent_clip_answers();
}
Precision RetargetServer::precision() const { return impl_->repository->precision(); }
int RetargetServer::metrics_port() const {
  return impl_->http == nullptr ? 0 : impl_->http->port();
}

absl::StatusOr<std::unique_ptr<RetargetServer>> RetargetServer::Start(
    const ServerOptions& options) {
  if (options.models_dir.empty()) return absl::InvalidArgumentError("--models: required");
  if (options.max_batch < 1) return absl::InvalidArgumentError("--max-batch: must be >= 1");
  if (options.max_wait_us < 0) return absl::InvalidArgumentError("--max-wait-us: must be >= 0");
  if (options.max_joints < 1) return absl::InvalidArgumentError("--max-joints: must be >= 1");
  if (options.max_clips < 1) return absl::InvalidArgumentError("--max-clips: must be >= 1");
  if (options.loader_nice < 0 || options.loader_nice > 19) {
    return absl::InvalidArgumentError("--loader-nice: must be 0 to 19");
  }
  if (!(options.answer_deadline_periods >= 0.0) || !std::isfinite(options.answer_deadline_periods)) {
    return absl::InvalidArgumentError("--answer-deadline-periods: must be >= 0 (0: never skip)");
  }
  if (options.max_memory_bytes < 0) {
    return absl::InvalidArgumentError("--max-memory-bytes: must be >= 0 (0: the default)");
  }
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together");
  }
  auto impl = std::make_unique<Impl>();
  ModelRepositoryOptions repository_options;
  repository_options.models_dir = options.models_dir;
  repository_options.device = options.device;
  repository_options.precision = options.precision;
  repository_options.poll_interval = options.poll_interval;
  repository_options.loader_nice = options.loader_nice;
  absl::StatusOr<std::unique_ptr<ModelRepository>> repository =
      ModelRepository::Create(repository_options);
  if (!repository.ok()) return repository.status();
  impl->repository = *std::move(repository);
  Impl* raw = impl.get();
  impl->repository->set_load_listener([raw](const std::string& name, int64_t, bool ok) {
    raw->metrics.RecordLoad(name, ok);
    raw->metrics.versions_loaded = raw->repository->versions_loaded();
    raw->UpdateHealth();
  });
  impl->repository->set_scan_listener([raw] {
    raw->metrics.versions_loaded = raw->repository->versions_loaded();
    raw->metrics.models_dir_readable = raw->repository->scan_error().empty() ? 1 : 0;
    raw->UpdateHealth();
  });
  impl->batcher = std::make_unique<StepBatcher>(
      StepBatcherOptions{options.max_batch, options.max_wait_us, options.threads}, &impl->metrics);
  ServiceOptions service_options;
  service_options.max_streams = options.max_streams;
  service_options.max_clip_frames = options.max_clip_frames;
  service_options.max_joints = options.max_joints;
  service_options.max_clips = options.max_clips;
  service_options.max_response_bytes = options.max_message_bytes;
  service_options.idle_timeout = options.idle_timeout;
  service_options.write_timeout = options.write_timeout;
  service_options.answer_deadline_periods = options.answer_deadline_periods;
  service_options.token = options.token;
  service_options.opener_nice = options.loader_nice;
  impl->service = std::make_unique<RetargeterService>(impl->repository.get(), impl->batcher.get(),
                                                      &impl->metrics, service_options);

  std::string cert;
  std::string key;
  if (!options.tls_cert_file.empty()) {
    absl::StatusOr<std::string> read = ReadFile(options.tls_cert_file, "--tls-cert");
    if (!read.ok()) return read.status();
    cert = *std::move(read);
    read = ReadFile(options.tls_key_file, "--tls-key");
    if (!read.ok()) return read.status();
    key = *std::move(read);
  }
  // The token is checked on each call's metadata, before its messages are read.
  const std::vector<std::string> exempt =
      absl::StrSplit(options.token_exempt, ',', absl::SkipWhitespace());
  std::shared_ptr<grpc::ServerCredentials> credentials =
      TokenCheckedCredentials(cert, key, options.token, exempt);
  grpc::ResourceQuota quota("retarget-server");
  quota.Resize(static_cast<size_t>(options.max_memory_bytes > 0 ? options.max_memory_bytes
                                                                : DefaultMaxMemoryBytes()));
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, options.reuse_port ? 1 : 0);
  builder.AddListeningPort(options.listen, credentials, &impl->port);
  builder.AddChannelArgument(GRPC_ARG_MAX_CONCURRENT_STREAMS, options.max_streams_per_connection);
  const auto ms = [](std::chrono::milliseconds d) {
    return static_cast<int>(std::min<int64_t>(d.count(), std::numeric_limits<int>::max()));
  };
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, ms(options.keepalive_time));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, ms(options.keepalive_timeout));
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS,
                             ms(options.min_client_ping_interval));
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 2);
  builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_IDLE_MS, ms(options.max_connection_idle));
  builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_MS, ms(options.max_connection_age));
  builder.SetMaxReceiveMessageSize(options.max_message_bytes);
  builder.SetMaxSendMessageSize(options.max_message_bytes);
  builder.SetResourceQuota(quota);
  builder.SetCompressionAlgorithmSupportStatus(GRPC_COMPRESS_DEFLATE, options.accept_compression);
  builder.SetCompressionAlgorithmSupportStatus(GRPC_COMPRESS_GZIP, options.accept_compression);
  builder.RegisterService(impl->service.get());
  impl->server = builder.BuildAndStart();
  if (impl->server == nullptr || impl->port == 0) {
    return absl::UnavailableError(absl::StrCat("--listen: cannot listen on ", options.listen));
  }
  impl->UpdateHealth();
  if (!options.metrics_listen.empty()) {
    impl->http = std::make_unique<MetricsHttpServer>(&impl->metrics);
    if (absl::Status status = impl->http->Start(options.metrics_listen); !status.ok()) {
      impl->server->Shutdown();
      return status;
    }
  }
  // The first scan loads what is there before the watcher takes over.
  impl->repository->Start();
  return std::unique_ptr<RetargetServer>(new RetargetServer(std::move(impl)));
}

int RetargetServer::Shutdown(std::chrono::milliseconds grace) {
  if (impl_->stopped) return 0;
  impl_->stopped = true;
  {
    std::lock_guard<std::mutex> lock(impl_->health_mu);
    impl_->shutting_down = true;
  }
  impl_->UpdateHealth();
  impl_->service->StopAccepting();
  const auto deadline = std::chrono::steady_clock::now() + grace;
  impl_->service->WaitForStreams(deadline);
  const int left = impl_->service->open_streams();
  // Cancels what is left; returns once every reactor is done (the batcher is
  // still running, so frames in flight complete).
  impl_->server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(100));
  impl_->server->Wait();
  impl_->batcher->Stop();
  impl_->repository->Stop();
  if (impl_->http != nullptr) impl_->http->Stop();
  return left;
}

}  // namespace retarget
