#include "model/nn/model_retargeter.h"

#include <utility>

#include "model/nn/stream_retargeter.h"

namespace retarget {

ClipRetargeter MakeModelClipRetargeter(std::shared_ptr<const RetargetModel> model,
                                       std::function<void(const PairTrust&)> on_trust) {
  return [model = std::move(model), on_trust = std::move(on_trust)](
             const Animation& source, const JointMap& source_map, const Skeleton& target,
             const JointMap& target_map) -> absl::StatusOr<Motion> {
    PairTrust trust;
    absl::StatusOr<Motion> out =
        RetargetClipWithModel(model, source, source_map, target, target_map, &trust);
    if (out.ok() && on_trust) on_trust(trust);
    return out;
  };
}

}  // namespace retarget
