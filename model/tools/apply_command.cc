#include <cstdio>

#include "model/core/apply_job.h"
#include "model/core/status_macros.h"
#include "model/tools/command_line.h"
#include "model/tools/commands.h"

namespace retarget {

absl::Status RunApplyCommand(const std::vector<std::string>& args) {
  FlagSpec spec;
  spec.value_flags = {"method",           "source",           "target", "out",
                      "source-joint-map", "target-joint-map", "fps",    "source-skin",
                      "source-animation", "target-skin"};
  spec.required = {"source", "target", "out"};
  ASSIGN_OR_RETURN(const CommandLine cl, ParseCommandLine(args, spec));
  ApplyJob job;
  ASSIGN_OR_RETURN(job.method, ParseRetargetMethod(cl.Get("method", "copy")));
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
  ASSIGN_OR_RETURN(const Animation result, job.Run());
  std::printf("wrote %s: %d frames at %g fps, %d joints\n", job.out_path.c_str(),
              result.motion.frame_count(), result.motion.fps, result.skeleton.size());
  return absl::OkStatus();
}

}  // namespace retarget
