// Helpers of the server tests: an in-process server on a loopback port over a
// temporary MODELS_DIR with tiny random models, and a synchronous client.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "model/core/animation.h"
#include "retarget/v1/retarget.grpc.pb.h"
#include "server/server.h"

namespace retarget::testing {

// Procedural source/target clips as wire messages.
v1::OpenSession MakeOpen(const std::string& model, const Animation& source, const Skeleton& target);
v1::Frame MakeFrame(const Motion& motion, int frame);

struct StreamResult {
  grpc::Status status;
  v1::SessionOpened opened;
  std::vector<v1::RetargetedFrame> frames;
};

// Opens a stream, sends `frames` frames of `source` one by one (waiting for
// each answer), then closes. `pause_ms` between frames.
StreamResult RunStream(v1::Retargeter::Stub* stub, const v1::OpenSession& open,
                       const Motion& source, int frames, int pause_ms = 0);

// Copies a version folder into MODELS_DIR/<name>/<version> atomically (a
// temporary sibling renamed into place).
void CopyVersionInto(const std::string& version_dir, const std::string& models_dir,
                     const std::string& name, int64_t version);

}  // namespace retarget::testing
