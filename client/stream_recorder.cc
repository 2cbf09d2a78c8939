#include "client/stream_recorder.h"

#include <chrono>

#include "absl/strings/str_format.h"
#include "model/core/status_macros.h"
#include "proto/convert/proto_convert.h"

namespace retarget {

double MillisBetween(SteadyClock::time_point a, SteadyClock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

absl::StatusOr<v1::StreamRequest> StreamOpenRequest(const StreamOptions& stream) {
  if (!(stream.fps > 0.0)) return absl::InvalidArgumentError("stream fps must be positive");
  RETURN_IF_ERROR(stream.source_motion.Validate(stream.session.source));
  v1::StreamRequest request;
  ASSIGN_OR_RETURN(*request.mutable_open(), MakeOpenSession(stream.session, stream.fps));
  if (stream.skip_late.has_value()) {
    request.mutable_open()->set_queue_policy(*stream.skip_late ? v1::QUEUE_POLICY_SKIP_LATE
                                                               : v1::QUEUE_POLICY_ANSWER_ALL);
  }
  return request;
}

absl::Status ClosedBeforeOpened(const std::string& address) {
  return absl::InternalError(
      absl::StrFormat("%s closed the stream before SessionOpened", address));
}

double StreamTimeoutS(const ClientOptions& client, const StreamOptions& stream) {
  return client.rpc_timeout_s + 2.0 * stream.source_motion.frame_count() / stream.fps;
}

StreamRecorder::StreamRecorder(const StreamOptions& options, StreamReport* report)
    : options_(options),
      report_(report),
      schedule_(SteadyClock::now(), options.fps, options.late_periods),
      answered_(options.source_motion.frame_count(), 0) {
  if (options.keep_latencies) {
    report->frame_latency_ms.assign(answered_.size(), -1.0);
    report->frame_server_latency_ms.assign(answered_.size(), -1.0);
  }
}

void StreamRecorder::Opened(const v1::SessionOpened& opened, const Skeleton& target,
                            SteadyClock::time_point open_start, SteadyClock::time_point now) {
  report_->open_ms = MillisBetween(open_start, now);
  report_->result.session = opened;
  report_->result.target = target;
  report_->result.motion.fps = options_.fps;
  report_->result.motion.joint_count = target.size();
  report_->schedule_start = now;
  schedule_ = FrameSchedule(now, options_.fps, options_.late_periods);
}

bool StreamRecorder::Answer(const v1::RetargetedFrame& frame, SteadyClock::time_point now) {
  const int64_t index = frame.input_index();
  const int64_t frames = static_cast<int64_t>(answered_.size());
  int held = 0;  // skipped frames the kept result holds the neighbouring answer for
  for (const int64_t skipped : frame.skipped_input_indices()) {
    if (skipped != expected_) ++report_->out_of_order;
    expected_ = skipped + 1;
    if (skipped < 0 || skipped >= index || answered_[skipped]) continue;
    answered_[skipped] = 1;
    ++report_->skipped;
    ++held;
    if (options_.keep_latencies) report_->frame_latency_ms[skipped] = -2.0;
  }
  if (index != expected_) ++report_->out_of_order;
  expected_ = index + 1;
  if (index < 0 || index >= frames || answered_[index]) return true;
  answered_[index] = 1;
  ++report_->answered;
  const double latency_ms = MillisBetween(schedule_.CaptureTime(index), now);
  report_->latency_ms.Add(latency_ms);
  const double server_ms = frame.server_latency_us() / 1000.0;
  if (options_.keep_latencies) {
    report_->frame_latency_ms[index] = latency_ms;
    report_->frame_server_latency_ms[index] = server_ms;
  }
  report_->server_latency_ms.Add(server_ms);
  if (schedule_.IsLate(index, now)) ++report_->late;
  if (options_.keep_frames && answer_error_.ok()) {
    // A skipped frame holds the answer before it (skipped first frames hold
    // the first answer), so the result keeps one frame per input frame.
    Motion& motion = report_->result.motion;
    const bool first = motion.frame_count() == 0;
    if (!first) RepeatFrame(&motion, motion.frame_count() - 1, held);
    answer_error_ = FrameFromProto(frame, report_->result.target, &motion,
                                   absl::StrFormat("answer to frame %d", index));
    if (!answer_error_.ok()) return false;
    if (first) RepeatFrame(&motion, 0, held);
  }
  return true;
}

void StreamRecorder::End(absl::Status status, int frames_sent, SteadyClock::time_point open_start,
                         const std::string& address) {
  const int frames = static_cast<int>(answered_.size());
  report_->frames_sent = frames_sent;
  report_->wall_s = std::chrono::duration<double>(SteadyClock::now() - open_start).count();
  report_->status = std::move(status);
  if (report_->status.ok() && !answer_error_.ok()) report_->status = answer_error_;
  report_->missing = report_->frames_sent - report_->answered - report_->skipped;
  if (report_->status.ok() && options_.keep_frames &&
      report_->result.motion.frame_count() != frames) {
    report_->status = absl::DataLossError(
        absl::StrFormat("%s answered %d of %d frames", address, report_->answered, frames));
  }
}

}  // namespace retarget
