#include "client/retarget_client.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <fstream>
#include <future>
#include <mutex>
#include <sstream>
#include <thread>

#include <grpcpp/generic/generic_stub.h>

#include "absl/strings/str_format.h"
#include "absl/strings/strip.h"
#include "client/pacing.h"
#include "client/stream_recorder.h"
#include "model/core/copy_retarget.h"
#include "model/core/forward_kinematics.h"
#include "model/core/reference_pose.h"
#include "model/core/status_macros.h"
#include "proto/convert/proto_convert.h"

namespace retarget {
namespace {

std::chrono::system_clock::time_point DeadlineIn(double seconds) {
  return std::chrono::system_clock::now() +
         std::chrono::duration_cast<std::chrono::system_clock::duration>(
             std::chrono::duration<double>(seconds));
}

const char* ChannelStateName(grpc_connectivity_state state) {
  switch (state) {
    case GRPC_CHANNEL_IDLE:
      return "IDLE";
    case GRPC_CHANNEL_CONNECTING:
      return "CONNECTING";
    case GRPC_CHANNEL_READY:
      return "READY";
    case GRPC_CHANNEL_TRANSIENT_FAILURE:
      return "TRANSIENT_FAILURE";
    case GRPC_CHANNEL_SHUTDOWN:
      return "SHUTDOWN";
  }
  return "?";
}

absl::StatusOr<std::string> ReadWholeFile(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrFormat("cannot read %s file %s", what, path));
  std::stringstream buffer;
  buffer << in.rdbuf();
  std::string text = std::string(absl::StripAsciiWhitespace(buffer.str()));
  if (text.empty())
    return absl::InvalidArgumentError(absl::StrFormat("%s file %s is empty", what, path));
  return text;
}

// The protobuf encoding of grpc.health.v1.HealthCheckResponse is one varint
// field (1: status); the request for the whole server (service "") is empty.
std::string HealthStatusName(int status) {
  switch (status) {
    case 1:
      return "SERVING";
    case 2:
      return "NOT_SERVING";
    case 3:
      return "SERVICE_UNKNOWN";
    default:
      return "UNKNOWN";
  }
}

int ParseHealthResponse(const std::string& bytes) {
  size_t i = 0;
  int status = 0;
  while (i < bytes.size()) {
    const unsigned char key = static_cast<unsigned char>(bytes[i++]);
    if ((key & 7) != 0) break;  // only varints are expected
    uint64_t value = 0;
    int shift = 0;
    while (i < bytes.size()) {
      const unsigned char b = static_cast<unsigned char>(bytes[i++]);
      // A varint holds at most 64 bits (10 bytes): a longer one is malformed,
      // and shifting by 64 or more is undefined.
      if (shift >= 64) return 0;
      value |= static_cast<uint64_t>(b & 0x7f) << shift;
      shift += 7;
      if ((b & 0x80) == 0) break;
    }
    if ((key >> 3) == 1) status = static_cast<int>(value);
  }
  return status;
}

}  // namespace

absl::StatusOr<std::string> ReadTokenFile(const std::string& path) {
  auto token = ReadWholeFile(path, "token");
  if (!token.ok()) return absl::InvalidArgumentError(token.status().message());
  return token;
}

absl::StatusOr<std::string> ReadPemFile(const std::string& path) {
  return ReadWholeFile(path, "TLS CA");
}

absl::StatusOr<std::unique_ptr<RetargetClient>> RetargetClient::Create(
    const ClientOptions& options) {
  if (options.address.empty()) return absl::InvalidArgumentError("no server address given");
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  if (options.tls_ca_pem.empty()) {
    credentials = grpc::InsecureChannelCredentials();
  } else {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = options.tls_ca_pem;
    credentials = grpc::SslCredentials(ssl);
  }
  grpc::ChannelArguments args;
  args.SetInt("retarget.connection_id", options.connection_id);  // distinct = own connection
  args.SetMaxReceiveMessageSize(256 << 20);                      // whole clips
  args.SetMaxSendMessageSize(256 << 20);
  auto channel = grpc::CreateCustomChannel(options.address, credentials, args);
  return std::unique_ptr<RetargetClient>(new RetargetClient(options, std::move(channel)));
}

