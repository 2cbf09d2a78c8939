#include "tests/client/fake_retargeter.h"

#include <chrono>
#include <thread>
#include <vector>

#include <grpcpp/health_check_service_interface.h>

#include "proto/convert/proto_convert.h"

namespace retarget::testing {
namespace {

grpc::Status ToGrpc(const absl::Status& status) {
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

// One session: the skeletons and the answer for a frame.
struct Session {
  Skeleton source;
  Skeleton target;
  v1::SessionOpened opened;

  grpc::Status Open(const v1::OpenSession& open) {
    auto source_or = SkeletonFromProto(open.source(), "open.source");
    if (!source_or.ok()) return ToGrpc(source_or.status());
    source = *source_or;
    if (open.target().joints_size() > 0) {
      auto target_or = SkeletonFromProto(open.target(), "open.target");
      if (!target_or.ok()) return ToGrpc(target_or.status());
      target = *target_or;
    } else {
      target = source;
    }
    opened.set_model(open.model());
    opened.set_version(1);
    opened.set_device("fake");
    *opened.mutable_target() = open.target().joints_size() > 0 ? open.target() : open.source();
    return grpc::Status::OK;
  }

  grpc::Status Answer(const v1::Frame& frame, v1::RetargetedFrame* out) const {
    Motion in;
    if (absl::Status status = FrameFromProto(frame, source, &in); !status.ok()) {
      return ToGrpc(status);
    }
    Motion answer = RestMotion(target, 1, 30.0);
    answer.translation(0, 0) = in.translation(0, 0);
    for (int j = 0; j < target.size(); ++j) {
      answer.rotation(0, j) = glm::dquat(1, 0, 0, 0);
      const int s = source.Find(target.joints[j].name);
      if (s >= 0) answer.rotation(0, j) = in.rotation(0, s);
    }
    *out = RetargetedFrameToProto(answer, 0, frame.index(), frame.capture_time_us());
    return grpc::Status::OK;
  }
};

}  // namespace

grpc::Status FakeRetargeter::CheckToken(grpc::ServerContext* context) {
  if (options_.required_token.empty()) return grpc::Status::OK;
  const auto& metadata = context->client_metadata();
  auto it = metadata.find("authorization");
  const bool ok = it != metadata.end() && std::string(it->second.data(), it->second.size()) ==
                                              "Bearer " + options_.required_token;
  last_auth_ok = ok ? 1 : 0;
  return ok ? grpc::Status::OK
            : grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "missing or wrong bearer token");
}

grpc::Status FakeRetargeter::Stream(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::StreamResponse, v1::StreamRequest>* stream) {
  if (grpc::Status status = CheckToken(context); !status.ok()) return status;
  {
    std::lock_guard<std::mutex> lock(peers_mu_);
    stream_peers_.insert(context->peer());
  }
  v1::StreamRequest request;
  if (!stream->Read(&request)) return grpc::Status::OK;
  if (!request.has_open()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "the first message must be open");
  }
  Session session;
  if (grpc::Status status = session.Open(request.open()); !status.ok()) return status;
  ++streams_opened;
  last_queue_policy = request.open().queue_policy();
  v1::StreamResponse response;
  *response.mutable_opened() = session.opened;
  stream->Write(response);
  std::vector<int64_t> skipped;
  while (stream->Read(&request)) {
    if (!request.has_frame()) continue;
    if (options_.skip_period > 0 && request.frame().index() % options_.skip_period == 1) {
      skipped.push_back(request.frame().index());
      continue;
    }
    const auto received = std::chrono::steady_clock::now();
    if (options_.answer_delay_ms > 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(options_.answer_delay_ms));
    }
    v1::StreamResponse answer;
    if (grpc::Status status = session.Answer(request.frame(), answer.mutable_frame());
        !status.ok()) {
      return status;
    }
    for (int64_t index : skipped) answer.mutable_frame()->add_skipped_input_indices(index);
    skipped.clear();
    answer.mutable_frame()->set_server_latency_us(
        std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() -
                                                              received)
            .count());
    if (!stream->Write(answer)) break;
  }
  return grpc::Status::OK;
}

grpc::Status FakeRetargeter::RetargetClip(grpc::ServerContext* context,
                                          const v1::RetargetClipRequest* request,
                                          v1::RetargetClipResponse* response) {
  if (grpc::Status status = CheckToken(context); !status.ok()) return status;
  Session session;
  if (grpc::Status status = session.Open(request->session()); !status.ok()) return status;
  *response->mutable_session() = session.opened;
  for (const v1::Frame& frame : request->frames()) {
    if (grpc::Status status = session.Answer(frame, response->add_frames()); !status.ok()) {
      return status;
    }
  }
  return grpc::Status::OK;
}

grpc::Status FakeRetargeter::ListModels(grpc::ServerContext* context, const v1::ListModelsRequest*,
                                        v1::ListModelsResponse* response) {
  if (grpc::Status status = CheckToken(context); !status.ok()) return status;
  v1::ModelInfo* model = response->add_models();
  model->set_name("echo");
  v1::ModelVersion* version = model->add_versions();
  version->set_version(1);
  version->set_state(v1::ModelVersion::READY);
  version->set_source_skeleton("any");
  version->set_target_skeleton("any");
  version->set_device("fake");
  v1::ModelVersion* loading = model->add_versions();
  loading->set_version(2);
  loading->set_state(v1::ModelVersion::LOADING);
  return grpc::Status::OK;
}

FakeServer::FakeServer(const FakeOptions& options) : service_(options) {
  grpc::EnableDefaultHealthCheckService(options.health_service);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&service_);
  server_ = builder.BuildAndStart();
  address_ = "127.0.0.1:" + std::to_string(port);
}

FakeServer::~FakeServer() { server_->Shutdown(std::chrono::system_clock::now()); }

}  // namespace retarget::testing
