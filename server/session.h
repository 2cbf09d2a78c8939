// Opening a retargeting session from the wire's OpenSession: model resolution
// (the named model, or for an empty name a model for the exact source/target
// pair, else one conditioned on the target skeleton), skeleton validation and
// mapping, and the RetargetStream that carries the session's state.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "model/core/skeleton.h"
#include "retarget/v1/retarget.pb.h"

namespace retarget {

class ModelRepository;
class RetargetModel;
class RetargetStream;

struct Session {
  Session();
  ~Session();
  Session(Session&&) noexcept;
  Session& operator=(Session&&) noexcept;

  std::shared_ptr<const RetargetModel> model;
  std::string model_name;
  Skeleton source;
  Skeleton target;
  std::unique_ptr<RetargetStream> stream;
  v1::SessionOpened opened;  // the first response
  double fps = 30.0;
  v1::QueuePolicy queue_policy = v1::QUEUE_POLICY_DEFAULT;  // streams only (queue_policy.h)
};

// NotFound for an unknown model or version; InvalidArgument naming the field
// for a bad or unmappable skeleton, a missing target for a conditioned model or
// a bad fps. `field` prefixes field names ("open" or "session").
// ResourceExhausted naming the limit for a skeleton of more than `max_joints`
// joints (checked before it is decoded).
absl::StatusOr<Session> OpenRetargetSession(const ModelRepository& repository,
                                            const v1::OpenSession& open, const std::string& field,
                                            int max_joints);

}  // namespace retarget
