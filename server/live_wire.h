// How each live RPC's messages map onto the one live-call reactor
// (server/live_reactor.h). Stream carries one performer: its open is one
// session, each message one frame. StreamStage carries a stage: its open is a
// session per performer, each message every performer's frame of one capture
// tick, each answer every performer's retargeted frame, so a tick costs the
// transport one message each way however many performers it holds.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "retarget/v1/retarget.pb.h"
#include "server/session.h"

namespace retarget {

class ModelRepository;

// What a live call's request holds (StreamRequest and StageRequest alike).
enum class LiveMessage { kOpen, kFrame, kReset, kEmpty };
template <typename Request>
LiveMessage LiveMessageOf(const Request& request) {
  switch (request.message_case()) {
    case Request::kOpen:
      return LiveMessage::kOpen;
    case Request::kFrame:
      return LiveMessage::kFrame;
    case Request::kReset:
      return LiveMessage::kReset;
    default:
      return LiveMessage::kEmpty;
  }
}

struct StreamWire {
  using Request = v1::StreamRequest;
  using Response = v1::StreamResponse;
  static constexpr const char* kOpened = "session";  // for "open: session already open"
  static constexpr const char* kEmptyMessage =
      "message: empty StreamRequest (set open, frame or reset)";

  // The open's sessions, one per performer: for a Stream, one.
  static absl::StatusOr<std::vector<Session>> Open(const ModelRepository& repository,
                                                   const Request& request, int max_joints,
                                                   int max_performers);
  static void SetOpened(const std::vector<Session>& sessions, Response* response);
  // The performers an open message asks for (before any is opened).
  static int Performers(const Request& /*request*/) { return 1; }
  // The frames a frame message holds (one per performer) and where each
  // performer's is; the field an error in performer p's frame names.
  static int Frames(const Request& /*request*/) { return 1; }
  static const v1::Frame& FrameAt(const Request& request, int /*performer*/) {
    return request.frame();
  }
  static std::string FrameField(const v1::Frame& frame, int performer);
  // Performer p's answer (of `performers`), written into the previous
  // answer's message where there is one.
  static v1::RetargetedFrame* AnswerAt(Response* response, int performer, int performers);
  // The frames a response answers (0 for the opened message).
  static int Answers(const Response& response) { return response.has_frame() ? 1 : 0; }
};

struct StageWire {
  using Request = v1::StageRequest;
  using Response = v1::StageResponse;
  static constexpr const char* kOpened = "stage";
  static constexpr const char* kEmptyMessage =
      "message: empty StageRequest (set open, frame or reset)";

  // A session per performer, in order; InvalidArgument for an empty stage or
  // performers whose fps or queue policy differ, ResourceExhausted for more
  // than `max_performers`.
  static absl::StatusOr<std::vector<Session>> Open(const ModelRepository& repository,
                                                   const Request& request, int max_joints,
                                                   int max_performers);
  static void SetOpened(const std::vector<Session>& sessions, Response* response);
  static int Performers(const Request& request) { return request.open().performers_size(); }
  static int Frames(const Request& request) { return request.frame().performers_size(); }
  static const v1::Frame& FrameAt(const Request& request, int performer) {
    return request.frame().performers(performer);
  }
  static std::string FrameField(const v1::Frame& frame, int performer);
  static v1::RetargetedFrame* AnswerAt(Response* response, int performer, int performers);
  static int Answers(const Response& response) {
    return response.has_frame() ? response.frame().performers_size() : 0;
  }
};

}  // namespace retarget
