// A client of the retarget.v1.Retargeter service: models, health, whole clips
// and paced live streams (one here; N at once: client/load_generator.h).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/latency_stats.h"
#include "client/pacing.h"
#include "model/core/joint_map.h"
#include "model/core/motion.h"
#include "model/core/skeleton.h"
#include "retarget/v1/retarget.grpc.pb.h"

namespace retarget {

struct ClientOptions {
  std::string address;  // host:port
  // Sent on every call as the metadata "authorization: Bearer <token>" when set.
  std::string token;
  // PEM root certificates: TLS when set, plaintext otherwise.
  std::string tls_ca_pem;
  // How long Connect() waits for the channel to become ready.
  double connect_timeout_s = 5.0;
  // Deadline of unary calls (ListModels, health, RetargetClip).
  double rpc_timeout_s = 300.0;
  // Distinct values give distinct TCP connections (one per simulated capture
  // station in a load test); equal values share one.
  int connection_id = 0;
};

// Reads a token file: its contents without surrounding whitespace;
// InvalidArgument naming the file when it is missing or empty.
absl::StatusOr<std::string> ReadTokenFile(const std::string& path);
// NotFound/InvalidArgument naming the file when it cannot be read or is empty.
absl::StatusOr<std::string> ReadPemFile(const std::string& path);

// The session a clip or stream is retargeted in.
struct SessionSpec {
  std::string model;
  int64_t version = 0;  // 0 = newest ready
  Skeleton source;
  // The target character; when absent the server's SessionOpened.target is
  // used for the result.
  std::optional<Skeleton> target;
  // Foot planting (OpenSession.contacts); unset = the server's default.
  std::optional<bool> plant_feet;
  // Canonical joint -> joint name, for skeletons whose names the server does
  // not recognise (OpenSession.source_joint_map / target_joint_map).
  UserJointMap source_joint_map;
  UserJointMap target_joint_map;
  // One-frame motions on source / target to take each reference pose from
  // (OpenSession.source_reference_pose); see ReferencePosesOf.
  std::optional<Motion> source_reference_pose;
  std::optional<Motion> target_reference_pose;
};

// Sets spec->source_reference_pose (and target_reference_pose when `target`
// is given) to the frame of each file that `retarget apply` takes its
// reference pose from (reference_pose.h), so the server's session uses the
// same reference as the offline tool. A side whose reference is its zero pose,
// or whose skeleton does not map here, is left unset (the server then
// decides, or names the mapping problem). `*_frame` >= 0 names the frame.
void ReferencePosesOf(const Motion& source, const Motion* target, int source_frame,
                      int target_frame, SessionSpec* spec);

struct RetargetResult {
  v1::SessionOpened session;
  Skeleton target;  // the skeleton `motion` is on (the sent target when given)
  Motion motion;
};

struct HealthReport {
  bool serving = false;
  // "SERVING", "NOT_SERVING", "SERVICE_UNKNOWN", "UNKNOWN".
  std::string status;
  // "grpc.health.v1" when the server implements the standard health service;
  // "ListModels" when it does not and answering ListModels was the check.
  std::string checked_with;
  int models = -1;  // -1 when ListModels failed
  int ready_versions = -1;
};

struct StreamOptions {
  SessionSpec session;
  Motion source_motion;  // on session.source; its frames are sent in order
  double fps = 30.0;     // send rate
  // See client/pacing.h: answered later than this many periods = late.
  double late_periods = 3.0;
  bool keep_frames = true;  // collect the answers into StreamReport::result
  // Record every frame's latency by index (StreamReport::frame_latency_ms),
  // so a benchmark can look at a time window (e.g. a model swap).
  bool keep_latencies = false;
  // OpenSession.queue_policy: unset = the server's default; true = SKIP_LATE
  // (a server that falls behind skips frames that waited too long); false =
  // ANSWER_ALL (every frame, however late).
  std::optional<bool> skip_late;
};

struct StreamReport {
  absl::Status status;  // how the stream ended
  int frames_sent = 0;
  int answered = 0;
  int late = 0;          // answered after the deadline
  int skipped = 0;       // named by the server as skipped (it fell behind), never answered
  int missing = 0;       // sent, neither answered nor named as skipped
  int out_of_order = 0;  // answers whose input_index was not the next expected
  int dropped() const { return late + skipped + missing; }
  LatencyStats latency_ms;         // capture to answer, client side
  LatencyStats server_latency_ms;  // RetargetedFrame.server_latency_us
  double open_ms = 0.0;            // OpenSession to SessionOpened
  double wall_s = 0.0;
  // Frame i was captured at schedule_start + i / fps.
  SteadyClock::time_point schedule_start;
  // When keep_latencies: capture-to-answer ms per input index, -1 = no answer
  // (-2: skipped).
  std::vector<double> frame_latency_ms;
  // When keep_latencies: the answer's server_latency_us in ms per input index
  // (receipt to send on the server), -1 = no answer. Beside frame_latency_ms it
  // splits a frame's time into the server's and the rest (network, the
  // client's own lateness, the wait before the server read it).
  std::vector<double> frame_server_latency_ms;
  RetargetResult result;  // when keep_frames
};

class RetargetClient {
 public:
  // Builds the channel (connects lazily); InvalidArgument for an empty address.
  static absl::StatusOr<std::unique_ptr<RetargetClient>> Create(const ClientOptions& options);