RetargetClient::RetargetClient(const ClientOptions& options, std::shared_ptr<grpc::Channel> channel)
    : options_(options), channel_(std::move(channel)), stub_(v1::Retargeter::NewStub(channel_)) {}

absl::Status RetargetClient::Connect() {
  // Fails at the first failed connection attempt (refused, TLS handshake) or
  // at the deadline (no answer at all), whichever comes first.
  const auto deadline = DeadlineIn(options_.connect_timeout_s);
  grpc_connectivity_state state = channel_->GetState(/*try_to_connect=*/true);
  while (state != GRPC_CHANNEL_READY && state != GRPC_CHANNEL_TRANSIENT_FAILURE &&
         state != GRPC_CHANNEL_SHUTDOWN) {
    if (!channel_->WaitForStateChange(state, deadline)) break;
    state = channel_->GetState(/*try_to_connect=*/true);
  }
  if (state == GRPC_CHANNEL_READY) return absl::OkStatus();
  return absl::UnavailableError(
      absl::StrFormat("cannot reach the retarget server at %s (waited up to %g s; channel %s%s)",
                      options_.address, options_.connect_timeout_s, ChannelStateName(state),
                      options_.tls_ca_pem.empty() ? ", plaintext" : ", TLS"));
}

void RetargetClient::Prepare(grpc::ClientContext* context, double timeout_s) const {
  if (timeout_s > 0) context->set_deadline(DeadlineIn(timeout_s));
  if (!options_.token.empty()) context->AddMetadata("authorization", "Bearer " + options_.token);
}

absl::Status RetargetClient::FromGrpc(const grpc::Status& status, const char* rpc) const {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()),
                      absl::StrFormat("%s %s: %s", options_.address, rpc, status.error_message()));
}

absl::StatusOr<v1::ListModelsResponse> RetargetClient::Models() {
  grpc::ClientContext context;
  Prepare(&context, options_.rpc_timeout_s);
  v1::ListModelsResponse response;
  RETURN_IF_ERROR(
      FromGrpc(stub_->ListModels(&context, v1::ListModelsRequest(), &response), "ListModels"));
  return response;
}

absl::StatusOr<HealthReport> RetargetClient::Health() {
  HealthReport report;
  grpc::GenericStub generic(channel_);
  grpc::ClientContext context;
  Prepare(&context, options_.rpc_timeout_s);
  grpc::Slice empty_slice(std::string{});  // an empty HealthCheckRequest: service ""
  grpc::ByteBuffer request(&empty_slice, 1);
  grpc::ByteBuffer response;
  std::promise<grpc::Status> done;
  generic.UnaryCall(&context, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request,
                    &response, [&done](grpc::Status status) { done.set_value(status); });
  const grpc::Status status = done.get_future().get();
  if (status.ok()) {
    grpc::Slice slice;
    std::string bytes;
    if (response.DumpToSingleSlice(&slice).ok()) {
      bytes.assign(reinterpret_cast<const char*>(slice.begin()), slice.size());
    }
    const int code = ParseHealthResponse(bytes);
    report.status = HealthStatusName(code);
    report.serving = code == 1;
    report.checked_with = "grpc.health.v1";
  } else if (status.error_code() != grpc::StatusCode::UNIMPLEMENTED) {
    return FromGrpc(status, "grpc.health.v1.Health/Check");
  }
  auto models = Models();
  if (report.checked_with.empty()) {
    if (!models.ok()) return models.status();
    report.checked_with = "ListModels";
    report.status = "SERVING";
    report.serving = true;
  }
  if (models.ok()) {
    report.models = models->models_size();
    report.ready_versions = 0;
    for (const v1::ModelInfo& model : models->models()) {
      for (const v1::ModelVersion& version : model.versions()) {
        if (version.state() == v1::ModelVersion::READY) ++report.ready_versions;
      }
    }
  }
  return report;
}

