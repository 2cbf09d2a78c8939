// The token checked on a call's metadata before any of its messages is read
// (server/token_check.cc), and what unauthenticated or compressed requests
// cost the server: nothing is parsed or inflated for them.
#include "server/token_check.h"

#include <chrono>
#include <cstdint>
#include <fstream>
#include <future>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "health.grpc.pb.h"
#include "tests/server/server_test_util.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

using testing::ServerTest;

constexpr char kClipMethod[] = "/retarget.v1.Retargeter/RetargetClip";

// Sends `body` as the request of the unary `method`, with the bearer `token`
// when not empty, compressed with `compression`; the call's status.
grpc::Status CallRaw(const std::shared_ptr<grpc::Channel>& channel, const std::string& method,
                     const std::string& body, const std::string& token,
                     grpc_compression_algorithm compression = GRPC_COMPRESS_NONE) {
  grpc::GenericStub stub(channel);
  grpc::ClientContext context;
  if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
  context.set_compression_algorithm(compression);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  grpc::Slice slice(body);
  grpc::ByteBuffer request(&slice, 1);
  grpc::ByteBuffer response;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&context, method, grpc::StubOptions(), &request, &response,
                 [&done](grpc::Status status) { done.set_value(std::move(status)); });
  return done.get_future().get();
}

// A message whose only content is an unknown field (number 15) of `bytes`
// zeros: parsed, it is a clip without frames; gzip makes it about 1,000 times
// smaller.
std::string UnknownFieldOfZeros(uint64_t bytes) {
  std::string out = "\x7a";  // field 15, length-delimited
  for (uint64_t v = bytes;;) {
    const uint8_t low = v & 0x7f;
    v >>= 7;
    out.push_back(static_cast<char>(v != 0 ? low | 0x80 : low));
    if (v == 0) break;
  }
  out.append(bytes, '\0');
  return out;
}

// Not a protocol buffer (a varint that never ends): parsing it fails.
const std::string kUnparsable = "\xff\xff\xff\xff";

// The peak resident set of process `pid` (VmHWM, kB).
long PeakResidentKb(pid_t pid) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stol(line.substr(6));
  }
  return 0;
}

grpc::Status CheckHealth(const std::shared_ptr<grpc::Channel>& channel) {
  auto health = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  grpc::health::v1::HealthCheckResponse response;
  return health->Check(&context, grpc::health::v1::HealthCheckRequest(), &response);
}

TEST(TokenCheckTest, BearerTokenMatchesOnlyTheWholeToken) {
  EXPECT_TRUE(BearerTokenMatches("Bearer s3cret", "s3cret"));
  EXPECT_FALSE(BearerTokenMatches("Bearer s3cre", "s3cret"));
  EXPECT_FALSE(BearerTokenMatches("Bearer s3crett", "s3cret"));
  EXPECT_FALSE(BearerTokenMatches("Bearer s3creT", "s3cret"));
  EXPECT_FALSE(BearerTokenMatches("bearer s3cret", "s3cret"));
  EXPECT_FALSE(BearerTokenMatches("s3cret", "s3cret"));
  EXPECT_FALSE(BearerTokenMatches("", "s3cret"));
}

// A RetargetClip's request is read and decoded before its handler runs, so
// the token is checked on the call's metadata: bytes that are no message at
// all get UNAUTHENTICATED without a token (had they been parsed, the parse
// would have failed first), and reach the parser only with it.
TEST_F(ServerTest, ServerRefusesACallWithoutTheTokenBeforeParsingItsRequest) {
  ServerOptions options;
  options.token = "s3cret";
  StartServer(options);  // health needs no token (--token-exempt's default)
  for (const std::string token : {"", "wrong", "s3cre"}) {
    const grpc::Status refused = CallRaw(channel_, kClipMethod, kUnparsable, token);
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::UNAUTHENTICATED) << token;
    EXPECT_EQ(refused.error_message(), kBearerTokenError);
  }
  const grpc::Status parsed = CallRaw(channel_, kClipMethod, kUnparsable, "s3cret");
  EXPECT_FALSE(parsed.ok());
  EXPECT_NE(parsed.error_code(), grpc::StatusCode::UNAUTHENTICATED) << parsed.error_message();
  // A Stream without the token never has its first message read.
  grpc::ClientContext context;
  auto stream = stub_->Stream(&context);
  stream->WritesDone();
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(CheckHealth(channel_).ok());
}

// --token-exempt "": health needs the token too.
TEST_F(ServerTest, ServerWithNoTokenExemptionsRefusesHealthWithoutTheToken) {
  ServerOptions options;
  options.token = "s3cret";
  options.token_exempt = "";
  StartServer(options, /*wait_until_serving=*/false);
  EXPECT_EQ(CheckHealth(channel_).error_code(), grpc::StatusCode::UNAUTHENTICATED);
}

