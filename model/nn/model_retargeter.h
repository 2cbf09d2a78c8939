// Plugs a loaded RetargetModel into the LibTorch-free ApplyJob
// (model/core/apply_job.h) as its RetargetMethod::kModel.
#pragma once

#include <functional>
#include <memory>

#include "model/core/apply_job.h"
#include "model/nn/retarget_model.h"

namespace retarget {

// RetargetClipWithModel (stream_retargeter.h) bound to `model`; `on_trust`
// (optional) hears each clip's PairTrust (how much of the model's correction
// the pair gets) once its stream is open.
ClipRetargeter MakeModelClipRetargeter(std::shared_ptr<const RetargetModel> model,
                                       std::function<void(const PairTrust&)> on_trust = nullptr);

}  // namespace retarget