absl::StatusOr<v1::OpenSession> MakeOpenSession(const SessionSpec& spec, double fps) {
  if (spec.model.empty()) return absl::InvalidArgumentError("no model named");
  v1::OpenSession open;
  open.set_model(spec.model);
  open.set_version(spec.version);
  open.set_fps(fps);
  ASSIGN_OR_RETURN(*open.mutable_source(), SkeletonToProto(spec.source));
  if (spec.target) {
    ASSIGN_OR_RETURN(*open.mutable_target(), SkeletonToProto(*spec.target));
  }
  open.mutable_source_joint_map()->insert(spec.source_joint_map.begin(),
                                         spec.source_joint_map.end());
  open.mutable_target_joint_map()->insert(spec.target_joint_map.begin(),
                                         spec.target_joint_map.end());
  if (spec.plant_feet.has_value()) {
    open.set_contacts(*spec.plant_feet ? v1::FOOT_CONTACTS_ON : v1::FOOT_CONTACTS_OFF);
  }
  if (spec.source_reference_pose) {
    *open.mutable_source_reference_pose() =
        FrameToProto(*spec.source_reference_pose, 0, 0, 0, &spec.source);
  }
  if (spec.target_reference_pose && spec.target) {
    *open.mutable_target_reference_pose() =
        FrameToProto(*spec.target_reference_pose, 0, 0, 0, &*spec.target);
  }
  return open;
}

void ReferencePosesOf(const Motion& source, const Motion* target, int source_frame,
                      int target_frame, SessionSpec* spec) {
  auto pose_of = [](const Skeleton& skeleton, const UserJointMap& user_map, const Motion& motion,
                    int frame) -> std::optional<Motion> {
    // The motion shows the shape of a rig whose names no rule knows.
    absl::StatusOr<JointMap> map = MapToCanonical(skeleton, user_map, &motion);
    if (!map.ok()) return std::nullopt;
    absl::StatusOr<ReferencePose> reference =
        FindReferencePose(skeleton, *map, &motion, ReferenceOptions{frame});
    if (!reference.ok() || reference->frame < 0) return std::nullopt;
    Motion pose;
    pose.fps = motion.fps;
    pose.joint_count = motion.joint_count;
    for (int j = 0; j < motion.joint_count; ++j) {
      pose.rotations.push_back(motion.rotation(reference->frame, j));
      pose.translations.push_back(motion.translation(reference->frame, j));
    }
    if (!reference->straightened) return pose;
    // A reference straightened here used the whole clip (how its feet lie
    // flat); the server has only the pose it is sent. So it is sent the
    // straightened pose itself (a T-pose the server takes as it is), its
    // roots moved along up so that its lowest foot lies on the frame's floor,
    // which is where the server reads the floor from.
    pose.rotations = reference->local_rotations;
    std::vector<Transform> world;
    FrameWorld(skeleton, pose, 0, &world);
    std::array<Transform, kCanonicalJointCount> canonical;
    CanonicalFromWorld(*map, world, canonical.data());
    const glm::dvec3 lift = reference->up * (reference->floor - LowestFoot(canonical.data(), reference->up));
    for (int j = 0; j < skeleton.size(); ++j) {
      if (skeleton.joints[j].parent >= 0) continue;
      const Transform& space = skeleton.root_parent;
      pose.translations[j] += (glm::inverse(space.rotation) * lift) / space.scale;
    }
    return pose;
  };
  spec->source_reference_pose = pose_of(spec->source, spec->source_joint_map, source, source_frame);
  if (target != nullptr && spec->target) {
    spec->target_reference_pose =
        pose_of(*spec->target, spec->target_joint_map, *target, target_frame);
  }
}

