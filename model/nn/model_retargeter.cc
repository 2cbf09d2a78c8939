#include "model/nn/model_retargeter.h"

#include <utility>

#include "model/nn/stream_retargeter.h"

namespace retarget {

ClipRetargeter MakeModelClipRetargeter(std::shared_ptr<const RetargetModel> model) {
  return [model = std::move(model)](const Animation& source, const JointMap& source_map,
                                    const Skeleton& target,
                                    const JointMap& target_map) -> absl::StatusOr<Motion> {
    return RetargetClipWithModel(model, source, source_map, target, target_map);
  };
}

}  // namespace retarget