  // Waits up to connect_timeout_s for the channel to become ready: Unavailable
  // naming the address otherwise.
  absl::Status Connect();
  absl::StatusOr<v1::ListModelsResponse> Models();
  // grpc.health.v1.Health/Check (service ""), falling back to ListModels when
  // the server does not implement it; also counts models and ready versions.
  absl::StatusOr<HealthReport> Health();
  // One RetargetClip call with every frame of `motion` (on spec.source).
  absl::StatusOr<RetargetResult> Clip(const SessionSpec& spec, const Motion& motion, double fps);
  // A paced Stream call. Errors opening the session are returned; errors after
  // that end the stream and are recorded in StreamReport::status.
  absl::StatusOr<StreamReport> Stream(const StreamOptions& options);

  const ClientOptions& options() const { return options_; }

  // For event-loop callers (client/load_generator.h): a Stream call on
  // `queue`, not started, with the token and a deadline `timeout_s` from now.
  std::unique_ptr<grpc::ClientAsyncReaderWriter<v1::StreamRequest, v1::StreamResponse>>
  PrepareAsyncStream(grpc::ClientContext* context, grpc::CompletionQueue* queue,
                     double timeout_s) const;
  // The same for a StreamStage call (its performers' opens in one message).
  std::unique_ptr<grpc::ClientAsyncReaderWriter<v1::StageRequest, v1::StageResponse>>
  PrepareAsyncStage(grpc::ClientContext* context, grpc::CompletionQueue* queue,
                    double timeout_s) const;
  // The skeleton the answers of a stream are on, from its first answer (which
  // must be SessionOpened; checked against spec.target when the server names
  // its own).
  absl::StatusOr<Skeleton> AnswerTarget(const SessionSpec& spec,
                                        const v1::StreamResponse& first) const;
  absl::StatusOr<Skeleton> AnswerTarget(const SessionSpec& spec,
                                        const v1::SessionOpened& opened) const;
  // "ADDR: RPC_NAME: CODE: message", with the gRPC code kept.
  absl::Status FromGrpc(const grpc::Status& status, const char* rpc) const;

 private:
  explicit RetargetClient(const ClientOptions& options, std::shared_ptr<grpc::Channel> channel);
  void Prepare(grpc::ClientContext* context, double timeout_s) const;

  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Retargeter::Stub> stub_;
};

// The summary table: one row per stream and an "all" row (latencies pooled).
std::string FormatStreamTable(const std::vector<StreamReport>& reports);

// The session-open message for a spec.
absl::StatusOr<v1::OpenSession> MakeOpenSession(const SessionSpec& spec, double fps);

}  // namespace retarget
