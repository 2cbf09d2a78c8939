// retarget-server-main: the retargeting gRPC service, started through the
// retarget-server launcher (server_launcher.cc), which execs it with SIGTERM
// and SIGINT blocked.
//   retarget-server --models DIR [--listen 127.0.0.1:50051] [--device auto|cpu|cuda[:N]]
//     [--precision auto|fp32|bf16 (auto: bf16 on a CPU with native bf16)]
//     [--metrics-listen 127.0.0.1:9464 | ""] [--max-batch 64] [--max-wait-us 1000]
//     [--torch-threads 1] [--blas-threads 1 (0: OPENBLAS_NUM_THREADS or one per core)]
//     [--max-streams 256] [--max-message-bytes 16777216] [--max-clip-frames 100000]
//     [--max-joints 512] [--max-clips 8] [--answer-deadline-periods 2.5 (0: never skip)]
//     [--loader-nice 5] [--transport-policy batch|other]
//     [--idle-timeout-s 60] [--write-timeout-s 10] [--grace-s 10] [--poll-ms 250]
//     [--tls-cert FILE --tls-key FILE] [--token-file FILE]
//     [--token-exempt grpc.health.v1.Health,grpc.reflection.v1alpha.ServerReflection | ""]
//     [--max-memory-bytes N (0: a quarter of the memory)] [--accept-compression off|on]
//     [--max-streams-per-connection 100] [--keepalive-s 60] [--keepalive-timeout-s 20]
//     [--min-client-ping-s 10] [--max-connection-idle-s 300] [--max-connection-age-s 1800]
// SIGTERM/SIGINT (through a self-pipe): stop taking new calls, let open streams finish for
// --grace-s, then exit 0 -- from the very start of the process: a signal that
// came while this binary was being loaded is still blocked (the launcher's
// mask) and is delivered once the handler is in place, which is the first
// code of the process to run (.preinit_array, before the libraries' static
// initialisers).
#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <chrono>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <sstream>
#include <string>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "proto/grpc_runtime.h"
#include "server/server.h"
#include "server/thread_policy.h"

namespace {

int g_signal_pipe[2] = {-1, -1};

void OnSignal(int signal_number) {
  const unsigned char byte = static_cast<unsigned char>(signal_number);
  const int saved = errno;
  [[maybe_unused]] const ssize_t written = write(g_signal_pipe[1], &byte, 1);
  errno = saved;
}

// A self-pipe: the handler (whichever thread runs it) only writes the signal
// number, and main reads it once the server is up. A failure here is
// reported by main (g_signal_pipe stays -1).
void InstallSignalHandlers() {
  if (g_signal_pipe[0] < 0 && pipe2(g_signal_pipe, O_CLOEXEC) != 0) {
    g_signal_pipe[0] = g_signal_pipe[1] = -1;
    return;
  }
  struct sigaction action {};
  action.sa_handler = OnSignal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGTERM, &action, nullptr);
  sigaction(SIGINT, &action, nullptr);
}

// The earliest code of the process that can run: the dynamic loader calls the
// executable's .preinit_array before any shared library's initialisers. Once
// the handler is in place, the signals the launcher blocked are unblocked: one
// that arrived during loading is delivered now and kept for main.
void PreinitInstallSignalHandlers(int, char**, char**) {
  InstallSignalHandlers();
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  sigprocmask(SIG_UNBLOCK, &stop_signals, nullptr);
}
__attribute__((section(".preinit_array"), used)) void (*g_preinit_signal_handlers)(
    int, char**, char**) = PreinitInstallSignalHandlers;

