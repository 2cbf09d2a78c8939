// retarget-server: what users (and container runtimes) start. It blocks
// SIGTERM and SIGINT and execs the server proper, retarget-server-main, from
// its own folder, keeping the pid and the arguments. The blocked mask survives
// exec, so a signal sent while retarget-server-main is still being loaded
// (LibTorch's relocations and static initialisers take 0.3-3 s on a busy
// machine, before any of the server's code can run) stays pending until the
// server has its handler in place and unblocks it, instead of killing the
// process with 143. It uses nothing but libc, so it gets to
// sigprocmask well under a millisecond after its own exec.
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstring>

namespace {
constexpr char kServer[] = "retarget-server-main";
}  // namespace

int main(int /*argc*/, char** argv) {
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  sigprocmask(SIG_BLOCK, &stop_signals, nullptr);

  // <this binary's folder>/retarget-server-main
  char server[PATH_MAX];
  const ssize_t length = readlink("/proc/self/exe", server, sizeof(server) - sizeof(kServer));
  if (length > 0) server[length] = '\0';
  char* slash = length > 0 ? std::strrchr(server, '/') : nullptr;
  if (slash == nullptr) {
    std::fprintf(stderr, "retarget-server: cannot find its own path: %s\n", std::strerror(errno));
    return 1;
  }
  std::memcpy(slash + 1, kServer, sizeof(kServer));
  execv(server, argv);
  std::fprintf(stderr, "retarget-server: cannot run %s: %s\n", server, std::strerror(errno));
  return 127;
}
