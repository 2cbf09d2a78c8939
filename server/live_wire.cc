#include "server/live_wire.h"

#include <utility>

#include "absl/strings/str_cat.h"

namespace retarget {

absl::StatusOr<std::vector<Session>> StreamWire::Open(const ModelRepository& repository,
                                                      const Request& request, int max_joints,
                                                      int /*max_performers*/) {
  absl::StatusOr<Session> session =
      OpenRetargetSession(repository, request.open(), "open", max_joints);
  if (!session.ok()) return session.status();
  std::vector<Session> sessions;
  sessions.push_back(*std::move(session));
  return sessions;
}

void StreamWire::SetOpened(const std::vector<Session>& sessions, Response* response) {
  *response->mutable_opened() = sessions.front().opened;
}

std::string StreamWire::FrameField(const v1::Frame& frame, int /*performer*/) {
  return absl::StrCat("frame[index ", frame.index(), "]");
}

v1::RetargetedFrame* StreamWire::AnswerAt(Response* response, int /*performer*/,
                                          int /*performers*/) {
  return response->mutable_frame();
}

absl::StatusOr<std::vector<Session>> StageWire::Open(const ModelRepository& repository,
                                                     const Request& request, int max_joints,
                                                     int max_performers) {
  const v1::OpenStage& open = request.open();
  if (open.performers_size() == 0) {
    return absl::InvalidArgumentError("open.performers: empty stage (at least one performer)");
  }
  // Checked before any session is opened: each open costs the opener thread.
  if (open.performers_size() > max_performers) {
    return absl::ResourceExhaustedError(
        absl::StrCat("open.performers: ", open.performers_size(),
                     " performers, more than the server's limit of ", max_performers,
                     " streams (--max-streams)"));
  }
  std::vector<Session> sessions;
  sessions.reserve(open.performers_size());
  for (int p = 0; p < open.performers_size(); ++p) {
    const std::string field = absl::StrCat("open.performers[", p, "]");
    absl::StatusOr<Session> session =
        OpenRetargetSession(repository, open.performers(p), field, max_joints);
    if (!session.ok()) return session.status();
    // The stage is paced, and overload skips, by whole ticks.
    if (p > 0 && session->fps != sessions.front().fps) {
      return absl::InvalidArgumentError(absl::StrCat(field, ".fps: ", session->fps,
                                                     ", performers[0] has ", sessions.front().fps,
                                                     " (a stage's performers share one fps)"));
    }
    if (p > 0 && session->queue_policy != sessions.front().queue_policy) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".queue_policy: ", v1::QueuePolicy_Name(session->queue_policy),
                       ", performers[0] has ", v1::QueuePolicy_Name(sessions.front().queue_policy),
                       " (a stage's performers share one policy)"));
    }
    sessions.push_back(*std::move(session));
  }
  return sessions;
}

void StageWire::SetOpened(const std::vector<Session>& sessions, Response* response) {
  v1::StageOpened* opened = response->mutable_opened();
  for (const Session& session : sessions) *opened->add_performers() = session.opened;
}

std::string StageWire::FrameField(const v1::Frame& frame, int performer) {
  return absl::StrCat("frame.performers[", performer, "][index ", frame.index(), "]");
}

v1::RetargetedFrame* StageWire::AnswerAt(Response* response, int performer, int performers) {
  v1::RetargetedStageFrame* frame = response->mutable_frame();
  // The previous answer's messages are kept (one per performer, every tick).
  while (frame->performers_size() < performers) frame->add_performers();
  return frame->mutable_performers(performer);
}

}  // namespace retarget