// gzip and deflate are refused at the call's metadata (UNIMPLEMENTED, the
// status gRPC gives an algorithm the server does not take) before the body is
// inflated; the same body uncompressed is read as usual.
TEST_F(ServerTest, ServerRefusesCompressedRequestsBeforeInflatingThem) {
  StartServer();
  const std::string zeros = UnknownFieldOfZeros(8 << 20);
  for (grpc_compression_algorithm algorithm : {GRPC_COMPRESS_GZIP, GRPC_COMPRESS_DEFLATE}) {
    const grpc::Status refused = CallRaw(channel_, kClipMethod, zeros, "", algorithm);
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::UNIMPLEMENTED) << refused.error_message();
  }
  const grpc::Status plain = CallRaw(channel_, kClipMethod, zeros, "");
  EXPECT_EQ(plain.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << plain.error_message();
  EXPECT_EQ(plain.error_message(), "frames: empty clip");
}

// --accept-compression on: --max-message-bytes bounds the inflated size.
TEST_F(ServerTest, ServerAcceptingCompressionBoundsTheInflatedSize) {
  ServerOptions options;
  options.accept_compression = true;
  options.max_message_bytes = 1 << 20;
  StartServer(options);
  const grpc::Status small = CallRaw(channel_, kClipMethod, UnknownFieldOfZeros(1 << 10), "",
                                     GRPC_COMPRESS_GZIP);
  EXPECT_EQ(small.error_message(), "frames: empty clip");
  const grpc::Status inflated = CallRaw(channel_, kClipMethod, UnknownFieldOfZeros(8 << 20), "",
                                        GRPC_COMPRESS_GZIP);
  EXPECT_EQ(inflated.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
      << inflated.error_message();
  std::cerr << "inflated: " << inflated.error_message() << "\n";
}

// The real process, flooded from four threads with gzip bombs without a
// token, gzip bombs with it and large bodies without it: each is refused, and
// its peak resident set grows by less than the bodies would take inflated.
TEST_F(ServerTest, ServerProcessGainsLittleFromUnauthenticatedOrCompressedRequests) {
  const std::string dir = testing::MakeTempDir();
  const std::string token_file = dir + "/token";
  std::ofstream(token_file) << "s3cret\n";
  testing::ServerProcess process(models_dir_, {"--token-file", token_file});
  channel_ = grpc::CreateChannel(process.address(), grpc::InsecureChannelCredentials());
  ASSERT_TRUE(WaitServing(std::chrono::seconds(20))) << process.Log();
  ASSERT_EQ(CallRaw(channel_, kClipMethod, UnknownFieldOfZeros(1 << 10), "s3cret").error_message(),
            "frames: empty clip");
  const long before = PeakResidentKb(process.pid());
  const std::string bomb = UnknownFieldOfZeros(32 << 20);  // 32 MB inflated, ~32 KB sent
  const std::string large = UnknownFieldOfZeros(8 << 20);
  std::vector<std::thread> clients;
  std::vector<grpc::Status> statuses(12);
  for (int t = 0; t < 4; ++t) {
    clients.emplace_back([&, t] {
      statuses[3 * t] = CallRaw(channel_, kClipMethod, bomb, "", GRPC_COMPRESS_GZIP);
      statuses[3 * t + 1] = CallRaw(channel_, kClipMethod, bomb, "s3cret", GRPC_COMPRESS_GZIP);
      statuses[3 * t + 2] = CallRaw(channel_, kClipMethod, large, "");
    });
  }
  for (std::thread& client : clients) client.join();
  for (int t = 0; t < 4; ++t) {
    EXPECT_EQ(statuses[3 * t].error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_EQ(statuses[3 * t + 1].error_code(), grpc::StatusCode::UNIMPLEMENTED);
    EXPECT_EQ(statuses[3 * t + 2].error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  const long grown_kb = PeakResidentKb(process.pid()) - before;
  std::cerr << "peak resident set grew by " << grown_kb << " kB\n";
  EXPECT_LT(grown_kb, 32 * 1024);  // one bomb inflated alone would be 32 MB

  // --accept-compression on: the same bombs with the token are inflated, and
  // refused at --max-message-bytes.
  testing::ServerProcess accepting(models_dir_, {"--token-file", token_file, "--max-message-bytes",
                                                 "1048576", "--accept-compression", "on"});
  channel_ = grpc::CreateChannel(accepting.address(), grpc::InsecureChannelCredentials());
  ASSERT_TRUE(WaitServing(std::chrono::seconds(20))) << accepting.Log();
  ASSERT_EQ(CallRaw(channel_, kClipMethod, UnknownFieldOfZeros(1 << 10), "s3cret",
                    GRPC_COMPRESS_GZIP)
                .error_message(),
            "frames: empty clip");
  const long accepting_before = PeakResidentKb(accepting.pid());
  clients.clear();
  for (int t = 0; t < 4; ++t) {
    clients.emplace_back([&, t] {
      statuses[t] = CallRaw(channel_, kClipMethod, bomb, "s3cret", GRPC_COMPRESS_GZIP);
    });
  }
  for (std::thread& client : clients) client.join();
  for (int t = 0; t < 4; ++t) {
    EXPECT_EQ(statuses[t].error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
        << statuses[t].error_message();
  }
  const long accepting_grown_kb = PeakResidentKb(accepting.pid()) - accepting_before;
  std::cerr << "accepting compression, peak resident set grew by " << accepting_grown_kb
            << " kB\n";
  EXPECT_LT(accepting_grown_kb, 4 * 32 * 1024);  // less than the four inflated whole
}

}  // namespace
}  // namespace retarget
