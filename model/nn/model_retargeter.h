// Plugs a loaded RetargetModel into the LibTorch-free ApplyJob
// (model/core/apply_job.h) as its RetargetMethod::kModel.
#pragma once

#include <memory>

#include "model/core/apply_job.h"
#include "model/nn/retarget_model.h"

namespace retarget {

// RetargetClipWithModel (stream_retargeter.h) bound to `model`.
ClipRetargeter MakeModelClipRetargeter(std::shared_ptr<const RetargetModel> model);

}  // namespace retarget
