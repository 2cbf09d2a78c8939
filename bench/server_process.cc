#include "bench/server_process.h"

#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <httplib.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "server/proc_stat.h"

namespace retarget::bench {
namespace {

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// The number after `key` in `text`, 0 when absent.
// 64-bit: a long-lived thread's context switches pass 2^31.
int64_t NumberAfter(const std::string& text, const std::string& key) {
  const size_t at = text.find(key);
  return at == std::string::npos ? 0 : std::strtoll(text.c_str() + at + key.size(), nullptr, 10);
}

}  // namespace

bool PinTo(const std::vector<int>& cpus) {
  cpu_set_t set;
  CPU_ZERO(&set);
  for (int cpu : cpus) CPU_SET(cpu, &set);
  return sched_setaffinity(0, sizeof(set), &set) == 0;
}

std::string FileTail(const std::string& path, size_t max_bytes) {
  const std::string text = ReadFile(path);
  return text.size() <= max_bytes ? text : text.substr(text.size() - max_bytes);
}

absl::StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::Start(
    const std::string& binary, const std::string& models_dir,
    const std::vector<std::string>& extra_args, const std::string& log_path, double timeout_s,
    const std::vector<int>& cpus) {
  std::vector<std::string> args = {binary,        "--models",         models_dir,   "--listen",
                                   "127.0.0.1:0", "--metrics-listen", "127.0.0.1:0"};
  args.insert(args.end(), extra_args.begin(), extra_args.end());
  std::vector<char*> argv;
  for (std::string& arg : args) argv.push_back(arg.data());
  argv.push_back(nullptr);

  const int log_fd = open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (log_fd < 0) {
    return absl::UnavailableError(absl::StrCat("cannot write ", log_path, ": ", strerror(errno)));
  }
  const pid_t pid = fork();
  if (pid < 0) {
    close(log_fd);
    return absl::UnavailableError(absl::StrCat("fork: ", strerror(errno)));
  }
  if (pid == 0) {
    dup2(log_fd, STDOUT_FILENO);
    dup2(log_fd, STDERR_FILENO);
    if (!cpus.empty() && !PinTo(cpus)) {
      std::fprintf(stderr, "sched_setaffinity: %s\n", strerror(errno));
      _exit(127);
    }
    execv(argv[0], argv.data());
    std::fprintf(stderr, "exec %s: %s\n", argv[0], strerror(errno));
    _exit(127);
  }
  close(log_fd);
  std::unique_ptr<ServerProcess> server(new ServerProcess());
  server->pid_ = pid;
  server->log_path_ = log_path;

  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000));
  while (std::chrono::steady_clock::now() < deadline) {
    const std::string log = ReadFile(log_path);
    server->port_ = static_cast<int>(NumberAfter(log, "listening on port "));
    server->metrics_port_ = static_cast<int>(NumberAfter(log, "metrics on port "));
    if (server->port_ > 0 && server->metrics_port_ > 0) return server;
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) {
      server->pid_ = -1;
      return absl::UnavailableError(
          absl::StrCat(binary, " exited at start (status ", status, "):\n", FileTail(log_path)));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return absl::UnavailableError(absl::StrCat(binary, " did not report its port within ", timeout_s,
                                             " s:\n", FileTail(log_path)));
}

ServerProcess::~ServerProcess() { Stop(); }

std::string ServerProcess::address() const { return absl::StrCat("127.0.0.1:", port_); }

absl::StatusOr<MemoryUsage> ServerProcess::Memory() const {
  const std::string status = ReadFile(absl::StrCat("/proc/", pid_, "/status"));
  MemoryUsage usage;
  usage.rss_kb = NumberAfter(status, "VmRSS:");
  usage.hwm_kb = NumberAfter(status, "VmHWM:");
  if (usage.rss_kb <= 0) return absl::NotFoundError(absl::StrCat("no VmRSS for pid ", pid_));
  return usage;
}

absl::StatusOr<double> ServerProcess::CpuSeconds() const {
  absl::StatusOr<ProcStat> stat = ProcStat::Read(absl::StrCat("/proc/", pid_, "/stat"));
  if (!stat.ok()) return stat.status();
  // Fields 14 and 15 of stat(5): utime and stime, in clock ticks.
  absl::StatusOr<long long> utime = stat->Number(14);
  absl::StatusOr<long long> stime = stat->Number(15);
  if (!utime.ok()) return utime.status();
  if (!stime.ok()) return stime.status();
  return static_cast<double>(*utime + *stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

absl::StatusOr<int64_t> ServerProcess::ContextSwitches() const {
  const std::string tasks = absl::StrCat("/proc/", pid_, "/task");
  std::error_code error;
  int64_t switches = 0;
  int threads = 0;
  for (const auto& task : std::filesystem::directory_iterator(tasks, error)) {
    const std::string status = ReadFile((task.path() / "status").string());
    switches += NumberAfter(status, "\nvoluntary_ctxt_switches:") +
                NumberAfter(status, "nonvoluntary_ctxt_switches:");
    ++threads;
  }
  if (error || threads == 0) {
    return absl::NotFoundError(absl::StrCat("cannot list ", tasks, ": ", error.message()));
  }
  return switches;
}

absl::StatusOr<std::map<std::string, double>> ServerProcess::Metrics() const {
  httplib::Client client("127.0.0.1", metrics_port_);
  client.set_read_timeout(5, 0);
  const httplib::Result result = client.Get("/metrics");
  if (!result || result->status != 200) {
    return absl::UnavailableError(absl::StrCat("GET /metrics on port ", metrics_port_, " failed"));
  }
  std::map<std::string, double> samples;
  for (absl::string_view line : absl::StrSplit(result->body, '\n')) {
    if (line.empty() || line[0] == '#' || line.find('{') != absl::string_view::npos) continue;
    const std::vector<absl::string_view> parts = absl::StrSplit(line, ' ');
    double value = 0;
    if (parts.size() == 2 && absl::SimpleAtod(parts[1], &value)) {
      samples[std::string(parts[0])] = value;
    }
  }
  return samples;
}

int ServerProcess::Stop(double grace_s) {
  if (pid_ <= 0) return -1;
  kill(pid_, SIGTERM);
  int status = 0;
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(grace_s * 1000));
  while (waitpid(pid_, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      kill(pid_, SIGKILL);
      waitpid(pid_, &status, 0);
      pid_ = -1;
      return -1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  pid_ = -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace retarget::bench
