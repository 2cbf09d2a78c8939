// The bookkeeping of one paced stream's answers (latency, late, missing,
// out-of-order, the answers themselves when kept) into a StreamReport, shared
// by the one-stream client (RetargetClient::Stream, a reader thread) and the
// load generator (client/load_generator.h, one event loop for all streams).
#pragma once

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/pacing.h"
#include "client/retarget_client.h"
#include "retarget/v1/retarget.pb.h"

namespace retarget {

double MillisBetween(SteadyClock::time_point a, SteadyClock::time_point b);

// The checks before a stream (fps, the motion on the session's source) and its
// first message, the open; an error naming what is wrong.
absl::StatusOr<v1::StreamRequest> StreamOpenRequest(const StreamOptions& stream);

// A stream the server ended before its SessionOpened, without an error.
absl::Status ClosedBeforeOpened(const std::string& address);

// A stream call's deadline from now: the stream's duration plus a generous
// margin (rpc_timeout_s) for opening and draining.
double StreamTimeoutS(const ClientOptions& client, const StreamOptions& stream);

class StreamRecorder {
 public:
  // `options` and `report` outlive the recorder.
  StreamRecorder(const StreamOptions& options, StreamReport* report);

  // The SessionOpened answer arrived at `now` for an open sent at `open_start`;
  // answers will be on `target`. The schedule starts now: frame i is captured
  // at now + i / fps.
  void Opened(const v1::SessionOpened& opened, const Skeleton& target,
              SteadyClock::time_point open_start, SteadyClock::time_point now);
  const FrameSchedule& schedule() const { return schedule_; }

  // One answer, arrived at `now`. False when a kept answer could not be read
  // (the stream should be cancelled; End reports why).
  bool Answer(const v1::RetargetedFrame& frame, SteadyClock::time_point now);

  // The call ended with `status` after `frames_sent` frames.
  void End(absl::Status status, int frames_sent, SteadyClock::time_point open_start,
           const std::string& address);

 private:
  const StreamOptions& options_;
  StreamReport* report_;
  FrameSchedule schedule_;
  std::vector<char> answered_;
  int64_t expected_ = 0;
  absl::Status answer_error_;
};

}  // namespace retarget