int Usage(const std::string& error) {
  std::cerr
      << "retarget-server: " << error
      << "\nusage: retarget-server --models DIR [--listen ADDR] [--reuse-port on|off]"
         " [--device auto|cpu|cuda[:N]]"
         " [--precision auto|fp32|bf16] [--metrics-listen ADDR] [--max-batch N] [--max-wait-us US]"
         " [--torch-threads N]"
         " [--blas-threads N] [--max-streams N]"
         " [--max-message-bytes N] [--max-clip-frames N] [--max-joints N] [--max-clips N]"
         " [--answer-deadline-periods P] [--loader-nice N] [--transport-policy batch|other]"
         " [--idle-timeout-s S] [--write-timeout-s S]"
         " [--grace-s S] [--poll-ms MS] [--tls-cert FILE --tls-key FILE]"
         " [--token-file FILE] [--token-exempt SERVICES] [--max-memory-bytes N]"
         " [--accept-compression off|on] [--max-streams-per-connection N] [--keepalive-s S]"
         " [--keepalive-timeout-s S] [--min-client-ping-s S] [--max-connection-idle-s S]"
         " [--max-connection-age-s S]\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  retarget::SetMutexDeadlockDetectionForBuild();
  std::map<std::string, std::string> flags;
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") return Usage("help");
    if (arg.rfind("--", 0) != 0) return Usage("unexpected argument '" + arg + "'");
    const size_t eq = arg.find('=');
    if (eq != std::string::npos) {
      flags[arg.substr(2, eq - 2)] = arg.substr(eq + 1);
    } else if (i + 1 < argc) {
      flags[arg.substr(2)] = argv[++i];
    } else {
      return Usage(arg + ": needs a value");
    }
  }
  retarget::ServerOptions options;
  double grace_s = 10.0;
  retarget::ThreadPolicy transport_policy = retarget::ThreadPolicy::kBatch;
  for (const auto& [name, value] : flags) {
    // A value that does not fit the option (--max-message-bytes 4294967296) is refused.
    auto as_int = [&](auto* out) {
      using Int = std::remove_pointer_t<decltype(out)>;
      int64_t v = 0;
      if (!absl::SimpleAtoi(value, &v) || v < 0 || v > std::numeric_limits<Int>::max()) {
        return false;
      }
      *out = static_cast<Int>(v);
      return true;
    };
    // A positive number of seconds, kept as milliseconds.
    auto as_seconds = [&](std::chrono::milliseconds* out) {
      double seconds = 0.0;
      if (!absl::SimpleAtod(value, &seconds) || !(seconds > 0)) return false;
      *out = std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000));
      return true;
    };
    int64_t ms = 0;
    bool ok = true;
    if (name == "models") {
      options.models_dir = value;
    } else if (name == "listen") {
      options.listen = value;
    } else if (name == "reuse-port") {
      ok = value == "on" || value == "off";
      options.reuse_port = value == "on";
    } else if (name == "device") {
      options.device = value;
    } else if (name == "precision") {
      if (absl::Status s = retarget::ParsePrecision(value).status(); !s.ok()) {
        return Usage("--precision: " + std::string(s.message()));
      }
      options.precision = value;
    } else if (name == "metrics-listen") {
      options.metrics_listen = value;
    } else if (name == "max-batch") {
      ok = as_int(&options.max_batch);
    } else if (name == "max-wait-us") {
      ok = as_int(&options.max_wait_us);
    } else if (name == "torch-threads") {
      ok = as_int(&options.threads.torch_threads) && options.threads.torch_threads >= 1;
    } else if (name == "blas-threads") {
      ok = as_int(&options.threads.blas_threads);
    } else if (name == "max-streams") {
      ok = as_int(&options.max_streams);
    } else if (name == "max-message-bytes") {
      ok = as_int(&options.max_message_bytes);
    } else if (name == "max-clip-frames") {
      ok = as_int(&options.max_clip_frames);
    } else if (name == "max-joints") {
      ok = as_int(&options.max_joints);
    } else if (name == "max-clips") {
      ok = as_int(&options.max_clips);
    } else if (name == "max-streams-per-connection") {
      ok = as_int(&options.max_streams_per_connection) && options.max_streams_per_connection >= 1;
    } else if (name == "keepalive-s") {
      ok = as_seconds(&options.keepalive_time);
    } else if (name == "keepalive-timeout-s") {
      ok = as_seconds(&options.keepalive_timeout);
    } else if (name == "min-client-ping-s") {
      ok = as_seconds(&options.min_client_ping_interval);
    } else if (name == "max-connection-idle-s") {
      ok = as_seconds(&options.max_connection_idle);
    } else if (name == "max-connection-age-s") {
      ok = as_seconds(&options.max_connection_age);
    } else if (name == "loader-nice") {
      ok = as_int(&options.loader_nice);
    } else if (name == "transport-policy") {
      absl::StatusOr<retarget::ThreadPolicy> policy = retarget::ParseThreadPolicy(value);
      if (!policy.ok())
        return Usage("--transport-policy: " + std::string(policy.status().message()));
      transport_policy = *policy;
    } else if (name == "answer-deadline-periods") {
      ok = absl::SimpleAtod(value, &options.answer_deadline_periods);
    } else if (name == "idle-timeout-s") {
      ok = as_seconds(&options.idle_timeout);
    } else if (name == "write-timeout-s") {
      ok = as_seconds(&options.write_timeout);
    } else if (name == "grace-s") {
      ok = absl::SimpleAtod(value, &grace_s) && grace_s >= 0;
    } else if (name == "poll-ms") {
      ok = as_int(&ms) && ms > 0;
      options.poll_interval = std::chrono::milliseconds(ms);
    } else if (name == "tls-cert") {
      options.tls_cert_file = value;
    } else if (name == "tls-key") {
      options.tls_key_file = value;
    } else if (name == "token-file") {
      std::ifstream in(value);
      if (!in) return Usage("--token-file: cannot read '" + value + "'");
      std::stringstream text;
      text << in.rdbuf();
      options.token = std::string(absl::StripAsciiWhitespace(text.str()));
      if (options.token.empty()) return Usage("--token-file: '" + value + "' is empty");
    } else if (name == "token-exempt") {
      options.token_exempt = value;
    } else if (name == "max-memory-bytes") {
      ok = as_int(&options.max_memory_bytes);
    } else if (name == "accept-compression") {
      ok = value == "on" || value == "off";
      options.accept_compression = value == "on";
    } else {
      return Usage("unknown flag --" + name);
    }
    if (!ok) return Usage("--" + name + ": bad value '" + value + "'");
  }

  // Again, in case a library's initialiser replaced the handlers.
  InstallSignalHandlers();
  if (g_signal_pipe[0] < 0) {
    std::cerr << "retarget-server: pipe: " << std::strerror(errno) << "\n";
    return 1;
  }

  // Before the server starts a thread: gRPC's, the opener's and the loader's
  // inherit it; the inference thread sets its own (thread_policy.h).
  if (absl::Status status = retarget::SetThisThreadsPolicy(transport_policy); !status.ok()) {
    std::cerr << "retarget-server: --transport-policy "
              << retarget::ThreadPolicyName(transport_policy) << ": " << status.message()
              << "; the transport runs under the policy it has" << std::endl;
  }
  absl::StatusOr<std::unique_ptr<retarget::RetargetServer>> server =
      retarget::RetargetServer::Start(options);
  if (!server.ok()) {
    std::cerr << "retarget-server: " << server.status() << "\n";
    return 1;
  }
  std::cerr << "retarget-server: listening on port " << (*server)->port();
  if ((*server)->metrics_port() > 0) std::cerr << ", metrics on port " << (*server)->metrics_port();
  std::cerr << std::endl;
  std::cerr << "retarget-server: GRU precision " << retarget::PrecisionName((*server)->precision())
            << " (--precision " << options.precision << ")" << std::endl;
  std::cerr << "retarget-server: inference threads: torch " << options.threads.torch_threads
            << ", OpenBLAS "
            << (options.threads.blas_threads > 0 ? std::to_string(options.threads.blas_threads)
                                                 : std::string("as configured"))
            << "; transport threads " << retarget::ThreadPolicyLinuxName(transport_policy)
            << ", the inference thread "
            << retarget::ThreadPolicyLinuxName(retarget::ThreadPolicy::kOther) << std::endl;

  unsigned char signal_number = 0;
  while (read(g_signal_pipe[0], &signal_number, 1) < 0 && errno == EINTR) {
  }
  std::cerr << "retarget-server: signal " << static_cast<int>(signal_number) << ", draining (grace "
            << grace_s << " s)" << std::endl;
  const int left =
      (*server)->Shutdown(std::chrono::milliseconds(static_cast<int64_t>(grace_s * 1000)));
  std::cerr << "retarget-server: stopped (" << left << " streams cancelled at the deadline)"
            << std::endl;
  return 0;
}
