// libFuzzer target: the bytes of a RetargetClipRequest checked as the server
// checks them before any model is involved: DecodeSessionRequest (size limits,
// fps, skeletons, contacts), the joint maps (sent or automatic:
// MapSessionSkeleton), every frame (FrameFromProto with the server's unit
// tolerance) and the answer's size bound. A stream's OpenSession and Frame are
// the same messages, so this covers StreamRequest's conversion too. Any input
// must give a value or an error naming the problem, never a crash, a hang or a leak.
//
// `session_request_fuzzer --write-seeds DIR` writes seed requests (procedural
// humanoids with a few frames, with and without a target and joint maps) and exits.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>

#include <google/protobuf/stubs/logging.h>

#include "model/checkpoint/manifest.h"
#include "model/core/motion.h"
#include "model/core/procedural.h"
#include "proto/convert/proto_convert.h"
#include "retarget/v1/retarget.pb.h"
#include "server/session_request.h"

namespace {

// A clip request of `frames` frames of a procedural walk on `preset`, onto `target` (none
// when empty), with a partial joint map when `joint_map`.
retarget::v1::RetargetClipRequest SeedRequest(const char* preset, const char* target,
                                               int frames, bool joint_map) {
  retarget::v1::RetargetClipRequest clip;
  const retarget::Skeleton source =
      retarget::MakeHumanoid(*retarget::HumanoidPreset(preset));
  *clip.mutable_session()->mutable_source() = *retarget::SkeletonToProto(source);
  if (target[0] != '\0') {
    *clip.mutable_session()->mutable_target() =
        *retarget::SkeletonToProto(retarget::MakeHumanoid(*retarget::HumanoidPreset(target)));
  }
  clip.mutable_session()->set_fps(60.0);
  if (joint_map) (*clip.mutable_session()->mutable_source_joint_map())["Hips"] = "Hips";
  const retarget::Motion motion = *retarget::MakeProceduralMotion(source, "walk", frames, 60.0);
  for (int f = 0; f < frames; ++f) *clip.add_frames() = retarget::FrameToProto(motion, f, f, 0);
  return clip;
}

int WriteSeeds(const std::string& dir) {
  const struct {
    const char* name;
    retarget::v1::RetargetClipRequest clip;
  } seeds[] = {{"walk", SeedRequest("average", "", 2, false)},
               {"walk_onto_tall", SeedRequest("average", "tall", 2, false)},
               {"walk_joint_map", SeedRequest("average", "tall", 1, true)}};
  for (const auto& seed : seeds) {
    std::ofstream out(dir + "/" + seed.name + ".pb", std::ios::binary);
    if (!out || !seed.clip.SerializeToOstream(&out)) {
      std::fprintf(stderr, "session_request_fuzzer: cannot write %s/%s.pb\n", dir.c_str(),
                   seed.name);
      return 1;
    }
  }
  return 0;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  // Protobuf logs every string field with invalid UTF-8 it refuses; that is the
  // expected answer here, not news.
  google::protobuf::SetLogHandler(nullptr);
  for (int i = 1; i + 1 < *argc; ++i) {
    if (std::strcmp((*argv)[i], "--write-seeds") == 0) std::exit(WriteSeeds((*argv)[i + 1]));
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  retarget::v1::RetargetClipRequest clip;
  if (!clip.ParseFromArray(data, static_cast<int>(size))) return 0;
  absl::StatusOr<retarget::SessionRequest> request =
      retarget::DecodeSessionRequest(clip.session(), "session", retarget::kDefaultMaxJoints);
  if (!request.ok()) return 0;
  const retarget::SkeletonSpec any = retarget::SkeletonSpec::Any();
  if (!retarget::MapSessionSkeleton(request->source, any, clip.session().source_joint_map(),
                                    "session.source", "session.source_joint_map")
           .ok()) {
    return 0;
  }
  if (request->has_target()) {
    (void)retarget::MapSessionSkeleton(request->target, any, clip.session().target_joint_map(),
                                       "session.target", "session.target_joint_map");
  }
  retarget::Motion motion;
  motion.fps = request->fps;
  for (int f = 0; f < clip.frames_size(); ++f) {
    if (!retarget::FrameFromProto(clip.frames(f), request->source, &motion, "frames",
                                  retarget::kUnitQuaternionTolerance)
             .ok()) {
      break;
    }
  }
  (void)retarget::ClipResponseBytesBound(retarget::v1::SessionOpened(), clip.frames_size(),
                                         request->target.size());
  return 0;
}
