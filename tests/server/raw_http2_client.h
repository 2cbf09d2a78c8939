// A deliberately bad HTTP/2 client for the server's fault tests: it sends one
// gRPC call's request on a connection whose stream window it sets to 0, so
// the server can never send the answer's body (a client that does not read),
// and it keeps the connection open until destroyed.
#pragma once

#include <string>

namespace retarget::testing {

class WindowlessCall {
 public:
  // Connects to 127.0.0.1:`port` and sends `method` ("/pkg.Service/Method")
  // with `message` (a serialized request) as one gRPC message. ok() says
  // whether the connection and the sends went through.
  WindowlessCall(int port, const std::string& method, const std::string& message);
  ~WindowlessCall();
  WindowlessCall(const WindowlessCall&) = delete;
  WindowlessCall& operator=(const WindowlessCall&) = delete;

  bool ok() const { return ok_; }
  // Reads frames for up to `timeout_ms` and returns whether the server reset
  // the stream (RST_STREAM) or closed the connection (GOAWAY or EOF).
  bool WaitForReset(int timeout_ms);

 private:
  int fd_ = -1;
  bool ok_ = false;
};

}  // namespace retarget::testing
