#include "tests/server/raw_http2_client.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <string>

namespace retarget::testing {
namespace {

constexpr uint8_t kData = 0x0, kHeaders = 0x1, kRstStream = 0x3, kSettings = 0x4, kGoAway = 0x7;
constexpr uint8_t kEndStream = 0x1, kAck = 0x1, kEndHeaders = 0x4;
constexpr size_t kMaxFramePayload = 16384;  // HTTP/2's default SETTINGS_MAX_FRAME_SIZE

std::string Frame(uint8_t type, uint8_t flags, uint32_t stream, const std::string& payload) {
  std::string out;
  const uint32_t n = static_cast<uint32_t>(payload.size());
  out.push_back(static_cast<char>(n >> 16));
  out.push_back(static_cast<char>(n >> 8));
  out.push_back(static_cast<char>(n));
  out.push_back(static_cast<char>(type));
  out.push_back(static_cast<char>(flags));
  for (int shift = 24; shift >= 0; shift -= 8) out.push_back(static_cast<char>(stream >> shift));
  return out + payload;
}

// HPACK "literal header field without indexing, new name", no Huffman
// coding; names and values under 127 bytes.
std::string Header(const std::string& name, const std::string& value) {
  std::string out(1, '\0');
  out.push_back(static_cast<char>(name.size()));
  out += name;
  out.push_back(static_cast<char>(value.size()));
  return out + value;
}

bool SendAll(int fd, const std::string& bytes) {
  size_t sent = 0;
  while (sent < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) return false;
    sent += static_cast<size_t>(n);
  }
  return true;
}

// Reads exactly `n` bytes within `timeout_ms`; false on EOF, error or timeout.
bool ReadExactly(int fd, size_t n, int timeout_ms, std::string* out) {
  out->clear();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (out->size() < n) {
    const int left = static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                          deadline - std::chrono::steady_clock::now())
                                          .count());
    if (left <= 0) return false;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, left) <= 0) return false;
    char buffer[4096];
    const ssize_t got = ::recv(fd, buffer, std::min(sizeof(buffer), n - out->size()), 0);
    if (got <= 0) return false;
    out->append(buffer, static_cast<size_t>(got));
  }
  return true;
}

}  // namespace

WindowlessCall::WindowlessCall(int port, const std::string& method, const std::string& message) {
  fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd_ < 0) return;
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd_, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0) return;
  // SETTINGS_INITIAL_WINDOW_SIZE (0x4) = 0: no stream may send this client data.
  const std::string no_window("\x00\x04\x00\x00\x00\x00", 6);
  std::string bytes = "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + Frame(kSettings, 0, 0, no_window);
  bytes += Frame(kSettings, kAck, 0, "");  // the server's SETTINGS, acknowledged ahead
  const std::string headers =
      Header(":method", "POST") + Header(":scheme", "http") + Header(":path", method) +
      Header(":authority", "127.0.0.1:" + std::to_string(port)) +
      Header("content-type", "application/grpc") + Header("te", "trailers");
  bytes += Frame(kHeaders, kEndHeaders, 1, headers);
  std::string body(1, '\0');  // not compressed, then the length, big-endian
  const uint32_t n = static_cast<uint32_t>(message.size());
  for (int shift = 24; shift >= 0; shift -= 8) body.push_back(static_cast<char>(n >> shift));
  body += message;
  for (size_t at = 0; at < body.size(); at += kMaxFramePayload) {
    const std::string part = body.substr(at, kMaxFramePayload);
    bytes += Frame(kData, at + kMaxFramePayload >= body.size() ? kEndStream : 0, 1, part);
  }
  ok_ = SendAll(fd_, bytes);
}

WindowlessCall::~WindowlessCall() {
  if (fd_ >= 0) ::close(fd_);
}

bool WindowlessCall::WaitForReset(int timeout_ms) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  std::string header, payload;
  while (std::chrono::steady_clock::now() < deadline) {
    const int left = static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                          deadline - std::chrono::steady_clock::now())
                                          .count());
    if (!ReadExactly(fd_, 9, left, &header)) {
      // EOF (the server closed the connection) counts; a timeout does not.
      pollfd p{fd_, POLLIN, 0};
      char c;
      return ::poll(&p, 1, 0) > 0 && ::recv(fd_, &c, 1, MSG_PEEK) == 0;
    }
    const size_t length = (static_cast<uint8_t>(header[0]) << 16) |
                          (static_cast<uint8_t>(header[1]) << 8) | static_cast<uint8_t>(header[2]);
    const uint8_t type = static_cast<uint8_t>(header[3]);
    if (!ReadExactly(fd_, length, 1000, &payload)) return false;
    if (type == kRstStream || type == kGoAway) return true;
  }
  return false;
}

}  // namespace retarget::testing