namespace {

// The skeleton answers are on: the sent target (checked against the server's
// when the server names one) or the server's.
absl::StatusOr<Skeleton> AnswerSkeleton(const SessionSpec& spec, const v1::SessionOpened& opened,
                                        const std::string& address) {
  if (!spec.target) {
    if (opened.target().joints_size() == 0) {
      return absl::FailedPreconditionError(
          absl::StrFormat("%s sent no target skeleton and none was given", address));
    }
    return SkeletonFromProto(opened.target(), "SessionOpened.target");
  }
  if (opened.target().joints_size() > 0) {
    if (opened.target().joints_size() != spec.target->size()) {
      return absl::InternalError(
          absl::StrFormat("%s answers on a target skeleton of %d joints but the target sent has %d",
                          address, opened.target().joints_size(), spec.target->size()));
    }
    for (int j = 0; j < spec.target->size(); ++j) {
      if (opened.target().joints(j).name() != spec.target->joints[j].name) {
        return absl::InternalError(absl::StrFormat(
            "%s answers with target joint %d '%s' where the target sent has '%s'", address, j,
            opened.target().joints(j).name(), spec.target->joints[j].name));
      }
    }
  }
  return *spec.target;
}

}  // namespace

absl::StatusOr<RetargetResult> RetargetClient::Clip(const SessionSpec& spec, const Motion& motion,
                                                    double fps) {
  RETURN_IF_ERROR(motion.Validate(spec.source));
  v1::RetargetClipRequest request;
  ASSIGN_OR_RETURN(*request.mutable_session(), MakeOpenSession(spec, fps));
  for (int f = 0; f < motion.frame_count(); ++f) {
    *request.add_frames() = FrameToProto(motion, f, f, 0, &spec.source);
  }
  grpc::ClientContext context;
  Prepare(&context, options_.rpc_timeout_s);
  v1::RetargetClipResponse response;
  RETURN_IF_ERROR(FromGrpc(stub_->RetargetClip(&context, request, &response), "RetargetClip"));
  if (response.frames_size() != motion.frame_count()) {
    return absl::InternalError(absl::StrFormat("%s answered %d frames for a clip of %d",
                                               options_.address, response.frames_size(),
                                               motion.frame_count()));
  }
  RetargetResult result;
  result.session = response.session();
  ASSIGN_OR_RETURN(result.target, AnswerSkeleton(spec, response.session(), options_.address));
  result.motion.fps = fps;
  result.motion.joint_count = result.target.size();
  for (int f = 0; f < response.frames_size(); ++f) {
    RETURN_IF_ERROR(FrameFromProto(response.frames(f), result.target, &result.motion,
                                   absl::StrFormat("RetargetClipResponse.frames[%d]", f)));
  }
  return result;
}

absl::StatusOr<StreamReport> RetargetClient::Stream(const StreamOptions& options) {
  ASSIGN_OR_RETURN(const v1::StreamRequest open_request, StreamOpenRequest(options));
  const int frames = options.source_motion.frame_count();

  grpc::ClientContext context;
  Prepare(&context, StreamTimeoutS(options_, options));
  std::unique_ptr<grpc::ClientReaderWriter<v1::StreamRequest, v1::StreamResponse>> rpc =
      stub_->Stream(&context);

  StreamReport report;
  const SteadyClock::time_point open_start = SteadyClock::now();
  v1::StreamResponse first;
  if (!rpc->Write(open_request) || !rpc->Read(&first)) {
    RETURN_IF_ERROR(FromGrpc(rpc->Finish(), "Stream"));
    return ClosedBeforeOpened(options_.address);
  }
  auto target = AnswerTarget(options.session, first);
  if (!target.ok()) {
    context.TryCancel();
    rpc->Finish();
    return target.status();
  }
  StreamRecorder recorder(options, &report);
  recorder.Opened(first.opened(), *target, open_start, SteadyClock::now());
  std::thread reader([&] {
    v1::StreamResponse response;
    while (rpc->Read(&response)) {
      const SteadyClock::time_point now = SteadyClock::now();
      if (response.has_frame() && !recorder.Answer(response.frame(), now)) context.TryCancel();
    }
  });
  const int sent =
      RunPaced(recorder.schedule(), frames, [&](int f, SteadyClock::time_point capture) {
        v1::StreamRequest request;
        *request.mutable_frame() = FrameToProto(options.source_motion, f, f, SteadyMicros(capture),
                                                &options.session.source);
        return rpc->Write(request);
      });
  rpc->WritesDone();
  reader.join();
  recorder.End(FromGrpc(rpc->Finish(), "Stream"), sent, open_start, options_.address);
  return report;
}

