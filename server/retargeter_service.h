// The retarget.v1.Retargeter service on gRPC's callback API. One reactor per
// live call (Stream, StreamStage: server/live_reactor.h) owns its sessions and
// deletes itself in OnDone; nothing blocks in a reaction: frames go to the
// StepBatcher's inference thread, whose completion starts the write. One read
// and one write are in flight at a time per call.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <set>
#include <string>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "retarget/v1/retarget.grpc.pb.h"
#include "server/background_worker.h"
#include "server/queue_policy.h"
#include "server/session_request.h"

namespace retarget {

class Metrics;
class ModelRepository;
class LiveCall;
template <typename Wire>
class LiveReactor;
class StepBatcher;

struct ServiceOptions {
  int max_streams = 256;
  int max_clip_frames = 100000;
  // Joints of a source or target skeleton (per-frame work and answers grow
  // with them on the shared inference thread).
  int max_joints = kDefaultMaxJoints;
  // Clips in progress at once; more get RESOURCE_EXHAUSTED (each one's slices
  // take turns with the streams' batches on the one inference thread).
  int max_clips = 8;
  // A clip whose answer could exceed this (gRPC's send limit) is refused
  // before any work: frames x target joints bound its size.
  int64_t max_response_bytes = 16 << 20;
  // A stream that sends nothing for this long is ended (DEADLINE_EXCEEDED).
  std::chrono::milliseconds idle_timeout{60000};
  // A stream whose answer the client has not taken for this long (it sends
  // but does not read: the answer's write waits on flow control) is cancelled,
  // freeing its --max-streams slot and its model version; meanwhile every
  // batch of that version would wait --max-wait-us for it.
  std::chrono::milliseconds write_timeout{10000};
  // A stream frame's answer deadline in its frame periods (queue_policy.h).
  double answer_deadline_periods = kDefaultAnswerDeadlinePeriods;
  // When set, calls need "authorization: Bearer <token>".
  std::string token;
  // The nice value of the thread that opens streams (BackgroundWorker): below
  // the inference and gRPC threads, so that a burst of opens waits for the
  // open streams' steps instead of delaying them.
  int opener_nice = 5;
};

class RetargeterService final : public v1::Retargeter::CallbackService {
 public:
  RetargeterService(ModelRepository* repository, StepBatcher* batcher, Metrics* metrics,
                    ServiceOptions options);
  ~RetargeterService() override;

  grpc::ServerBidiReactor<v1::StreamRequest, v1::StreamResponse>* Stream(
      grpc::CallbackServerContext* context) override;
  grpc::ServerBidiReactor<v1::StageRequest, v1::StageResponse>* StreamStage(
      grpc::CallbackServerContext* context) override;
  grpc::ServerUnaryReactor* RetargetClip(grpc::CallbackServerContext* context,
                                         const v1::RetargetClipRequest* request,
                                         v1::RetargetClipResponse* response) override;
  grpc::ServerUnaryReactor* ListModels(grpc::CallbackServerContext* context,
                                       const v1::ListModelsRequest* request,
                                       v1::ListModelsResponse* response) override;

  // New calls get UNAVAILABLE from now on; open streams go on.
  void StopAccepting() { accepting_ = false; }
  int open_streams() const { return open_streams_.load(); }
  int open_clips() const { return open_clips_.load(); }
  int unsent_clip_answers() const { return unsent_answers_.load(); }
  // Waits until no stream is open and no clip in progress, or `deadline`;
  // true when none is left (a drain lets clips finish as it lets streams).
  bool WaitForStreams(std::chrono::steady_clock::time_point deadline);

 private:
  template <typename Wire>
  friend class LiveReactor;

  // OK, UNAUTHENTICATED or UNAVAILABLE (shutting down).
  grpc::Status Admit(const grpc::CallbackServerContext* context) const;
  // A live call of `Wire`: counted as one open stream, registered, admitted.
  template <typename Wire>
  LiveReactor<Wire>* StartLive(grpc::CallbackServerContext* context);
  void Register(LiveCall* reactor);
  // The call is done (OnDone): the sweeper no longer sees it.
  void Unregister(LiveCall* reactor);
  // A call gives back the `streams` of --max-streams it held (a stage, one per
  // performer) just before its status goes out, so a client that has read the
  // status of one call can open the next in its place.
  void FreeStreams(int streams);
  // `more` open streams for a stage's further performers; false (nothing
  // taken) when they would exceed --max-streams.
  bool ReserveStreams(int more);
  void SweepIdle();
  // A clip admitted by RetargetClip is finished: counted off, waiters woken.
  void ClipDone();
  // Answers the clip and calls ClipDone, exactly once.
  using ClipFinish = std::function<void(const grpc::Status&)>;
  // On the opener thread: a RetargetClip's session opened, its answer bounded,
  // then its frames decoded and stepped in slices on the inference thread.
  void StartClip(grpc::CallbackServerContext* context, const v1::RetargetClipRequest* request,
                 v1::RetargetClipResponse* response, const ClipFinish& finish, int frames,
                 std::chrono::steady_clock::time_point received);

  ModelRepository* const repository_;
  StepBatcher* const batcher_;
  Metrics* const metrics_;
  const ServiceOptions options_;
  std::atomic<bool> accepting_{true};
  std::atomic<int> open_streams_{0};
  std::atomic<int> open_clips_{0};
  // Clip calls not yet done (their answers not yet taken), RetargetClip's.
  std::atomic<int> unsent_answers_{0};

  std::mutex mu_;
  std::condition_variable cv_;
  std::set<LiveCall*> reactors_;  // guarded by mu_
  bool stop_ = false;
  std::thread sweeper_;
  // Runs the live calls' and RetargetClip's opens. Every call is done before
  // the service is destroyed (the server's Wait), so no job outlives its call.
  BackgroundWorker opener_;
};

}  // namespace retarget
