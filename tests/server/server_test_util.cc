#include "tests/server/server_test_util.h"

#include <chrono>
#include <filesystem>
#include <thread>

#include "proto/convert/proto_convert.h"

namespace retarget::testing {

namespace fs = std::filesystem;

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

StreamResult RunStream(v1::Retargeter::Stub* stub, const v1::OpenSession& open,
                       const Motion& source, int frames, int pause_ms) {
  StreamResult result;
  grpc::ClientContext context;
  auto stream = stub->Stream(&context);
  v1::StreamRequest request;
  *request.mutable_open() = open;
  v1::StreamResponse response;
  if (stream->Write(request) && stream->Read(&response)) {
    result.opened = response.opened();
    for (int f = 0; f < frames; ++f) {
      request.Clear();
      *request.mutable_frame() = MakeFrame(source, f);
      if (!stream->Write(request) || !stream->Read(&response)) break;
      result.frames.push_back(response.frame());
      if (pause_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(pause_ms));
    }
  }
  stream->WritesDone();
  while (stream->Read(&response)) {
  }
  result.status = stream->Finish();
  return result;
}

void CopyVersionInto(const std::string& version_dir, const std::string& models_dir,
                     const std::string& name, int64_t version) {
  const fs::path model = fs::path(models_dir) / name;
  fs::create_directories(model);
  const fs::path temp = model / (".tmp-copy-" + std::to_string(version));
  fs::copy(version_dir, temp, fs::copy_options::recursive);
  fs::rename(temp, model / std::to_string(version));
}

}  // namespace retarget::testing
