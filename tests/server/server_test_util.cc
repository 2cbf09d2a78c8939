#include "tests/server/server_test_util.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <thread>

#include <httplib.h>

#include "health.grpc.pb.h"
#include "proto/convert/proto_convert.h"
#include "tests/model/nn/stream_test_util.h"
#include "tests/test_data.h"

namespace retarget::testing {

double MetricValue(const std::string& text, const std::string& name) {
  const size_t at = text.find("\n" + name + " ");
  if (at == std::string::npos) return -1.0;
  return std::stod(text.substr(at + name.size() + 2));
}

double ScrapeMetric(int port, const std::string& name) {
  httplib::Client http("127.0.0.1", port);
  const auto page = http.Get("/metrics");
  if (!page || page->status != 200) return -1.0;
  return MetricValue(page->body, name);
}

long ResidentKb() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return 0;
}


namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

v1::OpenSession MakeOpen(const std::string& model, const Animation& source,
                         const Skeleton& target) {
  v1::OpenSession open;
  open.set_model(model);
  *open.mutable_source() = SkeletonToProto(source.skeleton).value();
  *open.mutable_target() = SkeletonToProto(target).value();
  open.set_fps(source.motion.fps);
  return open;
}

v1::Frame MakeFrame(const Motion& motion, int frame) {
  return FrameToProto(motion, frame, frame, 1000 * frame);
}

WalkJob AverageWalkOntoTall(int frames) {
  WalkJob job;
  job.source = ProceduralClip("average", "walk", frames);
  job.target = ProceduralClip("tall", "walk", 1).skeleton;
  job.open = MakeOpen("tiny", job.source, job.target);
  return job;
}

v1::StreamRequest OpenRequest(const v1::OpenSession& open) {
  v1::StreamRequest request;
  *request.mutable_open() = open;
  return request;
}

v1::StreamRequest FrameRequest(const v1::Frame& frame) {
  v1::StreamRequest request;
  *request.mutable_frame() = frame;
  return request;
}

ClientStream::ClientStream(v1::Retargeter::Stub* stub, const v1::OpenSession& open,
                           std::chrono::milliseconds deadline) {
  if (deadline.count() > 0) context_.set_deadline(std::chrono::system_clock::now() + deadline);
  stream_ = stub->Stream(&context_);
  v1::StreamResponse response;
  is_open_ = stream_->Write(OpenRequest(open)) && stream_->Read(&response) &&
             response.has_opened();
  if (is_open_) opened_ = response.opened();
}

ClientStream::~ClientStream() {
  if (finished_) return;
  context_.TryCancel();
  Finish();
}

bool ClientStream::Send(const v1::StreamRequest& request) { return stream_->Write(request); }
bool ClientStream::Send(const v1::StreamRequest& request, grpc::WriteOptions options) {
  return stream_->Write(request, options);
}

bool ClientStream::Send(const Motion& motion, int frame) {
  return Send(FrameRequest(MakeFrame(motion, frame)));
}

bool ClientStream::Receive(v1::RetargetedFrame* frame) {
  v1::StreamResponse response;
  if (!stream_->Read(&response)) return false;
  *frame = response.frame();
  return true;
}

bool ClientStream::SendAndReceive(const Motion& motion, int first, int last,
                                  std::vector<v1::RetargetedFrame>* answers, int pause_ms) {
  for (int f = first; f < last; ++f) {
    v1::RetargetedFrame answer;
    if (!Send(motion, f) || !Receive(&answer)) return false;
    if (answers != nullptr) answers->push_back(std::move(answer));
    if (pause_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(pause_ms));
  }
  return true;
}

grpc::Status ClientStream::Finish(std::vector<v1::RetargetedFrame>* answers) {
  finished_ = true;
  stream_->WritesDone();
  v1::StreamResponse response;
  while (stream_->Read(&response)) {
    if (answers != nullptr && response.has_frame()) answers->push_back(response.frame());
  }
  return stream_->Finish();
}

