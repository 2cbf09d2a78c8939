// The /metrics endpoint (server/metrics.cc): only GET is served, and no
// request body is buffered beyond a few KB.
#include "server/metrics.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <httplib.h>

namespace retarget {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

// Sends `request` to loopback `port` and returns what comes back within 5 s
// (up to the first 4 KB), or "" when nothing does.
std::string Exchange(int port, const std::string& request) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return "";
  timeval timeout{5, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof(timeout));
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string answer;
  if (connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0) {
    size_t sent = 0;
    while (sent < request.size()) {
      const ssize_t n = send(fd, request.data() + sent, request.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) break;
      sent += static_cast<size_t>(n);
    }
    char buffer[4096];
    const ssize_t n = recv(fd, buffer, sizeof(buffer), 0);
    if (n > 0) answer.assign(buffer, static_cast<size_t>(n));
  }
  close(fd);
  return answer;
}

class MetricsHttpServerTest : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_TRUE(http_.Start("127.0.0.1:0").ok()); }
  Metrics metrics_;
  MetricsHttpServer http_{&metrics_};
};

TEST_F(MetricsHttpServerTest, MetricsAreServedToGet) {
  httplib::Client client("127.0.0.1", http_.port());
  const auto page = client.Get("/metrics");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_THAT(page->body, HasSubstr("retarget_open_streams"));
}

// A POST announcing 512 MB is answered 405 at once, while its body has
// barely begun: the server reads none of it (before, it buffered the whole
// body and then said 404).
TEST_F(MetricsHttpServerTest, MetricsRefusesAPostBeforeReadingItsBody) {
  const std::string answer =
      Exchange(http_.port(), "POST /metrics HTTP/1.1\r\nHost: localhost\r\nContent-Length: " +
                                 std::to_string(512u << 20) + "\r\n\r\n" + std::string(1024, 'x'));
  EXPECT_THAT(answer, StartsWith("HTTP/1.1 405"));
  EXPECT_THAT(answer, HasSubstr("Allow: GET, HEAD"));
}

// A GET announcing a 512 MB body is answered at once: its body is not read
// either (cpp-httplib reads none for GET; the payload limit, 4 KB, holds for
// whatever method would).
TEST_F(MetricsHttpServerTest, MetricsAnswersAGetWithoutReadingItsBody) {
  const std::string answer =
      Exchange(http_.port(), "GET /metrics HTTP/1.1\r\nHost: localhost\r\nContent-Length: " +
                                 std::to_string(512u << 20) + "\r\n\r\n" + std::string(1024, 'x'));
  EXPECT_THAT(answer, StartsWith("HTTP/1.1 200"));
}

}  // namespace
}  // namespace retarget
