#include "tests/server/server_test_util.h"

#include <chrono>
#include <filesystem>
#include <thread>

#include "server/proto_convert.h"

namespace retarget::testing {

namespace fs = std::filesystem;

v1::OpenSession MakeOpen(const std::string& model, const Animation& source,
                         const Skeleton& target) {
  v1::OpenSession open;
  open.set_model(model);
  *open.mutable_source() = SkeletonToProto(source.skeleton);
  *open.mutable_target() = SkeletonToProto(target);
  open.set_fps(source.motion.fps);
  return open;
}

v1::Frame MakeFrame(const Motion& motion, int frame) {
  v1::Frame out;
  out.set_index(frame);
  out.set_capture_time_us(1000 * frame);
  const glm::dvec3& t = motion.translation(frame, 0);
  out.mutable_root_translation()->set_x(static_cast<float>(t.x));
  out.mutable_root_translation()->set_y(static_cast<float>(t.y));
  out.mutable_root_translation()->set_z(static_cast<float>(t.z));
  for (int j = 0; j < motion.joint_count; ++j) {
    const glm::dquat& q = motion.rotation(frame, j);
    v1::Quat* r = out.add_rotations();
    r->set_w(static_cast<float>(q.w));
    r->set_x(static_cast<float>(q.x));
    r->set_y(static_cast<float>(q.y));
    r->set_z(static_cast<float>(q.z));
  }
  return out;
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