StreamResult RunStream(v1::Retargeter::Stub* stub, const v1::OpenSession& open,
                       const Motion& source, int frames, int pause_ms) {
  StreamResult result;
  ClientStream stream(stub, open);
  if (stream.is_open()) {
    result.opened = stream.opened();
    stream.SendAndReceive(source, 0, frames, &result.frames, pause_ms);
  }
  result.status = stream.Finish();
  return result;
}

double QuatDistance(const v1::Quat& a, const glm::dquat& b) {
  const double s = a.w() * b.w + a.x() * b.x + a.y() * b.y + a.z() * b.z < 0 ? -1.0 : 1.0;
  return std::max({std::abs(a.w() - s * b.w), std::abs(a.x() - s * b.x), std::abs(a.y() - s * b.y),
                   std::abs(a.z() - s * b.z)});
}

double MaxDifferenceFromOffline(const std::vector<v1::RetargetedFrame>& frames,
                                const Motion& offline, double* worst_rotation) {
  double worst = 0.0, rotation = 0.0;
  for (size_t f = 0; f < frames.size(); ++f) {
    const int frame = static_cast<int>(f);
    if (frame >= offline.frame_count() || frames[f].rotations_size() != offline.joint_count) {
      return 1e9;  // a different shape is as far as it gets
    }
    for (int j = 0; j < frames[f].rotations_size(); ++j) {
      rotation = std::max(rotation, QuatDistance(frames[f].rotations(j), offline.rotation(frame, j)));
    }
    const glm::dvec3& t = offline.translation(frame, 0);
    const v1::Vec3& r = frames[f].root_translation();
    worst = std::max({worst, std::abs(r.x() - t.x) / std::max(1.0, std::abs(t.x)),
                      std::abs(r.y() - t.y) / std::max(1.0, std::abs(t.y)),
                      std::abs(r.z() - t.z) / std::max(1.0, std::abs(t.z))});
  }
  if (worst_rotation != nullptr) *worst_rotation = rotation;
  return std::max(worst, rotation);
}

bool WaitServing(const std::shared_ptr<grpc::Channel>& channel, std::chrono::milliseconds timeout) {
  auto health = grpc::health::v1::Health::NewStub(channel);
  const auto deadline = Clock::now() + timeout;
  while (Clock::now() < deadline) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(1));
    grpc::health::v1::HealthCheckRequest request;
    grpc::health::v1::HealthCheckResponse response;
    if (health->Check(&context, request, &response).ok() &&
        response.status() == grpc::health::v1::HealthCheckResponse::SERVING) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

void CopyVersionInto(const std::string& version_dir, const std::string& models_dir,
                     const std::string& name, int64_t version) {
  const fs::path model = fs::path(models_dir) / name;
  fs::create_directories(model);
  const fs::path temp = model / (".tmp-copy-" + std::to_string(version));
  fs::copy(version_dir, temp, fs::copy_options::recursive);
  fs::rename(temp, model / std::to_string(version));
}

std::string StageCorruptVersion(const std::string& version_dir, const std::string& dir,
                                const std::string& name, int64_t from, int64_t to) {
  CopyVersionInto(version_dir, dir, name, to);
  const std::string folder = dir + "/" + name + "/" + std::to_string(to);
  {
    std::fstream weights(folder + "/weights.pt", std::ios::in | std::ios::out | std::ios::binary);
    weights.seekp(100);
    weights.write("garbage!", 8);
  }
  std::ifstream in(folder + "/manifest.json");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  in.close();
  const std::string was = "\"version\": " + std::to_string(from);
  const size_t at = text.find(was);
  if (at == std::string::npos) {
    ADD_FAILURE() << folder << "/manifest.json has no " << was << ":\n" << text;
    return folder;
  }
  text.replace(at, was.size(), "\"version\": " + std::to_string(to));
  std::ofstream(folder + "/manifest.json") << text;
  return folder;
}

