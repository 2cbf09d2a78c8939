// A test double of the retarget.v1.Retargeter service for the client's own
// tests (never a product part): it "retargets" by copying each source joint's
// rotation onto the target joint of the same name (others stay at identity)
// and echoing the root translation, index and capture time.
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <set>
#include <string>

#include <grpcpp/grpcpp.h>

#include "retarget/v1/retarget.grpc.pb.h"

namespace retarget::testing {

struct FakeOptions {
  std::string required_token;  // when set, calls need "authorization: Bearer <it>"
  int answer_delay_ms = 0;     // sleep before each streamed answer
  bool health_service = true;  // grpc.health.v1 (default health check service)
  // Skips (answers nothing for) frames whose index % skip_period is 1, named
  // in the next answer's skipped_input_indices, as an overloaded server does.
  int skip_period = 0;
};

class FakeRetargeter final : public v1::Retargeter::Service {
 public:
  explicit FakeRetargeter(const FakeOptions& options) : options_(options) {}

  grpc::Status Stream(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::StreamResponse, v1::StreamRequest>* stream) override;
  grpc::Status RetargetClip(grpc::ServerContext* context, const v1::RetargetClipRequest* request,
                            v1::RetargetClipResponse* response) override;
  grpc::Status ListModels(grpc::ServerContext* context, const v1::ListModelsRequest* request,
                          v1::ListModelsResponse* response) override;

  std::atomic<int> streams_opened{0};
  // The distinct client addresses (ip:port, one per TCP connection) streams came from.
  std::set<std::string> stream_peers() const {
    std::lock_guard<std::mutex> lock(peers_mu_);
    return stream_peers_;
  }
  std::atomic<int> last_auth_ok{-1};
  std::atomic<int> last_queue_policy{-1};  // OpenSession.queue_policy of the last stream

 private:
  grpc::Status CheckToken(grpc::ServerContext* context);
  FakeOptions options_;
  mutable std::mutex peers_mu_;
  std::set<std::string> stream_peers_;  // guarded by peers_mu_
};

// The fake served on a free loopback port.
class FakeServer {
 public:
  explicit FakeServer(const FakeOptions& options = {});
  ~FakeServer();
  const std::string& address() const { return address_; }
  FakeRetargeter& service() { return service_; }

 private:
  FakeRetargeter service_;
  std::unique_ptr<grpc::Server> server_;
  std::string address_;
};

}  // namespace retarget::testing
