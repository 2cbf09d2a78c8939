// The whole retarget server in one object (used by server_main.cc and the
// in-process tests): model repository + watcher, step batcher, gRPC service
// with health and reflection, and the /metrics endpoint.
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "model/nn/cpu_threads.h"
#include "model/nn/precision.h"
#include "server/queue_policy.h"
#include "server/session_request.h"
#include "server/step_batcher.h"
#include "server/token_check.h"

namespace retarget {

struct ServerOptions {
  std::string models_dir;
  std::string listen = "127.0.0.1:50051";  // port 0 picks one (see port())
  // Whether another process may listen on the same port (SO_REUSEPORT, which
  // gRPC turns on by default): then the kernel shares new connections between
  // the two, a way to run one server per core; off, a port already held is an
  // error instead of a stale server silently taking a share (--reuse-port).
  bool reuse_port = false;
  std::string device = "auto";
  // The GRUs' arithmetic (--precision fp32|bf16|auto, model/nn/precision.h).
  std::string precision = "auto";
  std::string metrics_listen = "127.0.0.1:9464";  // empty: no metrics endpoint
  // The batcher's (step_batcher.h: why the wait is 1,000 us).
  int max_batch = StepBatcherOptions{}.max_batch;
  int64_t max_wait_us = StepBatcherOptions{}.max_wait_us;
  // Threads of the inference thread's network steps (--torch-threads, --blas-threads).
  CpuThreads threads = DefaultServingThreads();
  int max_streams = 256;
  int max_message_bytes = 16 << 20;
  int max_clip_frames = 100000;
  int max_joints = kDefaultMaxJoints;  // per source or target skeleton
  int max_clips = 8;     // RetargetClip calls in progress at once
  std::chrono::milliseconds idle_timeout{60000};
  std::chrono::milliseconds write_timeout{10000};  // an answer not taken (ServiceOptions)
  // Overload: a stream frame that could not be answered within this many of
  // its frame periods of arriving, while a newer one waited, is skipped
  // (server/queue_policy.h); 0 = every frame is answered unless the session
  // asks for QUEUE_POLICY_SKIP_LATE.
  double answer_deadline_periods = kDefaultAnswerDeadlinePeriods;
  int loader_nice = 5;  // the nice value of the model loader's and the stream opener's threads
  std::chrono::milliseconds poll_interval{250};
  std::string tls_cert_file;  // both or neither
  std::string tls_key_file;
  std::string token;  // bearer token; empty: none
  // Services whose calls need no token (--token-exempt: full names, comma
  // separated; "" for none): by default health (probes) and reflection.
  std::string token_exempt = kDefaultTokenExempt;
  // What gRPC's transport and calls may allocate (a grpc::ResourceQuota,
  // --max-memory-bytes); 0: DefaultMaxMemoryBytes().
  int64_t max_memory_bytes = 0;
  // Whether gzip and deflate requests are taken (--accept-compression). Off: a
  // compressed call is refused UNIMPLEMENTED at its metadata, because gRPC 1.51
  // inflates a message whole before it compares the size with
  // --max-message-bytes (RESOURCE_EXHAUSTED then): a gzip message at the limit
  // can take about 1,000 times the limit while it is refused.
  bool accept_compression = false;
  // Per connection (HTTP/2 settings and gRPC channel arguments), so that one
  // client's connection cannot take every place or be held forever:
  //   max_streams_per_connection: calls in flight on one connection
  //     (--max-streams-per-connection); a client's further calls wait for one
  //     to end; a stage is one call whatever its performers;
  //   keepalive: the server pings a silent connection every keepalive_time and
  //     drops it when no answer comes within keepalive_timeout (a vanished
  //     peer gives its places back); a client pinging more often than
  //     min_client_ping_interval is sent GOAWAY;
  //   max_connection_idle: a connection with no call for this long is closed;
  //   max_connection_age: after it a connection takes no new calls (GOAWAY;
  //     a client reconnects, to another replica behind a balancer); calls in
  //     flight, a live stream of hours included, go on to their end.
  int max_streams_per_connection = 100;
  std::chrono::milliseconds keepalive_time{60000};
  std::chrono::milliseconds keepalive_timeout{20000};
  std::chrono::milliseconds min_client_ping_interval{10000};
  std::chrono::milliseconds max_connection_idle{300000};
  std::chrono::milliseconds max_connection_age{1800000};
};

// A quarter of the machine's memory, or of this process's cgroup limit
// (/sys/fs/cgroup/memory.max) when that is smaller.
int64_t DefaultMaxMemoryBytes();

class RetargetServer {
 public:
  // Starts everything; InvalidArgument for bad options, Unavailable when a
  // port cannot be bound.
  static absl::StatusOr<std::unique_ptr<RetargetServer>> Start(const ServerOptions& options);
  ~RetargetServer();

  int port() const;
  int metrics_port() const;
  // --precision resolved for the device.
  Precision precision() const;
  int open_streams() const;
  int open_clips() const;
  // RetargetClip calls whose answers their clients have not yet taken.
  int unsent_clip_answers() const;

  // Health NOT_SERVING and new calls refused; open streams may finish until
  // `grace` has passed, then the rest are cancelled and everything stops.
  // Returns the number of streams still open when the grace period ended.
  int Shutdown(std::chrono::milliseconds grace);

 private:
  struct Impl;
  explicit RetargetServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace retarget