int RunShell(const std::string& command, std::string* output) {
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return -1;
  char buffer[4096];
  size_t n;
  while ((n = fread(buffer, 1, sizeof(buffer), pipe)) > 0) output->append(buffer, n);
  const int status = pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string GeneratedClipsDir(std::string* log) {
  const std::string dir = MakeTempDir();
  const std::string command = BinDir() + "/retarget generate --out " + dir + " --frames 40";
  return RunShell(command, log) == 0 ? dir : "";
}

int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof(address);
  int port = 0;
  if (bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0) {
    port = ntohs(address.sin_port);
  }
  close(fd);
  return port;
}

ServerProcess::ServerProcess(const std::string& models_dir, const std::vector<std::string>& args) {
  const std::string bin = BinDir() + "/retarget-server";
  const int port = FreePort();
  address_ = "127.0.0.1:" + std::to_string(port);
  log_path_ = MakeTempDir() + "/server.log";
  std::vector<std::string> argv_strings = {bin,      "--models", models_dir, "--listen", address_,
                                           "--device", "cpu",    "--metrics-listen", ""};
  argv_strings.insert(argv_strings.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& arg : argv_strings) argv.push_back(arg.data());
  argv.push_back(nullptr);
  // Closed on exec: EOF on exec_done[0] says the child runs retarget-server.
  int exec_done[2] = {-1, -1};
  if (pipe2(exec_done, O_CLOEXEC) != 0) return;
  // Else the child's freopen would flush the test's pending output a second time.
  std::fflush(nullptr);
  pid_ = fork();
  if (pid_ == 0) {
    if (freopen(log_path_.c_str(), "w", stderr) == nullptr ||
        freopen("/dev/null", "w", stdout) == nullptr) {
      _exit(126);
    }
    execv(bin.c_str(), argv.data());
    _exit(127);
  }
  close(exec_done[1]);
  char byte;
  while (pid_ > 0 && read(exec_done[0], &byte, 1) < 0 && errno == EINTR) {
  }
  close(exec_done[0]);
}

ServerProcess::~ServerProcess() {
  if (pid_ > 0 && !reaped_) {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  fs::remove_all(fs::path(log_path_).parent_path());
}

bool ServerProcess::Signal(int signal_number) {
  return pid_ > 0 && !reaped_ && kill(pid_, signal_number) == 0;
}

int ServerProcess::WaitExit(std::chrono::milliseconds timeout) {
  if (pid_ <= 0 || reaped_) return -1;
  const auto deadline = Clock::now() + timeout;
  while (true) {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      reaped_ = true;
      return status;
    }
    if (Clock::now() >= deadline) return -1;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

std::string ServerProcess::Log() const {
  std::ifstream in(log_path_);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void ServerTest::SetUp() {
  models_dir_ = MakeTempDir();
  absl::StatusOr<std::string> v1 = SaveTinyModel(models_dir_, "tiny", 7, 1);
  ASSERT_TRUE(v1.ok()) << v1.status();
}

void ServerTest::TearDown() {
  server_.reset();
  fs::remove_all(models_dir_);
}

void ServerTest::StartServer(ServerOptions options, bool wait_until_serving) {
  options.models_dir = models_dir_;
  options.listen = "127.0.0.1:0";
  options.device = "cpu";
  // Exact comparisons with `retarget apply` (fp32) unless a test asks for bf16.
  if (options.precision == "auto") options.precision = "fp32";
  options.metrics_listen = "127.0.0.1:0";
  options.poll_interval = std::chrono::milliseconds(100);
  absl::StatusOr<std::unique_ptr<RetargetServer>> server = RetargetServer::Start(options);
  ASSERT_TRUE(server.ok()) << server.status();
  server_ = *std::move(server);
  channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()),
                                 grpc::InsecureChannelCredentials());
  stub_ = v1::Retargeter::NewStub(channel_);
  if (wait_until_serving) {
    ASSERT_TRUE(WaitServing(std::chrono::seconds(10)));
  }
}

bool ServerTest::WaitNoOpenStreams() {
  for (int i = 0; i < 200 && server_->open_streams() != 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return server_->open_streams() == 0;
}

}  // namespace retarget::testing
