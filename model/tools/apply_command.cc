#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "model/core/apply_job.h"
#include "model/core/status_macros.h"
#include "model/tools/command_line.h"
#include "model/tools/progress.h"
#include "model/tools/commands.h"

#ifdef RETARGET_HAVE_TORCH
#include "model/nn/device.h"
#include "model/nn/precision.h"
#include "model/nn/model_retargeter.h"
#include "model/nn/retarget_model.h"
#endif

namespace retarget {
namespace {

namespace fs = std::filesystem;

// The project's default model: $RETARGET_DEFAULT_MODEL, else the one committed
// in the source tree (models/default), whose path is compiled in.
std::string DefaultModelPath() {
  if (const char* env = std::getenv("RETARGET_DEFAULT_MODEL"); env != nullptr && *env != '\0') {
    return env;
  }
#ifdef RETARGET_DEFAULT_MODEL_DIR
  return RETARGET_DEFAULT_MODEL_DIR;
#else
  return "";
#endif
}

bool IsMotionFile(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  return ext == ".bvh" || ext == ".glb" || ext == ".gltf";
}

// Folder mode: every motion file of `job.source_path` (sorted, not recursive)
// into `job.out_path`/<same name>. A file that fails is reported and the others
// still run; the result is an error naming every failed file.
absl::Status RunFolder(ApplyJob job) {
  const std::string source_dir = job.source_path, out_dir = job.out_path;
  std::error_code ec;
  if (fs::exists(out_dir, ec) && !fs::is_directory(out_dir, ec)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--source ", source_dir, " is a folder, so --out must be one too; ", out_dir,
                     " is a file"));
  }
  std::vector<fs::path> sources;
  for (const fs::directory_entry& entry : fs::directory_iterator(source_dir, ec)) {
    if (entry.is_regular_file() && IsMotionFile(entry.path())) sources.push_back(entry.path());
  }
  if (ec) return absl::NotFoundError(absl::StrCat(source_dir, ": ", ec.message()));
  if (sources.empty()) {
    return absl::NotFoundError(
        absl::StrCat(source_dir, ": no .bvh, .glb or .gltf file to retarget"));
  }
  std::sort(sources.begin(), sources.end());
  fs::create_directories(out_dir, ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(out_dir, ": ", ec.message()));
  std::vector<std::string> failed;
  Progress progress("retarget apply", static_cast<int>(sources.size()));
  for (const fs::path& source : sources) {
    progress.Start(source.filename().string());
    job.source_path = source.string();
    job.out_path = (fs::path(out_dir) / source.filename()).string();
    absl::StatusOr<Animation> result = job.Run();
    progress.Clear();
    if (result.ok()) {
      std::printf("wrote %s: %d frames at %g fps, %d joints\n", job.out_path.c_str(),
                  result->motion.frame_count(), result->motion.fps, result->skeleton.size());
    } else {
      std::fprintf(stderr, "retarget apply: %s: %s\n", job.source_path.c_str(),
                   std::string(result.status().message()).c_str());
      failed.push_back(source.filename().string());
    }
  }
  if (!failed.empty()) {
    return absl::AbortedError(absl::StrCat(failed.size(), " of ", sources.size(),
                                           " files failed: ", absl::StrJoin(failed, ", ")));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status RunApplyCommand(const std::vector<std::string>& args) {
  FlagSpec spec;
  spec.value_flags = {"method",           "source",           "target", "out",
                      "source-joint-map", "target-joint-map", "fps",    "source-skin",
                      "source-animation", "target-skin",      "model",  "device",
                      "precision",        "contacts",         "source-reference-frame",
                      "target-reference-frame", "source-reference-pose",
                      "target-reference-pose"};
  spec.required = {"source", "target", "out"};
  ASSIGN_OR_RETURN(const CommandLine cl, ParseCommandLine(args, spec));
  ApplyJob job;
  std::string model_path = cl.Get("model");
  ASSIGN_OR_RETURN(job.method, ParseRetargetMethod(cl.Get("method", "model")));
  if (!model_path.empty() && job.method != RetargetMethod::kModel) {
    return absl::InvalidArgumentError("--model needs --method model (or no --method)");
  }
  if (job.method == RetargetMethod::kModel && model_path.empty()) {
    model_path = DefaultModelPath();
    std::error_code ec;
    if (model_path.empty() || !fs::is_directory(model_path, ec)) {
      if (!cl.Get("method").empty()) {
        return absl::NotFoundError(absl::StrCat(
            "--method model without --model needs the default model, and '", model_path,
            "' does not exist (set RETARGET_DEFAULT_MODEL or pass --model)"));
      }
      std::fprintf(stderr,
                   "retarget apply: no default model at '%s'; using the copy baseline "
                   "(pass --model, or --method copy to silence this)\n",
                   model_path.c_str());
      job.method = RetargetMethod::kCopy;
      model_path.clear();
    }
  }
  if (job.method != RetargetMethod::kModel && !cl.Get("device").empty()) {
    return absl::InvalidArgumentError("--device applies to --model only");
  }
  if (job.method != RetargetMethod::kModel && !cl.Get("precision").empty()) {
    return absl::InvalidArgumentError("--precision applies to --model only");
  }
  job.source_path = cl.Get("source");
  job.target_path = cl.Get("target");
  job.out_path = cl.Get("out");
  ASSIGN_OR_RETURN(job.plant_feet, cl.GetOnOff("contacts", kPlantFeetByDefault));
  ASSIGN_OR_RETURN(job.source_reference_frame, cl.GetInt("source-reference-frame", -1));
  ASSIGN_OR_RETURN(job.target_reference_frame, cl.GetInt("target-reference-frame", -1));
  job.source_reference_pose_path = cl.Get("source-reference-pose");
  job.target_reference_pose_path = cl.Get("target-reference-pose");
  // How a file's reference pose and conventions were found, once per message
  // (a folder of clips of one rig says it once).
  job.note = [said = std::make_shared<std::set<std::string>>()](const std::string& line) {
    if (said->insert(line).second) std::fprintf(stderr, "retarget apply: %s\n", line.c_str());
  };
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
    ASSIGN_OR_RETURN(const Precision precision, ParsePrecision(cl.Get("precision", "fp32"), device.is_cuda()));
    ASSIGN_OR_RETURN(std::shared_ptr<const RetargetModel> model,
                     RetargetModel::Load(model_path, device, precision));
    // One line on stderr when a body lies outside the model's training bodies
    // (once per different message: a folder of clips of one rig says it once).
    job.model_retargeter = MakeModelClipRetargeter(
        std::move(model), [said = std::set<std::string>()](const PairTrust& trust) mutable {
          if (trust.trust >= 1.0 || !said.insert(trust.outside).second) return;
          std::fprintf(stderr,
                       "retarget apply: outside the model's training bodies (%s): its correction "
                       "is scaled by %.2f (0 = copy)\n",
                       trust.outside.c_str(), trust.trust);
        });
#else
    return absl::FailedPreconditionError(
        "--model is not available in this build: retarget was built without LibTorch "
        "(use --method copy)");
#endif
  }
  std::error_code ec;
  if (fs::is_directory(job.source_path, ec)) return RunFolder(std::move(job));
  ASSIGN_OR_RETURN(const Animation result, job.Run());
  std::printf("wrote %s: %d frames at %g fps, %d joints\n", job.out_path.c_str(),
              result.motion.frame_count(), result.motion.fps, result.skeleton.size());
  return absl::OkStatus();
}

}  // namespace retarget
