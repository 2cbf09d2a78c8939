#include <cstdio>
#include <memory>
#include <string>
#include <utility>

#include "model/core/apply_job.h"
#include "model/core/status_macros.h"
#include "model/tools/command_line.h"
#include "model/tools/commands.h"

#ifdef RETARGET_HAVE_TORCH
#include "model/nn/device.h"
#include "model/nn/model_retargeter.h"
#include "model/nn/retarget_model.h"
#endif

namespace retarget {

absl::Status RunApplyCommand(const std::vector<std::string>& args) {
  FlagSpec spec;
  spec.value_flags = {"method",           "source",           "target", "out",
                      "source-joint-map", "target-joint-map", "fps",    "source-skin",
                      "source-animation", "target-skin",      "model",  "device"};
  spec.required = {"source", "target", "out"};
  ASSIGN_OR_RETURN(const CommandLine cl, ParseCommandLine(args, spec));
  ApplyJob job;
  const std::string model_path = cl.Get("model");
  ASSIGN_OR_RETURN(job.method,
                   ParseRetargetMethod(cl.Get("method", model_path.empty() ? "copy" : "model")));
  if (!model_path.empty() && job.method != RetargetMethod::kModel) {
    return absl::InvalidArgumentError("--model needs --method model (or no --method)");
  }
  if (model_path.empty() && !cl.Get("device").empty()) {
    return absl::InvalidArgumentError("--device applies to --model only");
  }
  job.source_path = cl.Get("source");
  job.target_path = cl.Get("target");
  job.out_path = cl.Get("out");
  job.source_joint_map_path = cl.Get("source-joint-map");
  job.target_joint_map_path = cl.Get("target-joint-map");
  ASSIGN_OR_RETURN(const double fps, cl.GetDouble("fps", 30.0));
  if (!(fps > 0.0)) return absl::InvalidArgumentError("--fps must be positive");
  job.source_options.gltf.fps = fps;
  job.source_options.gltf.skin = cl.Get("source-skin");
  job.source_options.gltf.animation = cl.Get("source-animation");
  job.target_options.gltf.fps = fps;
  job.target_options.gltf.skin = cl.Get("target-skin");
  if (!model_path.empty()) {
#ifdef RETARGET_HAVE_TORCH
    ASSIGN_OR_RETURN(const torch::Device device, ParseDevice(cl.Get("device", "auto")));
    ASSIGN_OR_RETURN(std::shared_ptr<const RetargetModel> model,
                     RetargetModel::Load(model_path, device));
    job.model_retargeter = MakeModelClipRetargeter(std::move(model));
#else
    return absl::FailedPreconditionError(
        "--model is not available in this build: retarget was built without LibTorch "
        "(use --method copy)");
#endif
  }
  ASSIGN_OR_RETURN(const Animation result, job.Run());
  std::printf("wrote %s: %d frames at %g fps, %d joints\n", job.out_path.c_str(),
              result.motion.frame_count(), result.motion.fps, result.skeleton.size());
  return absl::OkStatus();
}

}  // namespace retarget