std::unique_ptr<grpc::ClientAsyncReaderWriter<v1::StreamRequest, v1::StreamResponse>>
RetargetClient::PrepareAsyncStream(grpc::ClientContext* context, grpc::CompletionQueue* queue,
                                   double timeout_s) const {
  Prepare(context, timeout_s);
  return stub_->PrepareAsyncStream(context, queue);
}

absl::StatusOr<Skeleton> RetargetClient::AnswerTarget(const SessionSpec& spec,
                                                      const v1::StreamResponse& first) const {
  if (!first.has_opened()) {
    return absl::InternalError(absl::StrFormat(
        "%s answered OpenSession with a frame instead of SessionOpened", options_.address));
  }
  return AnswerTarget(spec, first.opened());
}

absl::StatusOr<Skeleton> RetargetClient::AnswerTarget(const SessionSpec& spec,
                                                      const v1::SessionOpened& opened) const {
  return AnswerSkeleton(spec, opened, options_.address);
}

std::unique_ptr<grpc::ClientAsyncReaderWriter<v1::StageRequest, v1::StageResponse>>
RetargetClient::PrepareAsyncStage(grpc::ClientContext* context, grpc::CompletionQueue* queue,
                                  double timeout_s) const {
  Prepare(context, timeout_s);
  return stub_->PrepareAsyncStreamStage(context, queue);
}

std::string FormatStreamTable(const std::vector<StreamReport>& reports) {
  std::string out = absl::StrFormat(
      "%-6s %7s %8s %5s %7s %7s %7s %8s %8s %8s %8s %9s  %s\n", "stream", "frames", "answered",
      "late", "skipped", "missing", "dropped", "p50_ms", "p95_ms", "p99_ms", "max_ms", "server_p50",
      "status");
  auto row = [](const std::string& name, int sent, int answered, int late, int skipped,
                int missing, const LatencyStats& latency, const LatencyStats& server,
                const std::string& status) {
    return absl::StrFormat("%-6s %7d %8d %5d %7d %7d %7d %8.2f %8.2f %8.2f %8.2f %9.2f  %s\n",
                           name, sent, answered, late, skipped, missing, late + skipped + missing,
                           latency.Percentile(50), latency.Percentile(95), latency.Percentile(99),
                           latency.Max(), server.Percentile(50), status);
  };
  int sent = 0, answered = 0, late = 0, skipped = 0, missing = 0, failed = 0;
  LatencyStats all, all_server;
  for (size_t i = 0; i < reports.size(); ++i) {
    const StreamReport& r = reports[i];
    out += row(std::to_string(i), r.frames_sent, r.answered, r.late, r.skipped, r.missing,
               r.latency_ms, r.server_latency_ms,
               r.status.ok() ? "OK" : std::string(r.status.ToString()));
    sent += r.frames_sent;
    answered += r.answered;
    late += r.late;
    skipped += r.skipped;
    missing += r.missing;
    if (!r.status.ok()) ++failed;
    all.Merge(r.latency_ms);
    all_server.Merge(r.server_latency_ms);
  }
  out += row("all", sent, answered, late, skipped, missing, all, all_server,
             failed == 0 ? "OK" : absl::StrFormat("%d of %d failed", failed, reports.size()));
  return out;
}

}  // namespace retarget
