#include <cstdio>
#include <filesystem>

#include "absl/strings/str_format.h"
#include "model/core/bvh.h"
#include "model/core/procedural.h"
#include "model/core/status_macros.h"
#include "model/tools/command_line.h"
#include "model/tools/commands.h"

namespace retarget {

absl::Status RunGenerateCommand(const std::vector<std::string>& args) {
  FlagSpec spec;
  spec.value_flags = {"out", "frames", "fps"};
  spec.required = {"out"};
  ASSIGN_OR_RETURN(const CommandLine cl, ParseCommandLine(args, spec));
  ASSIGN_OR_RETURN(const int frames, cl.GetInt("frames", 240));
  ASSIGN_OR_RETURN(const double fps, cl.GetDouble("fps", 30.0));
  if (frames < 1) return absl::InvalidArgumentError("--frames must be at least 1");
  if (!(fps > 0.0)) return absl::InvalidArgumentError("--fps must be positive");
  const std::filesystem::path out = cl.Get("out");
  int written = 0;
  for (const std::string& preset : HumanoidPresetNames()) {
    std::error_code ec;
    std::filesystem::create_directories(out / preset, ec);
    if (ec) {
      return absl::PermissionDeniedError(
          absl::StrFormat("cannot create '%s': %s", (out / preset).string(), ec.message()));
    }
    for (const std::string& kind : ProceduralMotionKinds()) {
      ASSIGN_OR_RETURN(const Animation animation,
                       MakeProceduralAnimation(preset, kind, frames, fps));
      RETURN_IF_ERROR(WriteBvh(animation, (out / preset / (kind + ".bvh")).string()));
      ++written;
    }
  }
  std::printf("wrote %d procedural clips (%d frames at %g fps) under %s/<character>/<motion>.bvh\n",
              written, frames, fps, out.string().c_str());
  return absl::OkStatus();
}

}  // namespace retarget
